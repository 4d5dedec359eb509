# SPDX-License-Identifier: GPL-3.0-or-later
include(GoogleTest)

add_executable(verdant_tests
  common/test_file.cpp
  common/test_grid_knn.cpp
  common/test_kdtree.cpp
  common/test_memory.cpp
  common/test_morton_tree.cpp
  common/test_parallel.cpp
  common/test_point_cloud.cpp
  common/test_progress.cpp
  io/test_cloud_io.cpp
  io/test_image.cpp
  io/test_las_reader.cpp
  io/test_mkv_reader.cpp
  io/test_pcd_reader.cpp
  io/test_ply_reader.cpp
  io/test_ply_writer.cpp
  io/test_rgbd.cpp
  io/test_text_reader.cpp
  preprocess/test_filters.cpp
  preprocess/test_ground_filter.cpp
  preprocess/test_normals.cpp
  preprocess/test_voxel_grid.cpp
  registration/test_icp.cpp
  registration/test_ndt.cpp
  registration/test_pipeline.cpp
  registration/test_pose_graph.cpp
  registration/test_target.cpp
  surface/test_comparisons.cpp
  surface/test_mesh.cpp
  surface/test_screened_poisson.cpp
  surface/test_terrain.cpp
  layout/test_layout.cpp
  layout/test_zones.cpp
  site/test_classify.cpp
  site/test_dxf_plan.cpp
  cad/test_plan.cpp
)
target_include_directories(verdant_tests PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}
  ${PROJECT_SOURCE_DIR}/native/src
)
target_link_libraries(verdant_tests PRIVATE verdant::verdant verdant_options GTest::gtest_main)
# Tests read ../shared/data beside the checkout; VERDANT_DATA overrides it at run time.
target_compile_definitions(verdant_tests PRIVATE
  VERDANT_DEFAULT_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
)
gtest_discover_tests(verdant_tests DISCOVERY_TIMEOUT 60)
# PCL is the independent oracle for the PCD tests (it writes files that Verdant reads back).
target_include_directories(verdant_tests SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(verdant_tests PRIVATE ${PCL_IO_LIBRARIES} ${PCL_FEATURES_LIBRARIES} ${PCL_FILTERS_LIBRARIES}
  ${PCL_COMMON_LIBRARIES})
