file(GLOB VBIF_CONTINUATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(vbif_continuation ${VBIF_CONTINUATION_SOURCES})
add_library(vbif::continuation ALIAS vbif_continuation)
set_target_properties(vbif_continuation PROPERTIES EXPORT_NAME continuation OUTPUT_NAME vbif_continuation)
target_include_directories(vbif_continuation PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(vbif_continuation PUBLIC vbif::core)
target_compile_options(vbif_continuation PRIVATE ${VBIF_WARNINGS})
