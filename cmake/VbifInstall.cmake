# Installation and the CMake package config: find_package(vbif) gives the
# imported targets vbif::core, vbif::tire, vbif::continuation, vbif::vehicle
# and installs the `vbif` program.
#
# Linking of the private SUNDIALS dependency: core links the imported target
# vbif_sundials PRIVATE (through $<BUILD_INTERFACE:...>, so it never appears in
# the exported target file).
#  - Shared libraries (the default, BUILD_SHARED_LIBS=ON): libvbif_core.so
#    records its SUNDIALS DT_NEEDED entries itself; consumers need nothing.
#  - Static libraries (BUILD_SHARED_LIBS=OFF): consumers must link SUNDIALS, so
#    the package config re-creates vbif_sundials from an installed copy of
#    VbifSundials.cmake and adds it as a link-only dependency of vbif::core.
#
# find_dependency calls are derived from what the libraries actually link in
# their interface (public deps; for static libraries also the $<LINK_ONLY:...>
# private ones), so a new PUBLIC dependency added in a folder's CMakeLists.txt
# is picked up here without editing this file.
include(CMakePackageConfigHelpers)

set(VBIF_LIBRARY_TARGETS vbif_core vbif_tire vbif_continuation vbif_vehicle)
set(VBIF_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/vbif)

# Install RPATHs, relative to the installed files, so an installed tree can be
# moved: libraries find their siblings, the program finds the libraries.
file(RELATIVE_PATH _vbif_bin_to_lib ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_LIBDIR})
set_target_properties(${VBIF_LIBRARY_TARGETS} PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}
  INSTALL_RPATH "$ORIGIN")
set_target_properties(vbif PROPERTIES INSTALL_RPATH "$ORIGIN/${_vbif_bin_to_lib}")

# Public headers: <vbif/core/...>, <vbif/tire/...>, ...
foreach(dir core tire continuation vehicle)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${dir}/include/
    DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
    COMPONENT vbif_development
    FILES_MATCHING PATTERN "*.h" PATTERN "*.hpp" PATTERN "*.inl")
endforeach()

install(TARGETS ${VBIF_LIBRARY_TARGETS} EXPORT vbifTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT vbif_runtime
    NAMELINK_COMPONENT vbif_development
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT vbif_development
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT vbif_runtime)
install(TARGETS vbif RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT vbif_runtime)

install(EXPORT vbifTargets
  NAMESPACE vbif::
  FILE vbifTargets.cmake
  DESTINATION ${VBIF_INSTALL_CMAKEDIR}
  COMPONENT vbif_development)

# --- dependencies of the package config -------------------------------------
set(_vbif_interface_links)
set(VBIF_STATIC_SUNDIALS OFF)
foreach(tgt IN LISTS VBIF_LIBRARY_TARGETS)
  get_target_property(_links ${tgt} INTERFACE_LINK_LIBRARIES)
  if(_links)
    list(APPEND _vbif_interface_links ${_links})
  endif()
  get_target_property(_type ${tgt} TYPE)
  if(_type STREQUAL "STATIC_LIBRARY")
    get_target_property(_all ${tgt} LINK_LIBRARIES)
    if(_all MATCHES "vbif_sundials")
      set(VBIF_STATIC_SUNDIALS ON)
    endif()
  endif()
endforeach()
string(JOIN ";" _vbif_links_text ${_vbif_interface_links})

set(VBIF_CONFIG_DEPENDENCIES "find_dependency(Eigen3 3.4 NO_MODULE)\n")
if(_vbif_links_text MATCHES "NLopt::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(NLopt)\n")
endif()
if(_vbif_links_text MATCHES "nlohmann_json::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(nlohmann_json 3)\n")
endif()
if(_vbif_links_text MATCHES "tomlplusplus::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(tomlplusplus)\n")
endif()
if(_vbif_links_text MATCHES "Threads::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(Threads)\n")
endif()
if(_vbif_links_text MATCHES "OpenMP::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(OpenMP)\n")
endif()
if(_vbif_links_text MATCHES "LAPACK::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(LAPACK)\n")
elseif(_vbif_links_text MATCHES "BLAS::")
  string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(BLAS)\n")
endif()
string(REGEX MATCHALL "Boost::[A-Za-z0-9_]+" _vbif_boost "${_vbif_links_text}")
if(_vbif_boost)
  list(REMOVE_DUPLICATES _vbif_boost)
  list(TRANSFORM _vbif_boost REPLACE "^Boost::" "")
  list(REMOVE_ITEM _vbif_boost headers boost disable_autolinking dynamic_linking)
  string(JOIN " " _vbif_boost_components ${_vbif_boost})
  if(_vbif_boost_components)
    string(APPEND VBIF_CONFIG_DEPENDENCIES
      "find_dependency(Boost 1.74 COMPONENTS ${_vbif_boost_components})\n")
  else()
    string(APPEND VBIF_CONFIG_DEPENDENCIES "find_dependency(Boost 1.74)\n")
  endif()
endif()

if(VBIF_STATIC_SUNDIALS)
  install(FILES ${PROJECT_SOURCE_DIR}/cmake/VbifSundials.cmake
    DESTINATION ${VBIF_INSTALL_CMAKEDIR} COMPONENT vbif_development)
endif()

configure_package_config_file(
  ${PROJECT_SOURCE_DIR}/cmake/vbifConfig.cmake.in
  ${PROJECT_BINARY_DIR}/vbifConfig.cmake
  INSTALL_DESTINATION ${VBIF_INSTALL_CMAKEDIR})
# 0.x: minor versions may break the API.
write_basic_package_version_file(
  ${PROJECT_BINARY_DIR}/vbifConfigVersion.cmake
  VERSION ${PROJECT_VERSION}
  COMPATIBILITY SameMinorVersion)
install(FILES
  ${PROJECT_BINARY_DIR}/vbifConfig.cmake
  ${PROJECT_BINARY_DIR}/vbifConfigVersion.cmake
  DESTINATION ${VBIF_INSTALL_CMAKEDIR}
  COMPONENT vbif_development)
