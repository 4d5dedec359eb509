# SPDX-License-Identifier: GPL-3.0-or-later
# Native programs the Python benchmark driver runs: Verdant and PCL timed in the same process
# kind, on the same files, in one run (see benchmarks/ and BENCHMARK.md).
add_executable(verdant_bench_io io_read.cpp)
target_link_libraries(verdant_bench_io PRIVATE verdant::verdant verdant_options
  ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
target_include_directories(verdant_bench_io SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
