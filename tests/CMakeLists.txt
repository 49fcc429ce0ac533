include(Catch)
add_library(cell_catch_main STATIC catch_main.cpp)
target_link_libraries(cell_catch_main PUBLIC Catch2::Catch2)

# cell_add_test(name SOURCES... LIBS ...): one Catch2 executable, each TEST_CASE a ctest test.
# A ctest entry that matches no test case fails (--warn NoTests) instead of passing with nothing
# run: a name the discovery could not pass on whole (a ';' splits it) shows up.
set(kNoTests --warn NoTests)
function(cell_add_test name)
  cmake_parse_arguments(T "" "LOCK" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE cell_catch_main ${T_LIBS})
  target_compile_definitions(${name} PRIVATE
    BINCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" BINCELL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  cell_set_warnings(${name})
  if(T_LOCK)
    # Tests that share a fixed resource (a port) never run at the same time.
    catch_discover_tests(${name} TEST_PREFIX "${name}: " WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} EXTRA_ARGS ${kNoTests} PROPERTIES RESOURCE_LOCK ${T_LOCK})
  else()
    catch_discover_tests(${name} TEST_PREFIX "${name}: " WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} EXTRA_ARGS ${kNoTests})
  endif()
endfunction()

cell_add_test(test_common SOURCES test_geometry.cpp test_camera_model.cpp LIBS cell_common ${OpenCV_LIBS})
cell_add_test(test_config SOURCES test_config.cpp LIBS cell_controller yaml-cpp)
cell_add_test(test_sim SOURCES test_sim_world.cpp test_sim_sensors.cpp LIBS cell_drivers_mock)
cell_add_test(test_perception SOURCES test_perception_stages.cpp test_perception_images.cpp test_uncertainty.cpp ${PROJECT_SOURCE_DIR}/tools/io/synthetic_patch.cpp LIBS cell_perception cell_sim)
# perception/src: the private neighbour lists are checked against a brute-force search.
target_include_directories(test_perception PRIVATE ${PROJECT_SOURCE_DIR}/tools ${PROJECT_SOURCE_DIR}/perception/src)
# Cloud files written by PCL itself (PCL's io is private to cloud_io.cpp; the test uses it to write).
cell_add_test(test_cloud_io SOURCES test_cloud_io.cpp LIBS cell_tools_io ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
target_include_directories(test_cloud_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(test_cloud_io PRIVATE ${PCL_DEFINITIONS})
set_source_files_properties(test_cloud_io.cpp PROPERTIES COMPILE_OPTIONS "-Wno-conversion;-Wno-shadow;-Wno-pedantic;-Wno-sign-compare")
cell_add_test(test_tools SOURCES test_tools.cpp LIBS cell_controller cell_tools_io nlohmann_json::nlohmann_json)
target_include_directories(test_tools PRIVATE ${PROJECT_SOURCE_DIR}/tools)  # bench/alloc_counter.h
add_dependencies(test_tools cell-controller cell-perceive cell-sim-scene bench-fit bench-accuracy rsi-bench rsi-probe mock-krc fit-radius-prior fit-uncertainty)
cell_add_test(test_rsi SOURCES test_rsi_message.cpp test_rsi_cycle.cpp test_rsi_endpoint.cpp test_kinematics.cpp test_rsi_axis.cpp LIBS cell_kuka_rsi)
# The allocation and lock hooks replace malloc: not under the sanitizers, which own malloc.
if(NOT CMAKE_CXX_FLAGS MATCHES "sanitize")
  cell_add_test(test_rsi_realtime SOURCES test_rsi_realtime.cpp ${PROJECT_SOURCE_DIR}/tools/bench/alloc_counter.cpp LIBS cell_kuka_rsi ${CMAKE_DL_LIBS})
  target_include_directories(test_rsi_realtime PRIVATE ${PROJECT_SOURCE_DIR}/tools)
endif()
cell_add_test(test_controller SOURCES test_controller.cpp fake_robot.cpp LIBS cell_controller cell_drivers_mock nlohmann_json::nlohmann_json)
cell_add_test(test_cell SOURCES test_cell.cpp LIBS cell_rigs nlohmann_json::nlohmann_json)
add_dependencies(test_cell cell-controller cellctl)
add_test(NAME "systemd unit: verify and security" COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_systemd_unit.sh ${PROJECT_SOURCE_DIR} ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
set_tests_properties("systemd unit: verify and security" PROPERTIES SKIP_RETURN_CODE 77)
cell_add_test(test_telemetry SOURCES test_telemetry.cpp LIBS cell_rigs PkgConfig::LCM)
if(WITH_ARAVIS)
  # The GigE Vision fake binds 127.0.0.1:3956 (GVCP): one at a time.
  cell_add_test(test_aravis SOURCES test_aravis.cpp LIBS cell_drivers_aravis PkgConfig::ARAVIS nlohmann_json::nlohmann_json LOCK gige_fake)
  add_dependencies(test_aravis camera-probe)
endif()
cell_add_test(test_monitor SOURCES test_monitor.cpp LIBS cell_monitor PkgConfig::LCM opencv_imgcodecs opencv_core)
target_include_directories(test_monitor PRIVATE ${PROJECT_SOURCE_DIR}/tools)
add_dependencies(test_monitor cell-replay cell-monitor cell-snapshot)
# Multicast: only inside the private network namespace tools/test.sh makes (label netns).
add_executable(test_monitor_udpm test_monitor_udpm.cpp)
target_link_libraries(test_monitor_udpm PRIVATE cell_catch_main cell_lcmtypes_headers PkgConfig::LCM nlohmann_json::nlohmann_json opencv_imgcodecs opencv_core)
target_compile_definitions(test_monitor_udpm PRIVATE BINCELL_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}" BINCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
cell_set_warnings(test_monitor_udpm)
add_dependencies(test_monitor_udpm cell-monitor cell-snapshot cell-controller)
catch_discover_tests(test_monitor_udpm TEST_PREFIX "test_monitor_udpm: " PROPERTIES LABELS netns)
# Every program's command line: bad flags, numbers, files and outputs.
cell_add_test(test_cli_contract SOURCES test_cli_contract.cpp)
add_dependencies(test_cli_contract cell-controller cellctl cell-sim-scene cell-perceive cell-monitor cell-replay cell-snapshot
                 bench-accuracy bench-fit bench-pipeline bench-cell bench-uncertainty rsi-bench rsi-probe mock-krc fit-radius-prior fit-uncertainty cell-hmi)
if(WITH_ARAVIS)
  add_dependencies(test_cli_contract camera-probe bench-drivers)
endif()
cell_add_test(test_calibration SOURCES test_calibration.cpp LIBS cell_calibration cell_rigs cell_tools_io)
# The operator page: its access rules, its cell model and its HTTP side in process (127.0.0.1).
cell_add_test(test_hmi SOURCES test_hmi.cpp LIBS cell_hmi cell_lcmtypes_headers)
# ... and in a real browser against a simulated cell (multicast: label netns). Debian's python,
# where python3-selenium is installed.
add_test(NAME "hmi: the page in a browser against a simulated cell"
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/hmi_browser_test.py --bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                 --source ${PROJECT_SOURCE_DIR} --out ${CMAKE_BINARY_DIR}/test-output/hmi)
set_tests_properties("hmi: the page in a browser against a simulated cell" PROPERTIES LABELS netns TIMEOUT 600)
