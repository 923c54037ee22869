file(GLOB VBIF_TIRE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(vbif_tire ${VBIF_TIRE_SOURCES})
add_library(vbif::tire ALIAS vbif_tire)
set_target_properties(vbif_tire PROPERTIES EXPORT_NAME tire OUTPUT_NAME vbif_tire)
target_include_directories(vbif_tire PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(vbif_tire PUBLIC vbif::core)
target_compile_options(vbif_tire PRIVATE ${VBIF_WARNINGS})
