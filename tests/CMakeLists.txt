find_package(GTest REQUIRED)
include(GoogleTest)

# The suites themselves are compiled at -O1 (after the build type's -O3, so
# it wins); the libraries they test keep the build type's flags. Measured on
# 2 cores: the suites' compile time 290 -> 214 s of CPU, the test run
# 19.8 -> 24.7 s (the reference models' fields are evaluated in the suites).
set(VBIF_TEST_OPT -O1)

# One GoogleTest executable per folder; every tests/<folder>/*.cc belongs to it.
function(vbif_test_suite folder)
  file(GLOB _src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cc)
  if(NOT _src)
    return()
  endif()
  set(_target vbif_${folder}_tests)
  add_executable(${_target} ${_src})
  target_link_libraries(${_target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main)
  target_include_directories(${_target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${_target} PRIVATE ${VBIF_WARNINGS} ${VBIF_TEST_OPT})
  target_compile_definitions(${_target} PRIVATE
    VBIF_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    VBIF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${_target} DISCOVERY_TIMEOUT 60)
endfunction()

vbif_test_suite(core vbif::core vbif_sundials)
vbif_test_suite(tire vbif::tire vbif_sundials)
vbif_test_suite(continuation vbif::continuation nlohmann_json::nlohmann_json)
vbif_test_suite(vehicle vbif::vehicle)
vbif_test_suite(apps vbif::vehicle nlohmann_json::nlohmann_json)
if(TARGET vbif_apps_tests)
  add_dependencies(vbif_apps_tests vbif)
endif()
