// Bodies in contact with a wall or with each other, at rest in fluid at rest,
// feel no hydrodynamic force. Where a body touches a box-face wall or another
// body, part of its surface has no fluid links; the momentum exchange then
// must not integrate the lattice's reference pressure rho0 cs^2 (an arbitrary
// constant, 5e4 Pa in SI at the paper's flume resolution) over the wetted
// part only, which would push the body into the wall / into its neighbour.
#include <gtest/gtest.h>

#include <cmath>

#include "test_coupling_common.h"

using cpltest::Sim;

namespace {

double max_abs(const std::vector<double> &v) {
  double m = 0.0;
  for (double x : v) m = std::max(m, std::fabs(x));
  return m;
}

}  // namespace

TEST(CouplingContact, SphereTouchingNoSlipWallAtRestFeelsNoForce) {
  lbm::BoxBoundaries walls;
  walls.face[2].type = walls.face[3].type = lbm::FaceType::kNoSlip;  // y walls at y = -0.5 and 23.5
  Sim s(24, 24, 24, 0.8, lbm::CollisionModel::kTRT, walls);
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  // radius 5, surface 0.1 lu above the ylo wall: its lowest nodes lie in the
  // first lattice layer, next to the wall
  const double r = 5.0, yc = -0.5 + r + 0.1;
  s.cpl.set_particles({cpltest::sphere(11.3, yc, 11.7, r, 0)}, {cpltest::body_at(11.3, yc, 11.7)});
  for (int t = 0; t < 50; ++t) {
    s.step();
    ASSERT_LT(max_abs(s.cpl.force()), 1e-12) << "step " << t;
    ASSERT_LT(max_abs(s.cpl.torque()), 1e-11) << "step " << t;
  }
  EXPECT_GT(s.cpl.stats().links, 500);
}

TEST(CouplingContact, TwoSpheresInContactAtRestFeelNoForce) {
  Sim s(32, 24, 24, 0.8);  // periodic
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  // two bodies overlapping by 0.6 lu along x: solid nodes of one touch the other's
  const double r = 4.5;
  s.cpl.set_particles({cpltest::sphere(11.2, 11.6, 12.3, r, 0), cpltest::sphere(11.2 + 2 * r - 0.6, 11.6, 12.3, r, 1)},
                      {cpltest::body_at(11.2, 11.6, 12.3), cpltest::body_at(11.2 + 2 * r - 0.6, 11.6, 12.3)});
  for (int t = 0; t < 50; ++t) {
    s.step();
    ASSERT_LT(max_abs(s.cpl.force()), 1e-12) << "step " << t;
    ASSERT_LT(max_abs(s.cpl.torque()), 1e-11) << "step " << t;
  }
}
