# SPDX-License-Identifier: GPL-3.0-or-later
cmake_minimum_required(VERSION 3.22)
project(verdant VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(VERDANT_BUILD_TESTS "Build the GoogleTest suite" ON)
option(VERDANT_BUILD_PYTHON "Build the pybind11 module verdant._native" ON)
option(VERDANT_BUILD_BENCHMARKS "Build the native peer programs used by benchmarks/" ON)
option(VERDANT_FUZZ "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(VerdantCompilerOptions)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# Debian's VTK 9.1 config names MPI::MPI_C without looking for MPI itself; PCL's io component
# loads that config, so MPI is found first.
find_package(MPI QUIET COMPONENTS C)
find_package(PCL 1.12 REQUIRED COMPONENTS common io features filters registration search surface)
# CGAL 5 is header-only; its Poisson reconstruction solves with Eigen.
find_package(CGAL 5.5 REQUIRED)
include(CGAL_Eigen3_support)
find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(PROJ 9 REQUIRED CONFIG)
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(TIFF REQUIRED)
find_package(tinyxml2 REQUIRED CONFIG)
find_package(tsl-robin-map 1.2 REQUIRED CONFIG)
find_package(nlohmann_json 3 REQUIRED CONFIG)
# dxflib (Debian's libdxflib-dev) ships a pkg-config file and no CMake package.
find_package(GDAL 3.6 REQUIRED CONFIG)
find_package(PkgConfig REQUIRED)
pkg_check_modules(DXFLIB REQUIRED IMPORTED_TARGET dxflib)
# Azure Kinect / Orbbec Femto recordings: FFmpeg's Matroska demuxer.
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil)

add_subdirectory(native)

if(VERDANT_BUILD_PYTHON)
  # Blender 3.4 on Debian runs the system Python 3.11; the module must be built for that
  # interpreter, never for another python3 that happens to come first on PATH.
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python the module is built for")
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 2.10 REQUIRED CONFIG)
  add_subdirectory(native/python)
endif()

if(VERDANT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED CONFIG)
  add_subdirectory(tests/native)
endif()

if(VERDANT_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks/peers)
endif()

if(VERDANT_FUZZ)
  add_subdirectory(fuzz)
endif()
