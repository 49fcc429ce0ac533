include(Catch)
add_library(cell_catch_main STATIC catch_main.cpp)
target_link_libraries(cell_catch_main PUBLIC Catch2::Catch2)

# cell_add_test(name SOURCES... LIBS ...): one Catch2 executable, each TEST_CASE a ctest test.
function(cell_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE cell_catch_main ${T_LIBS})
  target_compile_definitions(${name} PRIVATE
    BINCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" BINCELL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  cell_set_warnings(${name})
  catch_discover_tests(${name} TEST_PREFIX "${name}: " WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endfunction()

cell_add_test(test_common SOURCES test_geometry.cpp test_camera_model.cpp LIBS cell_common ${OpenCV_LIBS})
cell_add_test(test_config SOURCES test_config.cpp LIBS cell_controller)
cell_add_test(test_sim SOURCES test_sim_world.cpp test_sim_sensors.cpp LIBS cell_drivers_mock)
cell_add_test(test_perception SOURCES test_perception_stages.cpp test_perception_images.cpp LIBS cell_perception cell_drivers)
cell_add_test(test_tools SOURCES test_tools.cpp LIBS cell_common nlohmann_json::nlohmann_json)
add_dependencies(test_tools cell-controller cell-perceive cell-sim-scene bench-fit bench-accuracy)
cell_add_test(test_rsi SOURCES test_rsi_message.cpp test_rsi_endpoint.cpp LIBS cell_kuka_rsi)
# The allocation and lock hooks replace malloc: not under the sanitizers, which own malloc.
if(NOT CMAKE_CXX_FLAGS MATCHES "sanitize")
  cell_add_test(test_rsi_realtime SOURCES test_rsi_realtime.cpp LIBS cell_kuka_rsi ${CMAKE_DL_LIBS})
endif()
cell_add_test(test_cell SOURCES test_cell.cpp LIBS cell_controller nlohmann_json::nlohmann_json)
add_dependencies(test_cell cell-controller)
