# Tool support: cloud files (PCD / PLY through PCL's io, private to cloud_io.cpp) and tool arguments.
add_library(cell_tools_io STATIC io/cloud_io.cpp io/sim_scan.cpp io/plot.cpp io/synthetic_patch.cpp io/depth_scene.cpp)
target_include_directories(cell_tools_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(cell_tools_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(cell_tools_io PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(cell_tools_io PUBLIC cell_perception cell_sim cell_controller
  PRIVATE opencv_imgproc opencv_imgcodecs ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
cell_set_warnings(cell_tools_io)
set_source_files_properties(io/cloud_io.cpp PROPERTIES COMPILE_OPTIONS "-Wno-conversion;-Wno-shadow;-Wno-pedantic;-Wno-sign-compare")

function(cell_add_tool name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cell_tools_io cell_controller nlohmann_json::nlohmann_json)
  cell_set_warnings(${name})
endfunction()

cell_add_tool(cell-sim-scene cell_sim_scene.cpp)
target_link_libraries(cell-sim-scene PRIVATE cell_sim opencv_imgcodecs)
cell_add_tool(cell-perceive cell_perceive.cpp)
target_link_libraries(cell-perceive PRIVATE opencv_imgcodecs opencv_imgproc)
cell_add_tool(bench-accuracy bench_accuracy.cpp)
cell_add_tool(bench-fit bench_fit.cpp)
cell_add_tool(bench-pipeline bench_pipeline.cpp bench/pcl_reference_pipeline.cpp)
target_include_directories(bench-pipeline SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(bench-pipeline PRIVATE ${PCL_LIBRARIES})
set_source_files_properties(bench/pcl_reference_pipeline.cpp PROPERTIES COMPILE_OPTIONS "-Wno-conversion;-Wno-shadow;-Wno-pedantic;-Wno-sign-compare")
cell_add_tool(bench-cell bench_cell.cpp)
target_link_libraries(bench-cell PRIVATE cell_rigs)
cell_add_tool(rsi-bench rsi_bench.cpp bench/alloc_counter.cpp)
target_link_libraries(rsi-bench PRIVATE ${CMAKE_DL_LIBS})
cell_add_tool(rsi-probe rsi_probe.cpp)
cell_add_tool(mock-krc mock_krc.cpp)
cell_add_tool(cellctl cellctl.cpp)
cell_add_tool(fit-radius-prior fit_radius_prior.cpp)
if(WITH_ARAVIS)
  cell_add_tool(camera-probe camera_probe.cpp)
  target_link_libraries(camera-probe PRIVATE cell_drivers_aravis)
  cell_add_tool(bench-drivers bench_drivers.cpp)
  target_link_libraries(bench-drivers PRIVATE cell_drivers_aravis PkgConfig::ARAVIS)
endif()

# Monitoring: the telemetry model shared by cell-monitor, cell-replay and cell-snapshot.
find_package(Curses REQUIRED)
add_library(cell_monitor STATIC monitor/telemetry_model.cpp monitor/snapshot.cpp monitor/dashboard.cpp)
target_include_directories(cell_monitor PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cell_monitor PUBLIC cell_lcmtypes_headers nlohmann_json::nlohmann_json Eigen3::Eigen cell_perception
                      PRIVATE opencv_imgproc opencv_imgcodecs opencv_calib3d)
cell_set_warnings(cell_monitor)
cell_add_tool(cell-monitor cell_monitor.cpp)
target_include_directories(cell-monitor PRIVATE ${CURSES_INCLUDE_DIRS})
target_link_libraries(cell-monitor PRIVATE cell_monitor PkgConfig::LCM ${CURSES_LIBRARIES})
cell_add_tool(cell-replay cell_replay.cpp)
target_link_libraries(cell-replay PRIVATE cell_monitor PkgConfig::LCM)
cell_add_tool(cell-snapshot cell_snapshot.cpp)
target_link_libraries(cell-snapshot PRIVATE cell_monitor PkgConfig::LCM)
cell_add_tool(bench-uncertainty bench_uncertainty.cpp)
cell_add_tool(fit-uncertainty fit_uncertainty.cpp)

# Commissioning: the calibration solvers and procedures (cell-calibrate, bench-calibration).
add_library(cell_calibration STATIC calibration/laser_calibration.cpp calibration/laser_run.cpp calibration/cell_motion.cpp
  calibration/bin_run.cpp calibration/camera_run.cpp)
target_include_directories(cell_calibration PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cell_calibration PUBLIC cell_controller nlohmann_json::nlohmann_json
  PRIVATE spdlog::spdlog opencv_core opencv_imgproc opencv_calib3d)
cell_set_warnings(cell_calibration)
cell_add_tool(cell-calibrate cell_calibrate.cpp)
target_link_libraries(cell-calibrate PRIVATE cell_calibration cell_rigs)
cell_add_tool(bench-calibration bench_calibration.cpp)
target_link_libraries(bench-calibration PRIVATE cell_calibration cell_rigs)

# The operator's web page: cell-hmi (civetweb; the page's files built in).
# (Debian's civetweb CMake package names /usr/bin/civetweb, which libcivetweb-dev does not ship:
# the library is found by hand.)
find_path(CIVETWEB_INCLUDE_DIR civetweb.h REQUIRED)
find_library(CIVETWEB_LIBRARY civetweb REQUIRED)
find_package(OpenSSL REQUIRED)
set(HMI_WWW index.html hmi.js hmi.css)
string(REPLACE ";" "," HMI_WWW_ARG "${HMI_WWW}")
set(HMI_WWW_DEPS "")
foreach(f IN LISTS HMI_WWW)
  list(APPEND HMI_WWW_DEPS ${CMAKE_CURRENT_SOURCE_DIR}/hmi/www/${f})
endforeach()
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/hmi_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/hmi_assets.cpp -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/hmi/www
          -DFILES=${HMI_WWW_ARG} -P ${CMAKE_CURRENT_SOURCE_DIR}/hmi/embed_assets.cmake
  DEPENDS ${HMI_WWW_DEPS} ${CMAKE_CURRENT_SOURCE_DIR}/hmi/embed_assets.cmake
  COMMENT "Embedding the HMI page" VERBATIM)
add_library(cell_hmi STATIC hmi/hmi_access.cpp hmi/hmi_feed.cpp hmi/hmi_server.cpp ${CMAKE_CURRENT_BINARY_DIR}/hmi_assets.cpp)
target_include_directories(cell_hmi PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cell_hmi PUBLIC cell_monitor cell_controller PkgConfig::LCM nlohmann_json::nlohmann_json
  PRIVATE ${CIVETWEB_LIBRARY} OpenSSL::Crypto ${CMAKE_DL_LIBS})
target_include_directories(cell_hmi SYSTEM PRIVATE ${CIVETWEB_INCLUDE_DIR})
cell_set_warnings(cell_hmi)
cell_add_tool(cell-hmi cell_hmi.cpp)
target_link_libraries(cell-hmi PRIVATE cell_hmi)
cell_add_tool(bench-hmi bench_hmi.cpp)
target_compile_definitions(bench-hmi PRIVATE BINCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(bench-hmi cell-hmi cell-controller)
