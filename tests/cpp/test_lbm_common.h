// Shared helpers for the lattice-core tests (test_lbm_*.cpp): a serial
// driver around the shipped lbm::FluidSolver (one block on MPI_COMM_SELF,
// lattice units dx = dt = rho0 = 1), so that every step is FluidSolver::step()
// (halo exchange, box-face walls, kernel; lbm_solver.h).
#pragma once

#include <mpi.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_decomposition.h"
#include "lbm_lattice.h"
#include "lbm_solver.h"
#include "lbm_units.h"

namespace lbm_test {

using namespace lbm;

// Storage precision the physics tests run with: ctest registers every such
// test twice, the second time with LBM_TEST_PRECISION=single
// (tests/cpp/CMakeLists.txt).
inline Precision test_precision() {
  const char *p = std::getenv("LBM_TEST_PRECISION");
  return p && std::strcmp(p, "single") == 0 ? Precision::kSingle : Precision::kDouble;
}
inline bool testing_single() { return test_precision() == Precision::kSingle; }
// Tolerance of a relative error whose double-precision bound is `t`: in
// single precision the error may be twice the double one or 1e-6, whichever
// is larger (the acceptance rule of docs/lbm_core.md, "Precision").
inline double prec_tol(double t) { return testing_single() ? std::fmax(2.0 * t, 1e-6) : t; }
// A bound that single precision does not meet by that rule: the measured
// single-precision value with a margin of ~3 (listed, with the double value,
// in docs/lbm_core.md, "Precision"; float arithmetic resolves ~6e-8 of the
// populations, which steady weakly driven flows accumulate).
inline double bound(double double_bound, double single_bound) {
  return testing_single() ? single_bound : double_bound;
}

// One block holding the whole nx x ny x nz lattice on MPI_COMM_SELF; a
// dimension is periodic where its lower face is. MPI must be initialised (the
// tests' main, test_main_mpi.cpp, and the benchmark drivers do it).
inline BlockDecomposition serial_block(int nx, int ny, int nz, const BoxBoundaries &faces) {
  const int n[3] = {nx, ny, nz}, grid[3] = {1, 1, 1};
  bool periodic[3];
  for (int d = 0; d < 3; ++d) periodic[d] = faces.face[2 * d].type == FaceType::kPeriodic;
  return decompose_uniform(n, grid, periodic, MPI_COMM_SELF);
}

// Solver parameters in lattice units: box [0, n), the collision p with its
// force density p.force given as the body acceleration (dx = dt = rho = 1:
// FluidSolver::set_body_acceleration_si turns it into the same force
// density), no periodic NaN/Mach checks (the tests check what they need).
inline SolverParams serial_params(int nx, int ny, int nz, const BoxBoundaries &faces, const CollisionParams &p,
                                  Precision prec) {
  SolverParams sp;
  const int n[3] = {nx, ny, nz};
  for (int d = 0; d < 3; ++d) {
    sp.box_lo[d] = 0.0;
    sp.box_hi[d] = n[d];
    sp.body_acceleration_si[d] = p.force[d];
  }
  sp.units = UnitConverter(1.0, 1.0, 1.0);
  sp.collision = p;
  sp.faces = faces;
  sp.check_every = 0;
  sp.precision = prec;
  return sp;
}

// A FluidSolver with the whole lattice; lat, faces, periodic and params are
// views of the solver's own (the solver takes faces and collision parameters
// at construction only).
struct Sim {
  FluidSolver solver;
  Lattice &lat;
  const BoxBoundaries &faces;
  const bool (&periodic)[3];
  const CollisionParams &params;

  Sim(int nx, int ny, int nz, const BoxBoundaries &f, const CollisionParams &p,
      Precision prec = test_precision())
      : solver(serial_block(nx, ny, nz, f), serial_params(nx, ny, nz, f, p, prec)),
        lat(solver.lattice()),
        faces(solver.params().faces),
        periodic(solver.decomposition().periodic),
        params(solver.collision()) {}
  void step() { solver.step(); }
  void steps(int n) {
    for (int s = 0; s < n; ++s) step();
  }
  // Velocity component `comp` along the line x[dim] = 0..n-1 at the other coordinates = 0.
  std::vector<double> profile(int dim, int comp) const {
    const int n[3] = {lat.nx(), lat.ny(), lat.nz()};
    std::vector<double> u(n[dim]);
    for (int k = 0; k < n[dim]; ++k) {
      int x[3] = {0, 0, 0};
      x[dim] = k;
      double rho, v[3];
      lat.moments(lat.cell(x[0], x[1], x[2]), params.force, rho, v);
      u[k] = v[comp];
    }
    return u;
  }
  // Mass of the owned nodes from their post-collision populations.
  double mass() const {
    long double m = 0;
    for (int z = 0; z < lat.nz(); ++z)
      for (int y = 0; y < lat.ny(); ++y)
        for (int x = 0; x < lat.nx(); ++x) {
          const std::size_t c = lat.cell(x, y, z);
          if (lat.node_type(c) != kFluid) continue;
          for (int i = 0; i < kQ; ++i) m += lat.post(i, c);
        }
    return static_cast<double>(m);
  }
  // Run until the profile stops changing (relative max change over `check`
  // steps below tol) or max_steps; returns the steps taken.
  int run_to_steady(int dim, int comp, double tol, int max_steps, int check = 500) {
    std::vector<double> prev = profile(dim, comp);
    int s = 0;
    while (s < max_steps) {
      steps(check);
      s += check;
      std::vector<double> cur = profile(dim, comp);
      double dmax = 0, umax = 1e-300;
      for (std::size_t k = 0; k < cur.size(); ++k) {
        dmax = std::fmax(dmax, std::fabs(cur[k] - prev[k]));
        umax = std::fmax(umax, std::fabs(cur[k]));
      }
      prev = cur;
      if (dmax < tol * umax) break;
    }
    return s;
  }
};

inline double l2_rel(const std::vector<double> &num, const std::vector<double> &ref) {
  double e = 0, r = 0;
  for (std::size_t k = 0; k < num.size(); ++k) {
    e += (num[k] - ref[k]) * (num[k] - ref[k]);
    r += ref[k] * ref[k];
  }
  return std::sqrt(e / r);
}

inline BoxBoundaries periodic_box() { return BoxBoundaries{}; }

// Force-driven flow in the square duct [0,1]^2 (no-slip walls, side H nodes):
// series solution (e.g. White, Viscous Fluid Flow) at (Y, Z) in units of H,
// odd terms m, n < terms.
inline double square_duct_velocity(double G, double H, double nu, double Y, double Z, int terms = 200) {
  double u = 0;
  for (int m = 1; m < terms; m += 2)
    for (int n = 1; n < terms; n += 2)
      u += 16.0 * G * H * H / (nu * std::pow(M_PI, 4) * m * n * (m * m + n * n)) * std::sin(m * M_PI * Y) *
           std::sin(n * M_PI * Z);
  return u;
}

// The 16^2 square duct (TRT 3/16, tau 0.8, G = 1e-5, no-slip on y and z) run
// to steady state (at most max_steps): L2 relative error of u_x against the
// series with `terms` terms.
inline double square_duct_error(Precision prec, int max_steps, int terms) {
  const int H = 16;
  CollisionParams p;
  p.tau = 0.8;
  const double nu = (p.tau - 0.5) / 3.0, G = 1e-5;
  p.force[0] = G;
  BoxBoundaries f;
  for (int k = 2; k < 6; ++k) f.face[k].type = FaceType::kNoSlip;
  Sim s(1, H, H, f, p, prec);
  s.run_to_steady(1, 0, 1e-12, max_steps);
  double e2 = 0, r2 = 0;
  for (int z = 0; z < H; ++z)
    for (int y = 0; y < H; ++y) {
      const double ref = square_duct_velocity(G, H, nu, (y + 0.5) / H, (z + 0.5) / H, terms);
      double rho, u[3];
      s.lat.moments(s.lat.cell(0, y, z), p.force, rho, u);
      e2 += (u[0] - ref) * (u[0] - ref);
      r2 += ref * ref;
    }
  return std::sqrt(e2 / r2);
}

}  // namespace lbm_test
