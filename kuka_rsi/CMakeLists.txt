# The robot link: RSI messages, the real-time endpoint, motion, the simulated robot controller.
add_library(cell_kuka_rsi STATIC
  src/rsi_parser.cpp
  src/rsi_writer.cpp
  src/sen_parser.cpp
  src/trajectory.cpp
  src/rsi_cycle.cpp
  src/rsi_endpoint.cpp
  src/sim_robot.cpp
  src/kinematics.cpp)
target_include_directories(cell_kuka_rsi PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_kuka_rsi PUBLIC cell_common Threads::Threads PRIVATE spdlog::spdlog)
cell_set_warnings(cell_kuka_rsi)
