// Contact stability of the explicit fluid-particle coupling: the scene of
// tests/cpp/coupling_contact_scene.h (N glass spheres settling onto the floor
// of the 10.5 mm flume channel in water, the paper's contact model and
// coupling) for a list of LBM time steps. Prints, per dt_lbm, the largest
// cross-stream/vertical sphere speed in the second and the last fifth of the
// run and the largest fluid Mach number: spheres that settle at < 0.4 m/s but
// end up faster, with the fluid near Mach 0.5, are the instability of the
// sphere flume (docs/coupling.md, "Contact instability").
//
//   build/benchmarks/bench_contact_stability [--steps N] [--dt 1.8e-5,3.6e-5,7.2e-5]
//       [--flow 0.3] [--rho-s 2500] [--spheres 8] [--bulk-tau 1] [--no-hydro] [--no-average]
//       [--simple] [--no-conversion] [--no-galilean] [--neq] [--cs C] [--trace FILE]
#include <mpi.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "../tests/cpp/coupling_contact_scene.h"

namespace {

using contact_scene::Result;
using contact_scene::Setup;

std::vector<double> parse_list(const char *s) {
  std::vector<double> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::atof(item.c_str()));
  return out;
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);  // the scene runs lbm::FluidSolver on MPI_COMM_SELF
  Setup su;
  int steps = 3000;
  double flow = 0.0;
  int n_spheres = 1;
  std::vector<double> dts = {1.8e-5, 3.6e-5, 5.4e-5, 7.2e-5};
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--steps") && i + 1 < argc) {
      steps = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--dt") && i + 1 < argc) {
      dts = parse_list(argv[++i]);
    } else if (!std::strcmp(argv[i], "--flow") && i + 1 < argc) {
      flow = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--rho-s") && i + 1 < argc) {
      su.rho_s = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--no-hydro")) {
      su.hydro = false;
    } else if (!std::strcmp(argv[i], "--trace") && i + 1 < argc) {
      su.trace = argv[++i];
    } else if (!std::strcmp(argv[i], "--simple")) {
      su.coupling.interpolated = false;
    } else if (!std::strcmp(argv[i], "--no-conversion")) {
      su.coupling.conversion_force = false;
    } else if (!std::strcmp(argv[i], "--no-galilean")) {
      su.coupling.galilean_correction = false;
    } else if (!std::strcmp(argv[i], "--neq")) {
      su.coupling.refill = lbm::coupling::RefillMode::kEquilibriumPlusNonEq;
    } else if (!std::strcmp(argv[i], "--bulk-tau") && i + 1 < argc) {
      su.bulk_tau = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--cs") && i + 1 < argc) {
      su.cs_les = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--no-average")) {
      su.average = false;
    } else if (!std::strcmp(argv[i], "--spheres") && i + 1 < argc) {
      n_spheres = std::atoi(argv[++i]);
    } else {
      std::printf("usage: %s [--steps N] [--dt a,b,..] [--flow U] [--rho-s R] [--spheres N] [--bulk-tau T]\n"
                  "       [--no-hydro] [--no-average] [--simple] [--no-conversion] [--no-galilean] [--neq] [--cs C]\n"
                  "       [--trace FILE]\n",
                  argv[0]);
      MPI_Finalize();
      return std::strcmp(argv[i], "--help") ? 1 : 0;
    }
  }
  std::printf("# %d glass sphere(s) d = %.1f mm, rho_s = %.0f, in a 10.5 mm channel on a no-slip floor, flow %.2f m/s, "
              "%d LBM steps\n", n_spheres, 2e3 * su.radius, su.rho_s, flow, steps);
  std::printf("# %10s %4s %10s %12s %12s %8s %s\n", "dt_lbm[s]", "sub", "tau", "early|vz|", "late|vz|", "maxMa",
              "verdict");
  for (double dt : dts) {
    const Result r = contact_scene::run(su, dt, steps, flow, n_spheres);
    // the spheres settle at < 0.4 m/s: a fluid Mach number above 0.15 (0.4 m/s at the largest dt) is spurious
    const char *verdict = r.blew_up               ? "BLOW-UP"
                          : r.max_mach > 0.15     ? "UNSTABLE"
                          : r.late > 2.0 * r.early + 1e-4 ? "growing"
                                                          : "stable";
    std::printf("  %10.3g %4d %10.6f %12.4g %12.4g %8.3f %s", r.dt_lbm, r.substeps, r.tau, r.early, r.late,
                r.max_mach, verdict);
    if (r.blew_up) std::printf(" at LBM step %d", r.steps);
    std::printf("\n");
    std::fflush(stdout);
  }
  MPI_Finalize();
  return 0;
}
