// liggghts_lbm: the stock LIGGGHTS driver (same command line: -in, -var, -log,
// -echo, -screen, ...) plus this project's fix styles.
#include <mpi.h>

#include <cstring>
#include <vector>

#include "input.h"
#include "lammps.h"
#include "style_registry.h"

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  // LIGGGHTS 3.8 writes to the screen without checking it while reading a
  // multisphere template file with comment lines (InputMultisphere::clmpfile):
  // with -screen none that is a null FILE* and a segfault. /dev/null silences
  // the screen just as well.
  std::vector<char *> args(argv, argv + argc);
  char dev_null[] = "/dev/null";
  for (int i = 1; i + 1 < argc; ++i) {
    if ((std::strcmp(args[i], "-screen") == 0 || std::strcmp(args[i], "-sc") == 0) &&
        std::strcmp(args[i + 1], "none") == 0)
      args[i + 1] = dev_null;
  }
  {
    LAMMPS_NS::LAMMPS lammps(argc, args.data(), MPI_COMM_WORLD);
    lbm::register_project_styles(&lammps);
    lammps.input->file();
  }
  MPI_Finalize();
  return 0;
}
