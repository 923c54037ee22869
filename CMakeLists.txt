cmake_minimum_required(VERSION 3.25)
project(vbif VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
# Shared by default: the libraries then carry their private dependencies
# (SUNDIALS) themselves, and an installed vbif needs nothing beyond the
# find_dependency calls of its package config (cmake/VbifInstall.cmake sets the
# install RPATHs; build-tree RPATHs are CMake's default).
option(BUILD_SHARED_LIBS "Build the vbif libraries as shared libraries" ON)

option(VBIF_BUILD_TESTS "Build the GoogleTest suites" ON)
option(VBIF_BUILD_EXAMPLES "Build the examples" ON)
option(VBIF_BUILD_BENCH "Build the benchmark programs bench/*.cc" ON)

include(GNUInstallDirs)

# Dependencies: Debian packages only (scripts/setup.sh installs them).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(NLopt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
# SUNDIALS: Debian's CMake package config drags in MPI/KLU/hypre targets, so the
# few serial libraries vbif uses are located directly (cmake/VbifSundials.cmake).
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(VbifSundials)
include(VbifMpi)
include(VbifLibrary)

set(VBIF_WARNINGS -Wall -Wextra -Wpedantic)

add_subdirectory(core)
add_subdirectory(tire)
add_subdirectory(continuation)
add_subdirectory(vehicle)
add_subdirectory(apps)
if(VBIF_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(VBIF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(VBIF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  vbif_mpi_tests(vbif_apps_tests)
endif()

include(VbifInstall)
