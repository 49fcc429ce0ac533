# Driver interfaces, the simulated world and its sensor models.
add_library(cell_drivers STATIC
  src/driver_status.cpp
  sim/world.cpp
  sim/scene_generator.cpp
  sim/sim_sensors.cpp
  sim/grasp.cpp
  sim/sim_cell.cpp)
target_include_directories(cell_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_drivers PUBLIC cell_common Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
cell_set_warnings(cell_drivers)

# Mock drivers on the simulated cell, with fault injection: their own target.
add_library(cell_drivers_mock STATIC mock/mock_sensors.cpp)
target_link_libraries(cell_drivers_mock PUBLIC cell_drivers)
cell_set_warnings(cell_drivers_mock)
