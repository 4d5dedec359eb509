# SPDX-License-Identifier: GPL-3.0-or-later
# libFuzzer targets for the parsers that read untrusted files. Configure with clang:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DVERDANT_FUZZ=ON
# and run as in fuzz/README.md.
foreach(target las ply pcd text intrinsics image)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE verdant::verdant verdant_options)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
