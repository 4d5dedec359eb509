# SPDX-License-Identifier: GPL-3.0-or-later
add_library(verdant STATIC
  src/common/file.cpp
  src/common/grid_knn.cpp
  src/common/kdtree.cpp
  src/common/morton_tree.cpp
  src/common/point_cloud.cpp
  src/common/progress.cpp
  src/common/spatial_order.cpp
  src/io/cloud_io.cpp
  src/io/crs.cpp
  src/io/image.cpp
  src/io/las_reader.cpp
  src/io/mkv_reader.cpp
  src/io/pcd_reader.cpp
  src/io/ply_header.cpp
  src/io/ply_reader.cpp
  src/io/ply_writer.cpp
  src/io/rgbd.cpp
  src/io/text_reader.cpp
  src/registration/icp.cpp
  src/registration/ndt.cpp
  src/registration/pipeline.cpp
  src/registration/pose_graph.cpp
  src/registration/sacia.cpp
  src/registration/target.cpp
  src/preprocess/filters.cpp
  src/preprocess/ground_filter.cpp
  src/preprocess/normals.cpp
  src/preprocess/voxel_grid.cpp
  src/surface/comparisons.cpp
  src/surface/mesh.cpp
  src/surface/screened_poisson.cpp
  src/surface/terrain.cpp
  src/layout/layout.cpp
  src/layout/outline.cpp
  src/layout/zones.cpp
  src/site/classify.cpp
  src/site/dxf_plan.cpp
  src/cad/plan.cpp
)
add_library(verdant::verdant ALIAS verdant)
target_include_directories(verdant
  PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src
)
target_link_libraries(verdant
  PUBLIC Eigen3::Eigen verdant_options Threads::Threads OpenMP::OpenMP_CXX
  PRIVATE ${PCL_IO_LIBRARIES} ${PCL_FEATURES_LIBRARIES} ${PCL_FILTERS_LIBRARIES} ${PCL_REGISTRATION_LIBRARIES}
    ${PCL_COMMON_LIBRARIES} ${PCL_SEARCH_LIBRARIES} ${PCL_SURFACE_LIBRARIES} CGAL::CGAL CGAL::Eigen3_support
    PROJ::proj PNG::PNG JPEG::JPEG TIFF::TIFF
    tinyxml2::tinyxml2 tsl::robin_map nlohmann_json::nlohmann_json PkgConfig::DXFLIB GDAL::GDAL PkgConfig::FFMPEG
)
target_include_directories(verdant SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
