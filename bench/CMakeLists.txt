# Benchmark programs: every bench/<name>.cc becomes the executable
# bench_<name> (in build/bin/), linked to vbif::vehicle. scripts/bench.sh runs
# them all. No .cc files means no targets.
file(GLOB VBIF_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
foreach(src IN LISTS VBIF_BENCH_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(bench_${name} ${src})
  target_link_libraries(bench_${name} PRIVATE vbif::vehicle)
  # The textbook models shared with the tests.
  target_include_directories(bench_${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(bench_${name} PRIVATE ${VBIF_WARNINGS})
endforeach()
