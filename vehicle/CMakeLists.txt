vbif_add_library(vehicle)
target_link_libraries(vbif_vehicle PUBLIC vbif::core vbif::tire vbif::continuation
  PRIVATE tomlplusplus::tomlplusplus)
