file(GLOB VBIF_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/vbif/*.cc)
add_executable(vbif ${VBIF_APP_SOURCES})
target_link_libraries(vbif PRIVATE vbif::vehicle Boost::program_options
  nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(vbif PRIVATE ${VBIF_WARNINGS})
vbif_link_mpi(vbif)
