# Pure perception algorithms. PCL and OpenCV stay private: no public header includes them.
add_library(cell_perception INTERFACE)
target_include_directories(cell_perception INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_perception INTERFACE cell_common)
