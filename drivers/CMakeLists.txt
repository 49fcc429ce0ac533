# Driver interfaces and their types.
add_library(cell_drivers STATIC src/driver_status.cpp)
target_include_directories(cell_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_drivers PUBLIC cell_common Threads::Threads)
cell_set_warnings(cell_drivers)

# The simulated world and its sensor models: a backend of the daemon (and of hardware-in-loop
# runs), never linked by perception, kuka_rsi or the real drivers.
add_library(cell_sim STATIC
  sim/world.cpp
  sim/scene_generator.cpp
  sim/sim_sensors.cpp
  sim/grasp.cpp
  sim/sim_cell.cpp)
target_link_libraries(cell_sim PUBLIC cell_drivers PRIVATE nlohmann_json::nlohmann_json)
cell_set_warnings(cell_sim)

# Mock drivers on the simulated cell, with fault injection: their own target.
add_library(cell_drivers_mock STATIC mock/mock_sensors.cpp)
target_link_libraries(cell_drivers_mock PUBLIC cell_sim)
cell_set_warnings(cell_drivers_mock)

# Real GigE Vision drivers through Aravis: the camera and the scanCONTROL scanner.
if(WITH_ARAVIS)
  add_library(cell_drivers_aravis STATIC
    aravis/arv_link.cpp
    aravis/aravis_camera.cpp
    aravis/pixel_convert.cpp
    aravis/scancontrol.cpp
    aravis/scancontrol_profile.cpp)
  target_link_libraries(cell_drivers_aravis PUBLIC cell_drivers PRIVATE PkgConfig::ARAVIS opencv_core opencv_imgproc)
  cell_set_warnings(cell_drivers_aravis)
endif()
