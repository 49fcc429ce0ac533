# Pure perception algorithms. PCL and OpenCV stay private: no public header includes them.
add_library(cell_perception STATIC
  src/scan_assembler.cpp)
target_include_directories(cell_perception PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_perception PUBLIC cell_common)
cell_set_warnings(cell_perception)
