# vbif_add_library(NAME): the library vbif_NAME (alias vbif::NAME, exported as
# NAME) from NAME/src/*.cc, with the public headers in NAME/include and vbif's
# warning flags. Each folder's CMakeLists.txt then states its dependencies.
function(vbif_add_library name)
  file(GLOB _sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
  add_library(vbif_${name} ${_sources})
  add_library(vbif::${name} ALIAS vbif_${name})
  set_target_properties(vbif_${name} PROPERTIES EXPORT_NAME ${name} OUTPUT_NAME vbif_${name})
  target_include_directories(vbif_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_options(vbif_${name} PRIVATE ${VBIF_WARNINGS})
endfunction()
