// The contact instability of light particles in a narrow channel and its
// cure (docs/coupling.md, "Contact instability"). Scene:
// coupling_contact_scene.h, 8 glass spheres (rho_s / rho_f = 2.5, d = 8 dx)
// settling onto the floor of the 10.5 mm flume channel in water at rest, the
// paper's dt_lbm range. With the TRT collision's own bulk viscosity ((2/3) nu,
// tau - 1/2 = 4e-4) the spheres pump energy into a transverse acoustic mode of
// the channel through the lagged explicit coupling, until the fluid reaches
// Mach ~0.4 (the glass-sphere flume stopped at t = 0.15 s); the Dellar (2001)
// bulk relaxation with bulk_tau = 1 damps that mode and the spheres settle.
#include <gtest/gtest.h>

#include <cstdio>

#include "coupling_contact_scene.h"

TEST(CouplingContactStability, GlassSpheresInChannelNeedBulkViscosity) {
  contact_scene::Setup su;
  const int steps = 3000;  // 0.11 s at dt_lbm = 3.6e-5 s
  const contact_scene::Result plain = contact_scene::run(su, 3.6e-5, steps, 0.0, 8);
  su.bulk_tau = 1.0;
  const contact_scene::Result bulk = contact_scene::run(su, 3.6e-5, steps, 0.0, 8);
  std::printf("[ RESULT ] 8 glass spheres, dt_lbm 3.6e-5 s, %d steps: TRT max Mach %.3f, late sphere speed %.3f m/s;"
              " with bulk_tau 1: max Mach %.3f, late sphere speed %.3f m/s\n",
              steps, plain.max_mach, plain.late, bulk.max_mach, bulk.late);
  // the scene is unstable without the bulk viscosity (else this test checks nothing)
  EXPECT_TRUE(plain.blew_up || plain.max_mach > 0.2);
  // with it: no blow-up, the fluid stays slower than the settling spheres
  // (< 0.4 m/s = Mach 0.05 at this dt), the spheres come to rest on the floor
  EXPECT_FALSE(bulk.blew_up);
  EXPECT_LT(bulk.max_mach, 0.06);
  EXPECT_LT(bulk.late, 0.1);
  EXPECT_LT(bulk.late, bulk.early + 0.02);
}
