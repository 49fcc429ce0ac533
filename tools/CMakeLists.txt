# Tool support: cloud files and tool arguments (PCD/PLY without PCL io).
add_library(cell_tools_io STATIC io/cloud_io.cpp io/sim_scan.cpp io/plot.cpp)
target_include_directories(cell_tools_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cell_tools_io PUBLIC cell_perception cell_drivers cell_controller PRIVATE opencv_imgproc opencv_imgcodecs)
cell_set_warnings(cell_tools_io)

function(cell_add_tool name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cell_tools_io cell_controller nlohmann_json::nlohmann_json)
  cell_set_warnings(${name})
endfunction()

cell_add_tool(cell-sim-scene cell_sim_scene.cpp)
target_link_libraries(cell-sim-scene PRIVATE cell_drivers opencv_imgcodecs)
cell_add_tool(cell-perceive cell_perceive.cpp)
target_link_libraries(cell-perceive PRIVATE opencv_imgcodecs opencv_imgproc)
cell_add_tool(bench-accuracy bench_accuracy.cpp)
