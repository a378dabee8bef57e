# C++ unit tests (GoogleTest from Debian's googletest/libgtest-dev); one
# executable per test_*.cpp file, each registered with ctest.
find_package(GTest REQUIRED)
file(GLOB LBM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${LBM_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE lbm_core GTest::gtest GTest::gtest_main lbm_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endforeach()
# The physics tests again with single-precision population storage
# (test_lbm_common.h: test_precision(), prec_tol()).
foreach(name test_lbm_flow test_coupling_bouzidi test_coupling_contact test_coupling_mass test_coupling_stokes
        test_coupling_stability)
  gtest_discover_tests(${name} TEST_PREFIX "single." DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "LBM_TEST_PRECISION=single")
endforeach()

# ---- MPI tests (halo exchange, block decomposition, VTK output) ------------
# Each mpi_test_*.cpp listed here has its own
# main() (MPI_Init + gtest) and runs under mpirun with 1, 2 and 4 ranks
# (--oversubscribe: CI has 2 cores). Not picked up by the test_*.cpp glob.
set(LBM_MPI_TESTS mpi_test_halo mpi_test_vtk)
set(LBM_MPI_TEST_DEFS "")
if(EXISTS ${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_collision.cpp)
  list(APPEND LBM_MPI_TEST_DEFS LBM_TEST_HAVE_KERNEL=1)
endif()
if(EXISTS ${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_boundary.cpp)
  list(APPEND LBM_MPI_TEST_DEFS LBM_TEST_HAVE_BOUNDARY=1)
endif()
foreach(name ${LBM_MPI_TESTS})
  if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${name}.cpp)
    continue()
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE lbm_core GTest::gtest lbm_warnings)
  target_compile_definitions(${name} PRIVATE ${LBM_MPI_TEST_DEFS})
  foreach(np 1 2 4)
    add_test(NAME ${name}_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} --oversubscribe ${MPIEXEC_PREFLAGS}
                     $<TARGET_FILE:${name}> ${MPIEXEC_POSTFLAGS})
    set_tests_properties(${name}_np${np} PROPERTIES
      PROCESSORS ${np} TIMEOUT 600
      ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1")
  endforeach()
endforeach()
# ---- end MPI tests ---------------------------------------------------------
