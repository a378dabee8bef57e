// Bouzidi interpolated bounce-back with a moving wall: plane Couette flow
// between two flat walls at arbitrary q (the walls are spheres of radius 1e6,
// flat to 1e-5 lattice units over the box), compared with the exact linear
// profile, and the wall shear force by momentum exchange.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_coupling_common.h"

using namespace lbm::coupling;
using cpltest::Sim;

namespace {

struct CouetteResult {
  double max_err;  // max |u - u_exact| / U
  double force_err;  // relative error of the shear force on the moving wall
};

// Gap between the lower wall at z = zb (moving with U in x) and the upper
// wall at z = zt (at rest); periodic in x and y.
CouetteResult couette(double q_lo, double q_hi, double tau, lbm::CollisionModel model, bool interpolated = true,
                      bool mass_conserving = false) {
  const int nx = 4, ny = 4, nz = 16;
  // z faces are walls (behind the plates) so that the plates have no periodic
  // images along z.
  lbm::BoxBoundaries walls;
  walls.face[4].type = walls.face[5].type = lbm::FaceType::kNoSlip;
  Sim s(nx, ny, nz, tau, model, walls);
  s.cpl.options().interpolated = interpolated;
  s.cpl.options().mass_conserving = mass_conserving;
  const double R = 1.0e6;
  // Lower wall: solid for z <= 2; link from node 3 to node 2 with q_lo -> wall at z = 3 - q_lo.
  const double zb = 3.0 - q_lo;
  // Upper wall: solid for z >= 13; link from node 12 to 13 with q_hi -> wall at 12 + q_hi.
  const double zt = 12.0 + q_hi;
  const double U = 0.01;
  Body lo = cpltest::body_at(1.5, 1.5, zb - R), hi = cpltest::body_at(1.5, 1.5, zt + R);
  lo.vcm[0] = U;
  s.cpl.set_particles({cpltest::sphere(1.5, 1.5, zb - R, R, 0), cpltest::sphere(1.5, 1.5, zt + R, R, 1)}, {lo, hi});
  const double h = zt - zb;
  double err = 0.0;
  for (int t = 0; t < 8000; ++t) s.step();  // slowest mode decays as exp(-pi^2 nu t / h^2): e^-26 at tau = 0.6
  for (int z = 3; z <= 12; ++z) {
    double r, u[3];
    s.lat.moments(s.lat.cell(1, 2, z), nullptr, r, u);
    const double ue = U * (zt - z) / h;
    err = std::max(err, std::fabs(u[0] - ue) / U);
  }
  const double mu = s.nu();
  const double f_exact = -mu * U / h * nx * ny;  // drag on the moving lower wall
  CouetteResult res;
  res.max_err = err;
  res.force_err = std::fabs(s.cpl.force()[0] - f_exact) / std::fabs(f_exact);
  return res;
}

}  // namespace

TEST(CouplingBouzidi, CouetteExactAtQuarterHalfThreeQuarter) {
  for (double q : {0.25, 0.5, 0.75}) {
    for (double tau : {0.6, 1.0}) {
      const CouetteResult r = couette(q, 1.0 - q * 0.6, tau, lbm::CollisionModel::kTRT);
      std::printf("[ RESULT ] Couette TRT q_lo=%.2f q_hi=%.2f tau=%.1f: max |u-u_exact|/U = %.1e, wall force error %.1e\n", q,
                  1.0 - q * 0.6, tau, r.max_err, r.force_err);
      EXPECT_LT(r.max_err, lbm_test::bound(1e-6, 1.5e-5)) << "q=" << q << " tau=" << tau;
      EXPECT_LT(r.force_err, lbm_test::bound(1e-5, 5e-5)) << "q=" << q << " tau=" << tau;
    }
  }
}

TEST(CouplingBouzidi, CouetteBGKAlsoExact) {
  for (double q : {0.25, 0.75}) {
    const CouetteResult r = couette(q, q, 0.8, lbm::CollisionModel::kBGK);
    std::printf("[ RESULT ] Couette BGK q=%.2f tau=0.8: max |u-u_exact|/U = %.1e, wall force error %.1e\n", q, r.max_err,
                r.force_err);
    EXPECT_LT(r.max_err, 1e-6) << "q=" << q;
    EXPECT_LT(r.force_err, 1e-5) << "q=" << q;
  }
}

// Simple bounce-back places the wall mid-link: with q = 0.25 geometry the
// profile is visibly wrong, which shows the interpolation is doing the work.
TEST(CouplingBouzidi, SimpleBounceBackIsWorseOffMidLink) {
  const CouetteResult r = couette(0.25, 0.25, 0.8, lbm::CollisionModel::kTRT, false);
  std::printf("[ RESULT ] Couette simple bounce-back at q=0.25: max error %.1e\n", r.max_err);
  EXPECT_GT(r.max_err, 1e-2);
}

TEST(CouplingBouzidi, MassConservingLinksKeepCouetteExact) {
  for (double q : {0.25, 0.75}) {
    const CouetteResult r = couette(q, 1.0 - q, 0.8, lbm::CollisionModel::kTRT, true, true);
    std::printf("[ RESULT ] Couette TRT mass_conserving q=%.2f: max |u-u_exact|/U = %.1e, wall force error %.1e\n", q,
                r.max_err, r.force_err);
    EXPECT_LT(r.max_err, 1e-6) << "q=" << q;
    EXPECT_LT(r.force_err, 1e-5) << "q=" << q;
  }
}
