// Stokes-flow validation of the coupling with the core's kernel:
//   * drag on a simple cubic periodic array of fixed spheres against Zick &
//     Homsy (1982), Table 2 (a ~ 6 lattice units, tau = 0.8, TRT 3/16);
//   * torque on a rotating sphere against 8 pi mu a^3 Omega;
//   * Galilean invariance: moving sphere in still fluid vs fluid past a fixed
//     sphere;
//   * multisphere consistency: unions equal to one sphere; a dumbbell rotated
//     by 90 degrees gets the rotated force.
// Numbers printed with [ RESULT ] go into docs/coupling.md.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_coupling_common.h"

using namespace lbm::coupling;
using cpltest::Sim;

TEST(CouplingStokes, ZickHomsyDragWithin3Percent) {
  for (const cpltest::ZickHomsy &zh : cpltest::kZickHomsy) {
    const int L = static_cast<int>(std::lround(6.0 / std::cbrt(3.0 * zh.phi / (4.0 * M_PI))));
    const double a = L * std::cbrt(3.0 * zh.phi / (4.0 * M_PI));
    const cpltest::DragResult r = cpltest::zick_homsy_drag(L, a, 0.8, 1e-6, 40000, 1e-5, nullptr, cpltest::kStokesStart);
    const double err = r.K / zh.K - 1.0;
    std::printf("[ RESULT ] Zick-Homsy phi=%.3f L=%d a=%.3f K=%.4f (ZH %.3f) err=%+.2f%% steps=%.0f F_ME/F_bal-1=%.1e\n",
                zh.phi, L, a, r.K, zh.K, 100 * err, r.steps, r.force_me / r.force_balance - 1.0);
    EXPECT_LT(std::fabs(err), 0.03) << "phi=" << zh.phi;
    // Momentum exchange equals the applied body force at steady state.
    EXPECT_NEAR(r.force_me / r.force_balance, 1.0, 1e-3);
    EXPECT_EQ(r.fallbacks, 0);
  }
}

namespace {
// Torque on a sphere of radius a rotating with Omega about z in a periodic box.
double rotating_torque(int L, double a, double omega, int steps, double *tx_ty = nullptr) {
  Sim s(L, L, L, 0.8);
  const double c = 0.5 * (L - 1) + 0.1;
  Body b = cpltest::body_at(c, c, c);
  b.omega[2] = omega;
  s.cpl.set_particles({cpltest::sphere(c, c, c, a, 0)}, {b});
  double t_prev = 0.0, t = 0.0;
  for (int k = 1; k <= steps; ++k) {
    s.step();
    if (k % 200 == 0) {
      t = s.cpl.torque()[2];
      if (std::fabs(t - t_prev) < 1e-6 * std::fabs(t)) break;
      t_prev = t;
    }
  }
  if (tx_ty) *tx_ty = std::hypot(s.cpl.torque()[0], s.cpl.torque()[1]);
  return t / (8.0 * M_PI * s.nu() * a * a * a * omega);
}
}  // namespace

// The periodic images (a cubic array of co-rotating spheres) reduce the torque
// by O(phi); at a = 6, L = 48 (phi = 0.8 %) the box is large enough.
TEST(CouplingStokes, RotatingSphereTorqueWithin3Percent) {
  double txy = 0.0;
  const double ratio = rotating_torque(48, 6.0, 1e-3, 6000, &txy);
  std::printf("[ RESULT ] rotating sphere a=6 L=48: T/(8 pi mu a^3 Omega) = %.4f (err %+.2f%%), |T_xy|/T_z = %.1e\n",
              -ratio, 100 * (-ratio - 1.0), txy / std::fabs(ratio * 8.0 * M_PI * (0.3 / 3.0) * 216e-3));
  // The fluid resists the rotation: torque opposite to Omega.
  EXPECT_LT(std::fabs(-ratio - 1.0), 0.03);
}

namespace {
struct GalileanResult {
  double K;     // g L^3 / (6 pi mu a U_rel,superficial)
  double F;     // time-averaged momentum-exchange force
  double Fbal;  // g * mean number of fluid nodes
};
// Sphere moving with velocity V (x) through fluid driven by a body force g
// along x (V = 0: fixed sphere, fluid flows past it). Averages over the last
// `window` steps (a whole number of lattice spacings travelled).
GalileanResult galilean_case(double V, int steps, int window, bool gi = true) {
  const int L = 24;
  const double a = 6.0;
  const double g = 1e-6;
  Sim s(L, L, L, 0.8);
  s.cpl.options().galilean_correction = gi;
  const double phi = 4.0 / 3.0 * M_PI * a * a * a / (L * L * L);
  const double urel = g * L * L * L / (6.0 * M_PI * s.nu() * a * 2.81) / (1.0 - phi);
  const double u0[3] = {V + urel, 0.0, 0.0};
  s.init_uniform(1.0, u0);
  s.set_force(g, 0, 0);
  double x = 0.5 * (L - 1);
  double Fsum = 0.0, usum = 0.0, nsum = 0.0;
  for (int k = 0; k < steps; ++k) {
    Body b = cpltest::body_at(x, 0.5 * (L - 1) + 0.2, 0.5 * (L - 1) - 0.1);
    b.vcm[0] = V;
    s.cpl.set_particles({cpltest::sphere(b.xcm[0], b.xcm[1], b.xcm[2], a, 0)}, {b});
    s.step();
    if (k >= steps - window) {
      Fsum += s.cpl.force()[0];
      double sum[3];
      long long cnt;
      s.fluid_velocity_sum(sum, cnt);
      usum += (sum[0] - V * cnt) / (double(L) * L * L);
      nsum += cnt;
    }
    x += V;
    if (x >= L) x -= L;
  }
  GalileanResult r;
  const double mu = s.nu();
  r.K = g * L * L * L / (6.0 * M_PI * mu * a * (usum / window));
  r.F = Fsum / window;
  r.Fbal = g * nsum / window;
  return r;
}
}  // namespace

TEST(CouplingStokes, GalileanInvarianceMovingVsFixedWithin1Percent) {
  const GalileanResult fixed = galilean_case(0.0, 6000, 1000);
  const GalileanResult moving = galilean_case(0.02, 6000, 1000);  // 20 lattice spacings in the window
  const double err = moving.K / fixed.K - 1.0;
  std::printf("[ RESULT ] Galilean: K fixed=%.4f moving(V=0.02)=%.4f diff=%+.3f%%; F/Fbal fixed=%.5f moving=%.5f\n",
              fixed.K, moving.K, 100 * err, fixed.F / fixed.Fbal, moving.F / moving.Fbal);
  EXPECT_LT(std::fabs(err), 0.01);
  EXPECT_NEAR(moving.F / moving.Fbal, 1.0, 0.01);
}

namespace {
struct FT {
  double f[3], t[3];
};
// Short unsteady run (fluid driven by a body force, body translating and
// rotating) returning the force and torque on body 0 at the end.
FT run_body(const std::vector<Sphere> &spheres, Body b, const double g[3], int L = 24, int steps = 200) {
  Sim s(L, L, L, 0.8);
  s.set_force(g[0], g[1], g[2]);
  s.cpl.set_particles(spheres, {b});
  for (int k = 0; k < steps; ++k) s.step();
  FT r;
  for (int d = 0; d < 3; ++d) {
    r.f[d] = s.cpl.force()[d];
    r.t[d] = s.cpl.torque()[d];
  }
  return r;
}
double rel_diff(const FT &a, const FT &b) {
  double num = 0.0, den = 0.0;
  for (int d = 0; d < 3; ++d) {
    num = std::max(num, std::fabs(a.f[d] - b.f[d]));
    den = std::max(den, std::fabs(a.f[d]));
  }
  double numt = 0.0, dent = 0.0;
  for (int d = 0; d < 3; ++d) {
    numt = std::max(numt, std::fabs(a.t[d] - b.t[d]));
    dent = std::max(dent, std::fabs(a.t[d]));
  }
  return std::max(num / den, numt / dent);
}
}  // namespace

TEST(CouplingMultisphere, UnionEqualToOneSphereGivesSameForceAndTorque) {
  const double c[3] = {11.3, 11.6, 11.45};
  Body b = cpltest::body_at(c[0], c[1], c[2]);
  b.vcm[0] = 0.01;
  b.vcm[2] = -0.004;
  b.omega[1] = 0.002;
  b.omega[2] = 0.001;
  const double g[3] = {2e-6, 1e-6, 0.0};
  const FT single = run_body({cpltest::sphere(c[0], c[1], c[2], 5.2, 0)}, b, g);
  // Two coincident spheres.
  const FT coincident =
      run_body({cpltest::sphere(c[0], c[1], c[2], 5.2, 0), cpltest::sphere(c[0], c[1], c[2], 5.2, 0)}, b, g);
  // The sphere plus spheres nested inside it (touching its surface from inside).
  const FT nested = run_body({cpltest::sphere(c[0] + 2.2, c[1], c[2], 3.0, 0), cpltest::sphere(c[0], c[1], c[2], 5.2, 0),
                              cpltest::sphere(c[0] - 1.0, c[1] + 1.5, c[2] - 0.5, 2.5, 0)},
                             b, g);
  const double d1 = rel_diff(single, coincident), d2 = rel_diff(single, nested);
  std::printf("[ RESULT ] union == sphere: coincident rel. diff %.1e, nested %.1e\n", d1, d2);
  EXPECT_LT(d1, 1e-10);
  EXPECT_LT(d2, 1e-10);
  EXPECT_GT(std::fabs(single.t[1]), 0.0);
}

TEST(CouplingMultisphere, DumbbellRotatedBy90DegreesGetsRotatedForce) {
  const int L = 24;
  const double c = 0.5 * (L - 1);  // rotation axis through the box centre maps the lattice onto itself
  const double e[3] = {3.2, 1.4, 0.7};
  const double er[3] = {-e[1], e[0], e[2]};  // Rz(90) e
  Body b = cpltest::body_at(c, c, c + 0.3);
  b.vcm[0] = 0.01;
  b.omega[2] = 0.002;
  Body br = b;
  br.vcm[0] = 0.0;
  br.vcm[1] = 0.01;
  const double g[3] = {2e-6, 0.5e-6, 0.0}, gr[3] = {-0.5e-6, 2e-6, 0.0};
  const FT a = run_body({cpltest::sphere(c + e[0], c + e[1], c + 0.3 + e[2], 4.0, 0),
                         cpltest::sphere(c - e[0], c - e[1], c + 0.3 - e[2], 3.5, 0)},
                        b, g, L);
  const FT r = run_body({cpltest::sphere(c + er[0], c + er[1], c + 0.3 + er[2], 4.0, 0),
                         cpltest::sphere(c - er[0], c - er[1], c + 0.3 - er[2], 3.5, 0)},
                        br, gr, L);
  FT expect;  // Rz(90) applied to force and torque of the first run
  expect.f[0] = -a.f[1];
  expect.f[1] = a.f[0];
  expect.f[2] = a.f[2];
  expect.t[0] = -a.t[1];
  expect.t[1] = a.t[0];
  expect.t[2] = a.t[2];
  const double d = rel_diff(expect, r);
  std::printf("[ RESULT ] dumbbell rotated 90 deg: rel. diff of rotated force/torque %.1e\n", d);
  EXPECT_LT(d, lbm_test::bound(1e-8, 1e-6));
  // The dumbbell is not symmetric about the flow: there is a lift component.
  EXPECT_GT(std::fabs(a.f[1]), 1e-3 * std::fabs(a.f[0]));
}

// Long: the convergence table of docs/coupling.md (a ~ 4, 6, 8, 10 at the four
// solid fractions). Run with --gtest_also_run_disabled_tests
// --gtest_filter='*Convergence*' (tens of minutes on one core).
TEST(CouplingStokes, DISABLED_ZickHomsyConvergence) {
  for (const cpltest::ZickHomsy &zh : cpltest::kZickHomsy) {
    for (double a_target : {4.0, 6.0, 8.0, 10.0}) {
      const int L = static_cast<int>(std::lround(a_target / std::cbrt(3.0 * zh.phi / (4.0 * M_PI))));
      const double a = L * std::cbrt(3.0 * zh.phi / (4.0 * M_PI));
      const cpltest::DragResult r =
          cpltest::zick_homsy_drag(L, a, 0.8, 1e-6, 60000, 1e-5, nullptr, cpltest::kStokesStart);
      std::printf("[ RESULT ] convergence phi=%.3f L=%d a=%.3f K=%.4f (ZH %.3f) err=%+.2f%%\n", zh.phi, L, a, r.K,
                  zh.K, 100 * (r.K / zh.K - 1.0));
      if (a_target >= 6.0) {
        EXPECT_LT(std::fabs(r.K / zh.K - 1.0), 0.03);
      }
    }
  }
}
