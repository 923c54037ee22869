# MPI for `mpirun -n N vbif run STUDY.toml` (apps/vbif/cmd_run.cc). Only the C
# bindings are needed; vbif calls MPI_Init only when launched by mpirun, so the
# plain program needs no MPI runtime (just the shared library it links).
# Without MPI (VBIF_WITH_MPI=OFF, or no MPI found) `vbif run` runs a study in
# one process and refuses to run under mpirun with more than one rank.
option(VBIF_WITH_MPI "Build vbif run with MPI (Open MPI: libopenmpi-dev)" ON)
if(VBIF_WITH_MPI)
  # FindMPI checks the C bindings with the C compiler.
  enable_language(C)
  find_package(MPI COMPONENTS C)
  if(NOT MPI_C_FOUND)
    message(WARNING "MPI not found: vbif run will run studies in one process only "
                    "(install libopenmpi-dev, or -DVBIF_WITH_MPI=OFF to silence this)")
  endif()
endif()

# Links vbif against MPI when it was found.
function(vbif_link_mpi target)
  if(TARGET MPI::MPI_C)
    target_link_libraries(${target} PRIVATE MPI::MPI_C)
    target_compile_definitions(${target} PRIVATE VBIF_HAVE_MPI=1)
  endif()
endfunction()

# Tells the apps tests where mpirun is (tests/apps/run_test.cc), when vbif has MPI.
function(vbif_mpi_tests target)
  if(TARGET ${target} AND TARGET MPI::MPI_C AND MPIEXEC_EXECUTABLE)
    target_compile_definitions(${target} PRIVATE VBIF_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  endif()
endfunction()
