vbif_add_library(tire)
target_link_libraries(vbif_tire PUBLIC vbif::core)
