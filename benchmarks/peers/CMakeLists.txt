# SPDX-License-Identifier: GPL-3.0-or-later
# Native programs the Python benchmark driver runs: Verdant and PCL timed in the same process
# kind, on the same files, in one run (see benchmarks/ and BENCHMARK.md).
add_executable(verdant_bench_io io_read.cpp)
target_link_libraries(verdant_bench_io PRIVATE verdant::verdant verdant_options
  ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
target_include_directories(verdant_bench_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})

add_executable(verdant_bench_preprocess preprocess.cpp)
target_link_libraries(verdant_bench_preprocess PRIVATE verdant::verdant verdant_options
  ${PCL_FEATURES_LIBRARIES} ${PCL_FILTERS_LIBRARIES} ${PCL_COMMON_LIBRARIES} OpenMP::OpenMP_CXX)
target_include_directories(verdant_bench_preprocess SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})

add_executable(verdant_bench_registration registration.cpp)
target_link_libraries(verdant_bench_registration PRIVATE verdant::verdant verdant_options
  ${PCL_REGISTRATION_LIBRARIES} ${PCL_FILTERS_LIBRARIES} ${PCL_KDTREE_LIBRARIES}
  ${PCL_SEARCH_LIBRARIES} ${PCL_COMMON_LIBRARIES})
target_include_directories(verdant_bench_registration SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
