file(GLOB VBIF_VEHICLE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(vbif_vehicle ${VBIF_VEHICLE_SOURCES})
add_library(vbif::vehicle ALIAS vbif_vehicle)
set_target_properties(vbif_vehicle PROPERTIES EXPORT_NAME vehicle OUTPUT_NAME vbif_vehicle)
target_include_directories(vbif_vehicle PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(vbif_vehicle PUBLIC vbif::core vbif::tire vbif::continuation
  PRIVATE tomlplusplus::tomlplusplus)
target_compile_options(vbif_vehicle PRIVATE ${VBIF_WARNINGS})
