# A tiny downstream project built by scripts/test.sh against an *installed*
# vbif (cmake --install build --prefix <tmp>; CMAKE_PREFIX_PATH=<tmp>). It is
# not part of the main build or of ctest: it checks the package config.
cmake_minimum_required(VERSION 3.25)
project(vbif_consumer LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(vbif 0.1 REQUIRED)

add_executable(vbif_consumer main.cc)
target_link_libraries(vbif_consumer PRIVATE vbif::vehicle)
