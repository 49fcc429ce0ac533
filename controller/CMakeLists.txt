# config/sim.yaml is embedded so that every executable runs the simulated cell without --config.
set(SIM_YAML ${PROJECT_SOURCE_DIR}/config/sim.yaml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${SIM_YAML})
file(READ ${SIM_YAML} SIM_YAML_TEXT)
# Written through configure_file so that the file (and every program linking it) is only
# rebuilt when config/sim.yaml changed, not at each configure.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/embedded_sim_yaml.cpp.new
  "// Generated from config/sim.yaml by CMake.\nnamespace cell {\nconst char* embeddedSimYaml() {\n  return R\"bincell_yaml(${SIM_YAML_TEXT})bincell_yaml\";\n}\n}  // namespace cell\n")
configure_file(${CMAKE_CURRENT_BINARY_DIR}/embedded_sim_yaml.cpp.new ${CMAKE_CURRENT_BINARY_DIR}/embedded_sim_yaml.cpp COPYONLY)

# LCM telemetry types, generated at build time.
file(GLOB LCM_TYPES ${CMAKE_CURRENT_SOURCE_DIR}/lcmtypes/*.lcm)
set(LCM_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/lcmgen)
set(LCM_GEN_HEADERS)
foreach(f ${LCM_TYPES})
  get_filename_component(n ${f} NAME_WE)
  list(APPEND LCM_GEN_HEADERS ${LCM_GEN_DIR}/bincell/${n}.hpp)
endforeach()
find_program(LCM_GEN lcm-gen REQUIRED)
add_custom_command(OUTPUT ${LCM_GEN_HEADERS}
  COMMAND ${LCM_GEN} --cpp --cpp-hpath ${LCM_GEN_DIR} ${LCM_TYPES}
  DEPENDS ${LCM_TYPES} COMMENT "lcm-gen: bincell telemetry types")
add_custom_target(cell_lcmtypes DEPENDS ${LCM_GEN_HEADERS})
add_library(cell_lcmtypes_headers INTERFACE)
target_include_directories(cell_lcmtypes_headers SYSTEM INTERFACE ${LCM_GEN_DIR})
# The generated coders convert doubles through integer pointers: without this, the optimiser
# may drop those stores (strict aliasing) and decoded doubles read 0.
target_compile_options(cell_lcmtypes_headers INTERFACE -fno-strict-aliasing)
add_dependencies(cell_lcmtypes_headers cell_lcmtypes)

add_library(cell_controller STATIC
  src/config_loader.cpp
  src/config_checks.cpp
  src/scan_plan.cpp
  src/approachability.cpp
  src/picked_areas.cpp
  src/transit.cpp
  src/held_motion.cpp
  src/reachability.cpp
  src/journal.cpp
  src/cell_controller.cpp
  src/robot.cpp
  src/cell_wait.cpp
  src/scan_acquisition.cpp
  src/pick_record.cpp
  src/daemon.cpp
  src/control_socket.cpp
  src/telemetry.cpp
  src/telemetry_observer.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/embedded_sim_yaml.cpp)
target_include_directories(cell_controller PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_controller
  PUBLIC cell_common cell_drivers cell_perception cell_kuka_rsi
  PRIVATE yaml-cpp spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::LCM PkgConfig::SYSTEMD opencv_imgproc opencv_imgcodecs)
target_link_libraries(cell_controller PUBLIC cell_lcmtypes_headers)
add_dependencies(cell_controller cell_lcmtypes)
cell_set_warnings(cell_controller)

# What the daemon runs on: the simulated cell (SimRig, on the mock drivers) or the real one
# (HardwareRig, on Aravis). The state machine above links neither.
add_library(cell_rigs STATIC src/sim_rig.cpp src/cell_rig.cpp)
target_link_libraries(cell_rigs PUBLIC cell_controller cell_drivers_mock PRIVATE spdlog::spdlog nlohmann_json::nlohmann_json)
cell_set_warnings(cell_rigs)

add_executable(cell-controller src/main.cpp)
target_link_libraries(cell-controller PRIVATE cell_rigs cell_controller spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::SYSTEMD PkgConfig::LCM)
cell_set_warnings(cell-controller)

if(WITH_ARAVIS)
  target_sources(cell_rigs PRIVATE src/hardware_rig.cpp)
  target_compile_definitions(cell_rigs PRIVATE BINCELL_WITH_ARAVIS)
  target_link_libraries(cell_rigs PUBLIC cell_drivers_aravis)
endif()
