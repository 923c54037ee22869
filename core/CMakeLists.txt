file(GLOB VBIF_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(vbif_core ${VBIF_CORE_SOURCES})
add_library(vbif::core ALIAS vbif_core)
set_target_properties(vbif_core PROPERTIES EXPORT_NAME core OUTPUT_NAME vbif_core)
target_include_directories(vbif_core PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(vbif_core PUBLIC Eigen3::Eigen PRIVATE $<BUILD_INTERFACE:vbif_sundials>)
target_compile_options(vbif_core PRIVATE ${VBIF_WARNINGS})
