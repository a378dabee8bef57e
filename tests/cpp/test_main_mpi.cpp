// main() of the C++ test executables (test_*.cpp), in place of
// GTest::gtest_main: the physics tests drive lbm::FluidSolver, whose block
// decomposition and halo exchange need MPI (one rank, MPI_COMM_SELF; see
// test_lbm_common.h).
#include <gtest/gtest.h>
#include <mpi.h>

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  MPI_Finalize();
  return rc;
}
