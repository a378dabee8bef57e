// Mass conservation of the particle links (docs/coupling.md, "Limitations"):
// linear Bouzidi interpolation leaks mass through a static pack of small
// spheres in a driven flow; `mass_conserving yes` (the node's rest population
// absorbs each link's excess) and `global` (the box's fluid nodes share it)
// conserve it to round-off and keep the interpolation's accuracy (Couette
// exact, Zick-Homsy drag within 3 %).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "test_coupling_common.h"

namespace {

// mean fluid density change over `steps` of a static pack of 20 five-sphere bodies
// (r 0.85-1.85 dx, like Sk-shrunk gravel constituents) in a driven periodic 16^3 box
double pack_density_drift(int mass_mode, int steps) {  // 0 no, 1 yes, 2 global
  const int L = 16;
  lbm::CollisionParams cp = cpltest::Sim::collision(0.5005);
  cp.smagorinsky_cs = 0.17;
  cpltest::Sim s(L, L, L, cp);
  s.cpl.options().mass_conserving = mass_mode != 0;
  s.cpl.options().mass_global = mass_mode == 2;
  s.set_force(2e-6, 0, 0);
  std::vector<lbm::coupling::Sphere> sp;
  std::vector<lbm::coupling::Body> bodies;
  cpltest::small_sphere_pack(L, 20, 1, sp, bodies);
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  double m0 = 0.0, mom[3];
  for (int t = 0; t <= steps; ++t) {
    s.cpl.set_particles(sp, bodies);
    s.step();
    if (t == 0) s.fluid_momentum(mom, m0);  // after the first flagging
  }
  double m1;
  s.fluid_momentum(mom, m1);
  return (m1 - m0) / m0;
}

}  // namespace

TEST(CouplingMass, BouzidiLeaksMassConservingLinksDoNot) {
  const double leak = pack_density_drift(0, 1500);
  const double fixed = pack_density_drift(1, 1500);
  const double global = pack_density_drift(2, 1500);
  std::printf("[ RESULT ] static pack, 1500 steps: relative fluid mass change Bouzidi %.3e, mass_conserving yes %.3e, "
              "global %.3e\n", leak, fixed, global);
  EXPECT_GT(std::fabs(leak), 2e-4);  // the leak this option exists for
  EXPECT_LT(std::fabs(fixed), lbm_test::bound(1e-12, 5e-8));
  EXPECT_LT(std::fabs(global), lbm_test::bound(1e-12, 5e-8));
}

TEST(CouplingMass, MassConservingLinksKeepZickHomsyDrag) {
  const cpltest::ZickHomsy &zh = cpltest::kZickHomsy[2];  // phi = 0.125
  const int L = static_cast<int>(std::lround(6.0 / std::cbrt(3.0 * zh.phi / (4.0 * M_PI))));
  const double a = L * std::cbrt(3.0 * zh.phi / (4.0 * M_PI));
  const double k0 = cpltest::kStokesStart;
  const cpltest::DragResult plain = cpltest::zick_homsy_drag(L, a, 0.8, 1e-6, 40000, 1e-5, nullptr, k0, 0);
  const cpltest::DragResult mc = cpltest::zick_homsy_drag(L, a, 0.8, 1e-6, 40000, 1e-5, nullptr, k0, 1);
  const cpltest::DragResult gl = cpltest::zick_homsy_drag(L, a, 0.8, 1e-6, 40000, 1e-5, nullptr, k0, 2);
  std::printf("[ RESULT ] Zick-Homsy phi=%.3f: K Bouzidi %.4f, mass_conserving yes %.4f, global %.4f, ZH %.3f\n", zh.phi,
              plain.K, mc.K, gl.K, zh.K);
  EXPECT_NEAR(mc.K / zh.K, 1.0, 0.03);
  EXPECT_NEAR(mc.K / plain.K, 1.0, 0.01);
  EXPECT_NEAR(gl.K / zh.K, 1.0, 0.03);
  EXPECT_NEAR(gl.K / plain.K, 1.0, 0.01);
}

// A sphere driven through a periodic box covers and uncovers nodes every few
// steps, so the set of fluid nodes that share the links' excess (`global`)
// changes while the run goes on: the fluid's mass must still change by exactly
// what covering and refilling took and gave (their account in stats()).
TEST(CouplingMass, GlobalRemovalFollowsAMovingBody) {
  const int L = 16;
  cpltest::Sim s(L, L, L, cpltest::Sim::collision(0.6));
  s.cpl.options().mass_conserving = true;
  s.cpl.options().mass_global = true;
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  double m0 = 0.0, mom[3], accounted = 0.0, x = 4.3;
  const double v = 0.02;
  for (int t = 0; t <= 600; ++t) {
    lbm::coupling::Body b = cpltest::body_at(x, 7.6, 8.2);
    b.vcm[0] = v;
    s.cpl.set_particles({cpltest::sphere(x, 7.6, 8.2, 3.3, 0), cpltest::sphere(x + 2.0, 7.6, 8.2, 2.1, 0)}, {b});
    s.step();
    if (t == 0) s.fluid_momentum(mom, m0);  // after the first flagging
    else accounted += s.cpl.stats().mass_created - s.cpl.stats().mass_destroyed;
    x += v;
  }
  double m1;
  s.fluid_momentum(mom, m1);
  std::printf("[ RESULT ] moving body, global removal, 600 steps: fluid mass change %.3e, covered/refilled %.3e, "
              "difference %.2e of the fluid mass\n", m1 - m0, accounted, (m1 - m0 - accounted) / m0);
  EXPECT_GT(std::fabs(accounted), 0.1);  // the body did cover and uncover nodes
  EXPECT_LT(std::fabs(m1 - m0 - accounted) / m0, lbm_test::bound(1e-12, 1e-7));
}
