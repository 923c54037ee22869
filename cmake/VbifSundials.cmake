# Locates the serial SUNDIALS 6 libraries vbif uses and defines the imported
# target vbif_sundials (KINSOL, CVODE, serial N_Vector, dense matrix and solver).
find_path(VBIF_SUNDIALS_INCLUDE_DIR sundials/sundials_context.h REQUIRED)
set(_vbif_sundials_libs)
foreach(lib kinsol cvode nvecserial sunmatrixdense sunlinsoldense)
  find_library(VBIF_SUNDIALS_${lib} NAMES sundials_${lib} REQUIRED)
  list(APPEND _vbif_sundials_libs ${VBIF_SUNDIALS_${lib}})
endforeach()
if(NOT TARGET vbif_sundials)
  add_library(vbif_sundials INTERFACE IMPORTED GLOBAL)
  set_target_properties(vbif_sundials PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${VBIF_SUNDIALS_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${_vbif_sundials_libs}")
endif()
