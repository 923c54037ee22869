vbif_add_library(vehicle)
find_package(Threads REQUIRED)
target_link_libraries(vbif_vehicle PUBLIC vbif::core vbif::tire vbif::continuation
  PRIVATE tomlplusplus::tomlplusplus Threads::Threads NLopt::nlopt)
