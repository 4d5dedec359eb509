# SPDX-License-Identifier: GPL-3.0-or-later
# The one place where compiler options are set. Every Verdant target links verdant_options.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

add_library(verdant_options INTERFACE)
target_compile_options(verdant_options INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  $<$<CXX_COMPILER_ID:Clang>:-Wno-unknown-warning-option>
  $<$<CONFIG:Release>:-O3>
  # Release builds target the baseline x86-64 so the extension zip runs on any Debian 12 machine.
)
target_compile_definitions(verdant_options INTERFACE
  VERDANT_VERSION="${PROJECT_VERSION}"
)

option(VERDANT_WERROR "Treat warnings as errors" OFF)
if(VERDANT_WERROR)
  target_compile_options(verdant_options INTERFACE -Werror)
endif()

option(VERDANT_SANITIZE "Build with AddressSanitizer and UBSan (for tests and fuzzing)" OFF)
if(VERDANT_FUZZ)
  set(VERDANT_SANITIZE ON CACHE BOOL "" FORCE)
  # The library itself is instrumented for coverage; the fuzz targets add libFuzzer's main.
  target_compile_options(verdant_options INTERFACE -fsanitize=fuzzer-no-link)
endif()
if(VERDANT_SANITIZE)
  target_compile_options(verdant_options INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(verdant_options INTERFACE -fsanitize=address,undefined)
endif()
