// Mass conservation of the particle links: a static random pack of 60
// five-sphere bodies with small constituents (r = 0.85-1.85 dx, like
// Sk-shrunk gravel spheres) in a 24^3 periodic box, flow driven through it,
// tau 0.5005 + LES 0.17 (the flume's regime). Prints the fluid's mean density
// after 3900 steps for Bouzidi (the paper's rule) and half-way bounce-back:
// linear Bouzidi interpolation is not mass-conserving (net mass per link
// (1 - 2q)(f(x_ff) - f(x_f)) for q < 1/2, (1 - 1/2q)(f_i - f_ib)(x_f) else),
// simple bounce-back is. See docs/coupling.md, "Limitations".
//
//   build/benchmarks/bench_link_mass
#include <mpi.h>

#include <cstdio>
#include <vector>

#include "../tests/cpp/test_coupling_common.h"

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);  // the solver runs on MPI_COMM_SELF
  for (int interp = 1; interp >= 0; --interp) {
    const int L = 24;
    lbm::CollisionParams cp = cpltest::Sim::collision(0.5005);
    cp.smagorinsky_cs = 0.17;
    cpltest::Sim s(L, L, L, cp);
    s.cpl.options().interpolated = interp != 0;
    s.set_force(2e-6, 0, 0);
    std::vector<lbm::coupling::Sphere> sp;
    std::vector<lbm::coupling::Body> bodies;
    cpltest::small_sphere_pack(L, 60, 1, sp, bodies);
    const double zero[3] = {0, 0, 0};
    s.init_uniform(1.0, zero);
    double m0 = 0.0;
    long long n0 = 0;
    for (int t = 0; t < 4000; ++t) {
      s.cpl.set_particles(sp, bodies);
      s.step();
      if (t == 99 || t == 3999) {
        double mom[3], mass, vel[3];
        long long cnt;
        s.fluid_momentum(mom, mass);
        s.fluid_velocity_sum(vel, cnt);
        if (t == 99) {
          m0 = mass;
          n0 = cnt;
        } else {
          std::printf("%-8s fluid nodes %lld, mean rho %.6f -> %.6f over 3900 steps (%.2e per step), max |u| %.4f\n",
                      interp ? "bouzidi" : "simple", cnt, m0 / n0, mass / cnt, (mass / cnt - m0 / n0) / 3900,
                      s.solver.diagnostics().max_speed);
        }
      }
    }
  }
  MPI_Finalize();
  return 0;
}
