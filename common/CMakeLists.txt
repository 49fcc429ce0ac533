add_library(cell_common STATIC
  src/geometry.cpp
  src/camera_model.cpp
  src/clock.cpp
  src/logging.cpp
  src/rng.cpp)
target_include_directories(cell_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_common PUBLIC Eigen3::Eigen PRIVATE spdlog::spdlog)
cell_set_warnings(cell_common)
