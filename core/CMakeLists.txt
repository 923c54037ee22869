vbif_add_library(core)
target_link_libraries(vbif_core PUBLIC Eigen3::Eigen PRIVATE $<BUILD_INTERFACE:vbif_sundials>)
