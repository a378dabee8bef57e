// Shared harness of the coupling tests: the shipped lbm::FluidSolver on one
// serial block (MPI_COMM_SELF, lattice units; test_lbm_common.h) with
// periodic box faces (or walls) and one ParticleCoupling registered as its
// hook, so that every step is the solver's coupled step (halo, the hook's
// update_geometry, second halo, walls, before_collide, kernel, after_step).
#pragma once

#include <cmath>
#include <random>
#include <vector>

#include "coupling_core.h"
#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_coupling_hook.h"
#include "lbm_lattice.h"
#include "lbm_solver.h"
#include "lbm_units.h"
#include "test_lbm_common.h"

namespace cpltest {

using lbm::coupling::Body;
using lbm::coupling::ParticleCoupling;
using lbm::coupling::Sphere;

struct Sim {
  int n[3];
  lbm::FluidSolver solver;
  // views of the solver's own (faces and collision parameters are fixed at
  // construction; the body force changes through set_force)
  lbm::Lattice &lat;
  const lbm::UnitConverter &units;
  const lbm::CollisionParams &cp;
  const lbm::BoxBoundaries &faces;
  ParticleCoupling cpl;

  // faces: box-face boundaries (default: all periodic)
  Sim(int nx, int ny, int nz, double tau, lbm::CollisionModel model = lbm::CollisionModel::kTRT,
      const lbm::BoxBoundaries &faces = lbm::BoxBoundaries())
      : Sim(nx, ny, nz, collision(tau, model), faces) {}
  Sim(int nx, int ny, int nz, const lbm::CollisionParams &p, const lbm::BoxBoundaries &f = lbm::BoxBoundaries())
      : n{nx, ny, nz},
        solver(lbm_test::serial_block(nx, ny, nz, f),
               lbm_test::serial_params(nx, ny, nz, f, p, lbm_test::test_precision())),
        lat(solver.lattice()),
        units(solver.units()),
        cp(solver.collision()),
        faces(solver.params().faces) {
    solver.add_hook(&cpl);
  }
  static lbm::CollisionParams collision(double tau, lbm::CollisionModel model = lbm::CollisionModel::kTRT) {
    lbm::CollisionParams p;
    p.model = model;
    p.tau = tau;
    return p;
  }
  double nu() const { return (cp.tau - 0.5) / 3.0; }
  // Body force density (lattice units = the body acceleration at dx = dt = rho = 1).
  void set_force(double fx, double fy, double fz) {
    const double a[3] = {fx, fy, fz};
    solver.set_body_acceleration_si(a);
  }
  void step() { solver.step(); }
  // Sum of u over owned fluid nodes (Guo-corrected) and the fluid node count.
  void fluid_velocity_sum(double sum[3], long long &count) const {
    sum[0] = sum[1] = sum[2] = 0.0;
    count = 0;
    for (int z = 0; z < n[2]; ++z)
      for (int y = 0; y < n[1]; ++y)
        for (int x = 0; x < n[0]; ++x) {
          const std::size_t c = lat.cell(x, y, z);
          if (lat.node_type(c) != lbm::kFluid) continue;
          double r, u[3];
          lat.moments(c, cp.force, r, u);
          for (int d = 0; d < 3; ++d) sum[d] += u[d];
          ++count;
        }
  }
  // Total fluid momentum sum rho u over owned fluid nodes.
  void fluid_momentum(double m[3], double &mass) const {
    m[0] = m[1] = m[2] = 0.0;
    mass = 0.0;
    for (int z = 0; z < n[2]; ++z)
      for (int y = 0; y < n[1]; ++y)
        for (int x = 0; x < n[0]; ++x) {
          const std::size_t c = lat.cell(x, y, z);
          if (lat.node_type(c) != lbm::kFluid) continue;
          double r, u[3];
          lat.moments(c, cp.force, r, u);
          for (int d = 0; d < 3; ++d) m[d] += r * u[d];
          mass += r;
        }
  }
  void init_uniform(double rho, const double u[3]) {
    for (std::size_t c = 0; c < lat.cell_count(); ++c) lat.set_equilibrium(c, rho, u);
  }
};

inline Sphere sphere(double x, double y, double z, double r, int body) {
  Sphere s;
  s.centre[0] = x;
  s.centre[1] = y;
  s.centre[2] = z;
  s.radius = r;
  s.body = body;
  return s;
}

inline Body body_at(double x, double y, double z) {
  Body b;
  b.xcm[0] = x;
  b.xcm[1] = y;
  b.xcm[2] = z;
  return b;
}

// A static random pack of `n_bodies` five-sphere bodies with small
// constituents (r = 0.85-1.85 dx, like Sk-shrunk gravel spheres) in an L^3
// box (the mass-conservation scene of test_coupling_mass.cpp and
// benchmarks/bench_link_mass.cpp).
inline void small_sphere_pack(int L, int n_bodies, unsigned seed, std::vector<Sphere> &spheres,
                              std::vector<Body> &bodies) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(0, L);
  spheres.clear();
  bodies.clear();
  for (int k = 0; k < n_bodies; ++k) {
    const double x = u(gen), y = u(gen), z = u(gen);
    bodies.push_back(body_at(x, y, z));
    for (int j = 0; j < 5; ++j) spheres.push_back(sphere(x + 1.2 * (j - 2), y + 0.5 * (j % 2), z, 0.85 + 0.5 * (j % 3), k));
  }
}

// Zick & Homsy (1982), Table 2, simple cubic array.
struct ZickHomsy {
  double phi, K;
};
inline const ZickHomsy kZickHomsy[4] = {{0.027, 2.008}, {0.064, 2.810}, {0.125, 4.292}, {0.216, 7.442}};

// The runs start from the flow past an isolated sphere (Stokes drag, K = 1:
// 2 to 7 times too fast for the arrays of the table), not from the answer, so
// they must relax to the table's K (relaxation time ~ L^2 / (4 pi^2 nu), a few
// hundred steps; the stopping rule asks < tol relative change per 100 steps).
inline constexpr double kStokesStart = 1.0;

// Drag coefficient K = F / (6 pi mu a U) of a fixed sphere of radius a in a
// periodic cube of side L in body-force driven Stokes flow, run to steady
// state. Zick & Homsy drive the array by a mean pressure gradient G; F is the
// total force per sphere, F = G L^3, and U is the superficial (Darcy) velocity,
// the volume flux per unit area = (1/L^3) * integral of u over the cell (u = 0
// in the solid). A body force g on the fluid only is a linear pressure field,
// so the flow is the same as with G = rho g; the momentum exchange measures
// F_ME = rho g N_fluid (the pressure part acting on the sphere volume is
// missing), hence
//   K = rho g L^3 / (6 pi mu a U_s),   U_s = sum_fluid u / L^3,
// i.e. K = F_ME / (6 pi mu a <u>_fluid (1 - phi_lat)^2), phi_lat = 1 - N_fluid/L^3.
struct DragResult {
  double K, force_me, force_balance, u_fluid, u_super, steps, fallbacks;
};
// k_guess > 0: start from the uniform velocity that drag coefficient would
// give (only shortens the run; the steady state does not depend on it).
inline DragResult zick_homsy_drag(int L, double a, double tau, double g, int max_steps, double tol = 1e-8,
                                  const double centre_offset[3] = nullptr, double k_guess = 0.0,
                                  int mass_mode = 0) {  // mass_conserving: 0 no, 1 yes, 2 global
  Sim s(L, L, L, tau);
  s.cpl.options().mass_conserving = mass_mode != 0;
  s.cpl.options().mass_global = mass_mode == 2;
  s.set_force(g, 0, 0);
  if (k_guess > 0.0) {
    const double phi = 4.0 / 3.0 * M_PI * a * a * a / (double(L) * L * L);
    const double u0[3] = {g * L * L * L / (6.0 * M_PI * s.nu() * a * k_guess) / (1.0 - phi), 0.0, 0.0};
    s.init_uniform(1.0, u0);
  }
  const double c0 = 0.5 * (L - 1) + (centre_offset ? centre_offset[0] : 0.0);
  const double c1 = 0.5 * (L - 1) + (centre_offset ? centre_offset[1] : 0.0);
  const double c2 = 0.5 * (L - 1) + (centre_offset ? centre_offset[2] : 0.0);
  s.cpl.set_particles({sphere(c0, c1, c2, a, 0)}, {body_at(c0, c1, c2)});
  double uold = 0.0;
  DragResult r{};
  for (int t = 1; t <= max_steps; ++t) {
    s.step();
    if (t % 100 == 0) {
      double sum[3];
      long long cnt;
      s.fluid_velocity_sum(sum, cnt);
      const double u = sum[0] / cnt;
      r.u_fluid = u;
      r.u_super = sum[0] / (double(L) * L * L);
      r.force_me = s.cpl.force()[0];
      r.force_balance = g * cnt;
      r.steps = t;
      if (std::fabs(u - uold) < tol * std::fabs(u)) break;
      uold = u;
    }
  }
  r.fallbacks = s.cpl.stats().fallbacks;
  const double mu = s.nu();
  r.K = g * double(L) * L * L / (6.0 * M_PI * mu * a * r.u_super);
  return r;
}

}  // namespace cpltest
