# C++ unit tests (GoogleTest from Debian's googletest/libgtest-dev); one
# executable per test_*.cpp file (but test_main_mpi.cpp, their main), each
# registered with ctest.
find_package(GTest REQUIRED)
file(GLOB LBM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
# The tests' main(): MPI_Init / RUN_ALL_TESTS / MPI_Finalize (the physics
# tests drive lbm::FluidSolver on MPI_COMM_SELF), instead of GTest::gtest_main.
list(FILTER LBM_TEST_SOURCES EXCLUDE REGEX "/test_main_mpi\\.cpp$")
add_library(lbm_test_main STATIC ${CMAKE_CURRENT_SOURCE_DIR}/test_main_mpi.cpp)
target_link_libraries(lbm_test_main PUBLIC GTest::gtest MPI::MPI_CXX PRIVATE lbm_warnings)
foreach(src ${LBM_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  # lattice-core tests see only the lattice core's library
  if(name MATCHES "^test_lbm_")
    target_link_libraries(${name} PRIVATE lbm_lattice GTest::gtest lbm_test_main lbm_warnings)
  else()
    target_link_libraries(${name} PRIVATE lbm_coupling GTest::gtest lbm_test_main lbm_warnings)
  endif()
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
foreach(name ${LBM_MPI_TESTS})
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE lbm_lattice GTest::gtest lbm_warnings)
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

# The layer check (cmake/check_layers.cmake) rejects an upward include: a
# lattice-core file of the fixture includes a coupling header.
add_test(NAME layer_check_rejects_an_upward_include
         COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/tests/data/layers_upward
                 -P ${CMAKE_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(layer_check_rejects_an_upward_include PROPERTIES
  PASS_REGULAR_EXPRESSION "lbm_fixture.h \\(layer 0\\) includes \"coupling_fixture.h\" \\(layer 1\\)")
