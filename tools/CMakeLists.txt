# Tool support: cloud files and tool arguments (PCD/PLY without PCL io).
add_library(cell_tools_io STATIC io/cloud_io.cpp)
target_include_directories(cell_tools_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(cell_tools_io PUBLIC cell_perception)
cell_set_warnings(cell_tools_io)

function(cell_add_tool name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE cell_tools_io cell_controller nlohmann_json::nlohmann_json)
  cell_set_warnings(${name})
endfunction()

cell_add_tool(cell-sim-scene cell_sim_scene.cpp)
target_link_libraries(cell-sim-scene PRIVATE cell_drivers opencv_imgcodecs)
