# Pure perception algorithms. PCL and OpenCV stay private: no public header includes them.
add_library(cell_perception STATIC
  src/scan_assembler.cpp
  src/bin_locate.cpp
  src/preprocess.cpp
  src/region_growing.cpp
  src/neighbours.cpp
  src/uncertainty.cpp
  src/msac_cylinder.cpp
  src/deterministic_cylinder.cpp
  src/pcl_cylinder.cpp
  src/patch.cpp
  src/top_face.cpp
  src/disturbance.cpp
  src/pipeline.cpp)
target_include_directories(cell_perception PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cell_perception PUBLIC cell_common
  PRIVATE ${PCL_SEGMENTATION_LIBRARIES} ${PCL_SAMPLE_CONSENSUS_LIBRARIES} ${PCL_COMMON_LIBRARIES}
          opencv_core opencv_imgproc)
target_include_directories(cell_perception SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(cell_perception PRIVATE ${PCL_DEFINITIONS})
cell_set_warnings(cell_perception)
# PCL's headers are not -Wconversion clean.
set_source_files_properties(src/pcl_cylinder.cpp PROPERTIES COMPILE_OPTIONS "-Wno-conversion;-Wno-shadow;-Wno-pedantic")
