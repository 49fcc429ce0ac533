add_library(cell_common STATIC
  src/geometry.cpp
  src/camera_model.cpp
  src/clock.cpp
  src/logging.cpp
  src/rng.cpp
  src/cli.cpp)
target_include_directories(cell_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_common PUBLIC Eigen3::Eigen PRIVATE spdlog::spdlog CLI11::CLI11)
# --version of every program; only cli.cpp sees it, so a new version rebuilds one file.
set_source_files_properties(src/cli.cpp PROPERTIES COMPILE_DEFINITIONS "BINCELL_VERSION=\"${PROJECT_VERSION}\"")
cell_set_warnings(cell_common)
