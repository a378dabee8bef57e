// The contact-stability scene of the coupling (shared by
// tests/cpp/test_coupling_contact_stability.cpp and
// benchmarks/bench_contact_stability.cpp): N glass spheres (d = 4 mm = 8 dx,
// rho_s = 2500 kg/m^3) released just above the no-slip floor of a 10.5 mm wide
// channel (the flume of Zhang et al. 2023, section 3.1) in water, the paper's
// contact model (linear spring kn = 2000 N/m, dashpot 0.03 kg/s, section 2.3,
// normal only), the project's coupling: Bouzidi links, momentum exchange,
// forces averaged over the current and previous LBM step (paper 2.2), DEM
// sub-cycling with the held force, analytic buoyancy. SI inputs, lattice units
// inside. See docs/coupling.md, "Contact instability".
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <vector>

#include "test_coupling_common.h"

namespace contact_scene {


// SI parameters of the glass-sphere flume (inputs/flume_spheres, paper 3.1).
struct Setup {
  double dx = 5e-4, nu = 1e-6, rho_f = 1000.0;
  double radius = 2e-3, rho_s = 2500.0;
  double kn = 2000.0, gamma_n = 0.03, g = 9.81;
  double dt_dem = 1.8e-5;
  double cs_les = 0.17;
  double bulk_tau = 0.0;  // 0 = TRT's own bulk viscosity; > 1/2: Dellar (2001) bulk relaxation
  bool hydro = true;    // false: the spheres do not feel the fluid (DEM check)
  bool average = true;  // false: the current step's force only
  const char *trace = nullptr;  // file: per LBM step, per sphere: step i x y z vx vy vz Fx Fy Fz (lattice units)
  lbm::coupling::CouplingOptions coupling;  // core options (--simple, --no-conversion, --no-galilean, --neq)
};

struct Result {
  double dt_lbm = 0, tau = 0;
  int substeps = 0;
  double early = 0, late = 0;  // max cross-stream/vertical sphere speed [m/s], second and last fifth of the run
  double max_mach = 0;
  bool blew_up = false;
  int steps = 0;
};

inline Result run(const Setup &su, double dt_lbm_req, int steps, double flow_speed, int n_spheres) {
  Result res;
  res.substeps = std::max(1, static_cast<int>(std::lround(dt_lbm_req / su.dt_dem)));
  const double dt = res.substeps * su.dt_dem;  // dt_lbm, a whole number of DEM steps
  res.dt_lbm = dt;
  // lattice units: dx = dt = rho_f = 1
  const double tau = 0.5 + 3.0 * su.nu * dt / (su.dx * su.dx);
  res.tau = tau;
  const double mass_unit = su.rho_f * su.dx * su.dx * su.dx;
  const double a = su.radius / su.dx;
  const double volume = 4.0 / 3.0 * M_PI * a * a * a;
  const double m = su.rho_s / su.rho_f * volume;
  const double k = su.kn * dt * dt / mass_unit;
  const double gam = su.gamma_n * dt / mass_unit;
  const double g = su.g * dt * dt / su.dx;
  const double weight_submerged = (m - volume) * g;  // analytic buoyancy (paper 2.2)
  // the flume's cross-section: W = 10.5 mm (21 nodes) between no-slip side
  // walls, no-slip floor, free-slip lid, periodic streamwise
  const int nx = 32, ny = 21, nz = 36;
  lbm::CollisionParams cp = cpltest::Sim::collision(tau);
  cp.smagorinsky_cs = su.cs_les;
  cp.bulk_tau = su.bulk_tau;
  lbm::BoxBoundaries walls;
  walls.face[2].type = walls.face[3].type = lbm::FaceType::kNoSlip;
  walls.face[4].type = lbm::FaceType::kNoSlip;
  walls.face[5].type = lbm::FaceType::kFreeSlip;
  cpltest::Sim s(nx, ny, nz, cp, walls);
  s.cpl.options() = su.coupling;
  // body force on the fluid for about flow_speed [m/s] at the lid (open channel, no particles)
  const double u_lat = flow_speed * dt / su.dx;
  s.set_force(u_lat > 0 ? 2.0 * s.nu() * u_lat / (double(nz) * nz) : 0.0, 0, 0);
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);

  const double lo[3] = {0.0, -0.5, -0.5}, hi[3] = {double(nx), ny - 0.5, nz - 0.5};
  // spheres on a staggered grid, 2 across the channel, touching the walls
  // or nearly so, layers 1.05 d apart from the floor up
  std::vector<std::array<double, 3>> x(n_spheres), v(n_spheres), f_prev(n_spheres);
  for (int i = 0; i < n_spheres; ++i) {
    const int layer = i / 4, col = i % 4;
    x[i] = {4.3 + 8.1 * col + 2.0 * (layer % 2), (col % 2 ? hi[1] - a - 0.1 : lo[1] + a + 0.1),
            lo[2] + a + 0.3 + 2.1 * a * layer};
    v[i] = {0, 0, 0};
    f_prev[i] = {0, 0, 0};
  }
  std::FILE *trace_file = su.trace ? std::fopen(su.trace, "w") : nullptr;
  bool first = true;
  std::vector<lbm::coupling::Sphere> spheres(n_spheres);
  std::vector<lbm::coupling::Body> bodies(n_spheres);
  std::vector<std::array<double, 3>> held(n_spheres), fc(n_spheres);
  auto contacts = [&]() {
    for (int i = 0; i < n_spheres; ++i) {
      fc[i] = {0.0, 0.0, -weight_submerged};
      for (int d = 1; d < 3; ++d) {
        const double dl = a - (x[i][d] - lo[d]), dh = a - (hi[d] - x[i][d]);
        if (dl > 0) fc[i][d] += k * dl - gam * v[i][d];
        if (dh > 0) fc[i][d] -= k * dh + gam * v[i][d];
      }
    }
    for (int i = 0; i < n_spheres; ++i)
      for (int j = i + 1; j < n_spheres; ++j) {
        double r[3], dist2 = 0.0;
        for (int d = 0; d < 3; ++d) {
          r[d] = x[j][d] - x[i][d];
          if (d == 0) r[d] -= nx * std::round(r[d] / nx);
          dist2 += r[d] * r[d];
        }
        const double dist = std::sqrt(dist2), overlap = 2 * a - dist;
        if (overlap <= 0) continue;
        double vn = 0.0;
        for (int d = 0; d < 3; ++d) vn += (v[j][d] - v[i][d]) * r[d] / dist;
        const double fn = k * overlap - gam * vn;  // linear spring-dashpot (paper 2.3), normal only
        for (int d = 0; d < 3; ++d) {
          fc[i][d] -= fn * r[d] / dist;
          fc[j][d] += fn * r[d] / dist;
        }
      }
  };
  for (int n = 0; n < steps; ++n) {
    for (int i = 0; i < n_spheres; ++i) {
      bodies[i] = cpltest::body_at(x[i][0], x[i][1], x[i][2]);
      for (int d = 0; d < 3; ++d) bodies[i].vcm[d] = v[i][d];
      spheres[i] = cpltest::sphere(x[i][0], x[i][1], x[i][2], a, i);
    }
    s.cpl.set_particles(spheres, bodies);
    s.step();
    const lbm::FluidDiagnostics diag = s.solver.diagnostics();
    if (diag.nonfinite_node >= 0 || !(diag.max_speed < 0.3 * std::sqrt(3.0))) {
      res.blew_up = true;
      res.steps = n;
      break;
    }
    res.max_mach = std::max(res.max_mach, diag.max_speed * std::sqrt(3.0));
    for (int i = 0; i < n_spheres; ++i)
      for (int d = 0; d < 3; ++d) {
        const double f = s.cpl.force()[3 * i + d];
        held[i][d] = !su.hydro ? 0.0 : (first || !su.average) ? f : 0.5 * (f + f_prev[i][d]);  // paper 2.2: mean of 2 steps
        f_prev[i][d] = f;
      }
    first = false;
    // DEM sub-steps: velocity Verlet with the held hydrodynamic force
    const double h_dem = 1.0 / res.substeps;
    for (int j = 0; j < res.substeps; ++j) {
      contacts();
      for (int i = 0; i < n_spheres; ++i)
        for (int d = 0; d < 3; ++d) {
          v[i][d] += 0.5 * h_dem * (held[i][d] + fc[i][d]) / m;
          x[i][d] += h_dem * v[i][d];
        }
      contacts();
      for (int i = 0; i < n_spheres; ++i) {
        for (int d = 0; d < 3; ++d) v[i][d] += 0.5 * h_dem * (held[i][d] + fc[i][d]) / m;
        if (x[i][0] >= nx) x[i][0] -= nx;
        if (x[i][0] < 0) x[i][0] += nx;
      }
    }
    if (trace_file)
      for (int i = 0; i < n_spheres; ++i)
        std::fprintf(trace_file, "%d %d %.6f %.6f %.6f %.6e %.6e %.6e %.6e %.6e %.6e\n", n, i, x[i][0], x[i][1], x[i][2],
                     v[i][0], v[i][1], v[i][2], held[i][0], held[i][1], held[i][2]);
    double vmax = 0.0;  // largest cross-stream/vertical sphere speed [m/s]
    for (int i = 0; i < n_spheres; ++i) vmax = std::max(vmax, std::hypot(v[i][1], v[i][2]) * su.dx / dt);
    if (n >= steps / 5 && n < 2 * steps / 5) res.early = std::max(res.early, vmax);
    if (n >= 4 * steps / 5) res.late = std::max(res.late, vmax);
    res.steps = n + 1;
  }
  if (trace_file) std::fclose(trace_file);
  return res;
}
}  // namespace contact_scene
