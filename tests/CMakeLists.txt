find_package(GTest REQUIRED)
include(GoogleTest)

# The suites themselves are compiled at -O1 (after the build type's -O3, so
# it wins); the libraries they test keep the build type's flags. Measured on
# 2 cores: the suites' compile time 290 -> 214 s of CPU, the test run
# 19.8 -> 24.7 s (the reference models' fields are evaluated in the suites).
set(VBIF_TEST_OPT -O1)

# One GoogleTest executable per folder; every tests/<folder>/*.cc belongs to it.
# vbif_test_suite(folder [libraries...] [GROUP name filter]...): each GROUP's
# tests (a --gtest_filter list) run as one CTest test, in one process, and
# are left out of the per-test discovery.
function(vbif_test_suite folder)
  file(GLOB _src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cc)
  if(NOT _src)
    return()
  endif()
  set(_libs)
  set(_groups)
  set(_exclude)
  set(_args ${ARGN})
  list(LENGTH _args _n)
  set(_i 0)
  while(_i LESS _n)
    list(GET _args ${_i} _a)
    if(_a STREQUAL "GROUP")
      math(EXPR _j "${_i} + 1")
      math(EXPR _k "${_i} + 2")
      list(GET _args ${_j} _name)
      list(GET _args ${_k} _filter)
      list(APPEND _groups "${_name}|${_filter}")
      if(_exclude)
        set(_exclude "${_exclude}:${_filter}")
      else()
        set(_exclude "${_filter}")
      endif()
      math(EXPR _i "${_i} + 3")
    else()
      list(APPEND _libs ${_a})
      math(EXPR _i "${_i} + 1")
    endif()
  endwhile()
  set(_target vbif_${folder}_tests)
  add_executable(${_target} ${_src})
  target_link_libraries(${_target} PRIVATE ${_libs} GTest::gtest GTest::gtest_main)
  target_include_directories(${_target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${_target} PRIVATE ${VBIF_WARNINGS} ${VBIF_TEST_OPT})
  target_compile_definitions(${_target} PRIVATE
    VBIF_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    VBIF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(_exclude)
    gtest_discover_tests(${_target} DISCOVERY_TIMEOUT 60 TEST_FILTER "-${_exclude}")
  else()
    gtest_discover_tests(${_target} DISCOVERY_TIMEOUT 60)
  endif()
  foreach(_g IN LISTS _groups)
    string(REPLACE "|" ";" _g "${_g}")
    list(GET _g 0 _name)
    list(GET _g 1 _filter)
    add_test(NAME ${_name} COMMAND ${_target} --gtest_filter=${_filter})
    # Every test of the group ran and passed (a filter that no longer
    # matches a test, say after a rename, fails instead of passing empty).
    string(REGEX MATCHALL ":" _colons "${_filter}")
    list(LENGTH _colons _count)
    math(EXPR _count "${_count} + 1")
    # COST: started first (as on a fresh clone CTest has no timings yet, and
    # the groups, defined last, would otherwise run last, on one core).
    set_tests_properties(${_name} PROPERTIES
      PASS_REGULAR_EXPRESSION "\\[  PASSED  \\] ${_count} tests?\\."
      FAIL_REGULAR_EXPRESSION "\\[  FAILED  \\]"
      COST 1000)
  endforeach()
endfunction()

vbif_test_suite(core vbif::core vbif_sundials)
vbif_test_suite(tire vbif::tire vbif_sundials)
vbif_test_suite(continuation vbif::continuation nlohmann_json::nlohmann_json)
# The car's orbit tests that read one 5 deg study (tests/vehicle/orbits_test.cc:
# Study5(), Study5Unchecked(), ~50 s and ~15 s to compute, kept in a static)
# each run in one process, so that it is computed once and not once per test.
vbif_test_suite(vehicle vbif::vehicle
  GROUP CarOrbits.Study5Checked
    "CarOrbits.Gamma5SteepSegmentOrbitsAgreePerSegmentOrSayWhyNot:CarOrbits.Gamma5TwoStabilityChangesWithinOneStepAreReportedAsCvodeHasThem"
  GROUP CarOrbits.Study5Unchecked
    "CarOrbits.EstimatedStabilityOnTheSteepSegmentsIsCvodes:CarOrbits.StabilityReturnIsLocatedOnEachSteepSegmentWhereCvodeHasItOnTheCircle:CarOrbits.WheelStandstillEventsAreRecordedOnEveryPath")
vbif_test_suite(apps vbif::vehicle nlohmann_json::nlohmann_json)
if(TARGET vbif_apps_tests)
  add_dependencies(vbif_apps_tests vbif)
endif()
