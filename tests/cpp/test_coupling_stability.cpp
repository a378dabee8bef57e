// Robustness of the moving-boundary coupling: a body at lattice speed 0.1, a
// dense pack of bodies in contact, both 1e4 LBM steps without NaN; momentum of
// fluid + a freely moving particle in a closed periodic box without forcing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_coupling_common.h"

using namespace lbm::coupling;
using cpltest::Sim;

TEST(CouplingStability, BodyAtLatticeSpeed0p1For1e4Steps) {
  const int L = 16;
  Sim s(L, L, L, 0.6);
  double x[3] = {4.0, 8.0, 8.0};
  const double v[3] = {0.1, 0.03, -0.02};
  long long fallbacks = 0, uncovered = 0;
  double max_speed = 0.0;
  for (int k = 0; k < 10000; ++k) {
    Body b = cpltest::body_at(x[0], x[1], x[2]);
    for (int d = 0; d < 3; ++d) b.vcm[d] = v[d];
    b.omega[2] = 0.01;
    s.cpl.set_particles({cpltest::sphere(x[0], x[1], x[2], 3.5, 0), cpltest::sphere(x[0] + 1.5, x[1], x[2], 2.5, 0)},
                        {b});
    s.step();
    const lbm::FluidDiagnostics d = s.solver.diagnostics();
    ASSERT_LT(d.nonfinite_node, 0) << "step " << k;
    fallbacks += s.cpl.stats().fallbacks;
    uncovered += s.cpl.stats().uncovered;
    max_speed = std::max(max_speed, d.max_speed);
    for (int d = 0; d < 3; ++d) {
      x[d] += v[d];
      if (x[d] >= L) x[d] -= L;
      if (x[d] < 0) x[d] += L;
    }
  }
  std::printf("[ RESULT ] speed 0.1, 1e4 steps: max |u| = %.3f, refilled nodes %lld, simple-BB fallbacks %lld\n",
              max_speed, uncovered, fallbacks);
  EXPECT_LT(max_speed, 0.3);
  EXPECT_GT(uncovered, 1000);
}

TEST(CouplingStability, DensePackOfBodiesInContactFor1e4Steps) {
  // 8 two-sphere bodies on a 2x2x2 grid, spheres of neighbouring bodies
  // touching (gaps of zero or less than one node), the pack shearing and
  // rotating, driven flow through it.
  const int L = 20;
  Sim s(L, L, L, 0.7);
  s.set_force(1e-5, 0, 0);
  long long fallbacks = 0;
  double max_speed = 0.0;
  for (int k = 0; k < 10000; ++k) {
    std::vector<Sphere> sp;
    std::vector<Body> bodies;
    const double phase = 0.002 * k;
    for (int i = 0; i < 8; ++i) {
      const double cx = 5.0 + 10.0 * (i & 1), cy = 5.0 + 10.0 * ((i >> 1) & 1), cz = 5.0 + 10.0 * ((i >> 2) & 1);
      const double ang = phase * (i % 2 ? 1 : -1);
      Body b = cpltest::body_at(cx + 0.5 * std::sin(phase), cy, cz);
      b.vcm[0] = 0.5 * 0.002 * std::cos(phase);
      b.omega[2] = 0.002 * (i % 2 ? 1 : -1);
      const double ex = 2.0 * std::cos(ang), ey = 2.0 * std::sin(ang);
      sp.push_back(cpltest::sphere(b.xcm[0] + ex, b.xcm[1] + ey, cz, 3.2, i));
      sp.push_back(cpltest::sphere(b.xcm[0] - ex, b.xcm[1] - ey, cz, 3.2, i));
      bodies.push_back(b);
    }
    s.cpl.set_particles(sp, bodies);
    s.step();
    const lbm::FluidDiagnostics d = s.solver.diagnostics();
    ASSERT_LT(d.nonfinite_node, 0) << "step " << k;
    fallbacks += s.cpl.stats().fallbacks;
    max_speed = std::max(max_speed, d.max_speed);
  }
  std::printf("[ RESULT ] dense pack, 1e4 steps: max |u| = %.4f, simple-BB fallbacks %lld (%.2f per step)\n",
              max_speed, fallbacks, fallbacks / 1e4);
  EXPECT_LT(max_speed, 0.3);
  EXPECT_GT(fallbacks, 0);  // narrow gaps exist: the fallback path is exercised
}

// A free sphere (density 2) launched at 0.05 through fluid at rest in a fully
// periodic box, no forcing: the total momentum (fluid + particle) should stay
// at its initial value; refill/removal of nodes is the only source of drift.
TEST(CouplingStability, MomentumOfFluidPlusParticleStaysBounded) {
  const int L = 20;
  Sim s(L, L, L, 0.7);
  const double a = 4.0, rho_p = 2.0;
  const double m = rho_p * 4.0 / 3.0 * M_PI * a * a * a;
  double x[3] = {6.0, 10.2, 9.7}, v[3] = {0.05, 0.01, 0.0};
  // Include the fluid's initial momentum (at rest) and the particle's.
  const double p0[3] = {m * v[0], m * v[1], m * v[2]};
  double drift_max = 0.0, mass_change = 0.0;
  const int steps = 4000;
  for (int k = 0; k < steps; ++k) {
    Body b = cpltest::body_at(x[0], x[1], x[2]);
    for (int d = 0; d < 3; ++d) b.vcm[d] = v[d];
    s.cpl.set_particles({cpltest::sphere(x[0], x[1], x[2], a, 0)}, {b});
    s.step();
    // (step 0 flags the particle: that removes its volume of fluid once)
    if (k > 0) mass_change += s.cpl.stats().mass_created - s.cpl.stats().mass_destroyed;
    for (int d = 0; d < 3; ++d) {
      v[d] += s.cpl.force()[d] / m;
      x[d] += v[d];
      if (x[d] >= L) x[d] -= L;
      if (x[d] < 0) x[d] += L;
    }
    double pf[3], mass;
    s.fluid_momentum(pf, mass);
    const double p = std::hypot(pf[0] + m * v[0] - p0[0], pf[1] + m * v[1] - p0[1], pf[2] + m * v[2] - p0[2]);
    drift_max = std::max(drift_max, p / std::hypot(p0[0], p0[1]));
  }
  double pf[3], mass;
  s.fluid_momentum(pf, mass);
  std::printf("[ RESULT ] momentum drift (fluid+particle) over %d steps: max %.3f%% of the initial momentum; "
              "particle v = (%.4f, %.4f), net refill/removal mass change after insertion %.3g (%.2e of the fluid mass)\n",
              steps, 100 * drift_max, v[0], v[1], mass_change, mass_change / mass);
  EXPECT_LT(drift_max, 0.05);
  // the particle has shared its momentum with the fluid
  EXPECT_LT(v[0], 0.05);
}
