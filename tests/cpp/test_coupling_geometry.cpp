// Geometry of the coupling: ray/sphere and ray/union intersections, solid
// flagging (bounding-box sweep, shrink, periodic images), link counting.
#include <gtest/gtest.h>

#include <cmath>

#include "test_coupling_common.h"

using namespace lbm::coupling;
using cpltest::Sim;

TEST(CouplingGeometry, RaySphereEntryExact) {
  const double c[3] = {0.0, 0.0, 0.0};
  const double p[3] = {2.0, 0.0, 0.0};
  const double d[3] = {-1.0, 0.0, 0.0};
  EXPECT_NEAR(ray_sphere_entry(p, d, c, 1.5, 1.0), 0.5, 1e-15);
  EXPECT_TRUE(std::isinf(ray_sphere_entry(p, d, c, 0.9, 1.0)));  // beyond the link
  const double dd[3] = {1.0, 0.0, 0.0};
  EXPECT_TRUE(std::isinf(ray_sphere_entry(p, dd, c, 1.5, 1.0)));  // moving away
  // Diagonal link: p = (1,1,0) -> (0,0,0), sphere R = 0.5 at the origin:
  // |p + t d| = sqrt(2)(1-t) = 0.5 -> t = 1 - 0.5/sqrt(2).
  const double p2[3] = {1.0, 1.0, 0.0}, d2[3] = {-1.0, -1.0, 0.0};
  EXPECT_NEAR(ray_sphere_entry(p2, d2, c, 0.5, 1.0), 1.0 - 0.5 / std::sqrt(2.0), 1e-14);
  // Off-axis: p = (1, 0.3, 0), d = (-1, 0, 0), R = 0.5: x^2 = 0.25 - 0.09 -> x = 0.4, t = 0.6
  const double p3[3] = {1.0, 0.3, 0.0};
  EXPECT_NEAR(ray_sphere_entry(p3, d, c, 0.5, 1.0), 0.6, 1e-14);
}

TEST(CouplingGeometry, RayUnionIsMinimumOverSpheres) {
  struct S {
    double centre[3];
    double radius;
  } s[3] = {{{0.0, 0.0, 0.0}, 0.5}, {{0.3, 0.0, 0.0}, 0.5}, {{5.0, 0.0, 0.0}, 0.1}};
  const double p[3] = {1.0, 0.0, 0.0}, d[3] = {-1.0, 0.0, 0.0};
  int hit = -1;
  const double t = ray_union_entry(p, d, s, 0, 3, &hit, 1.0);
  EXPECT_NEAR(t, 0.2, 1e-14);
  EXPECT_EQ(hit, 1);
}

// The solid nodes are exactly the nodes strictly inside the shrunk sphere,
// the links are exactly the (fluid, solid) neighbour pairs; periodic images
// wrap around the box.
TEST(CouplingGeometry, FlaggingMatchesBruteForceWithImagesAndShrink) {
  const int n = 16;
  Sim s(n, n, n, 0.8);
  const double a = 4.3, sk = 0.7;
  const double c[3] = {0.4, 14.7, 7.2};  // crosses the x and y box faces
  s.cpl.set_particles({cpltest::sphere(c[0], c[1], c[2], a - sk, 0)}, {cpltest::body_at(c[0], c[1], c[2])});
  s.step();
  long long solid = 0, links = 0;
  auto inside = [&](int x, int y, int z) {
    for (int ix = -1; ix <= 1; ++ix)
      for (int iy = -1; iy <= 1; ++iy) {
        const double dx = x + ix * n - c[0], dy = y + iy * n - c[1], dz = z - c[2];
        if (dx * dx + dy * dy + dz * dz < (a - sk) * (a - sk)) return true;
      }
    return false;
  };
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const bool in = inside(x, y, z);
        EXPECT_EQ(s.lat.node_type(s.lat.cell(x, y, z)) == lbm::kSolid, in) << x << " " << y << " " << z;
        solid += in;
        if (in) continue;
        for (int i = 1; i < lbm::kQ; ++i) {
          const int xs = (x - lbm::kCx[i] + n) % n, ys = (y - lbm::kCy[i] + n) % n, zs = (z - lbm::kCz[i] + n) % n;
          links += inside(xs, ys, zs);
        }
      }
  EXPECT_EQ(s.cpl.stats().solid_nodes, solid);
  EXPECT_EQ(s.cpl.stats().links, links);
  EXPECT_GT(solid, 100);
}

// A body moving across the lattice covers and uncovers nodes; the counts and
// node types stay consistent and populations stay finite.
TEST(CouplingGeometry, CoverUncoverKeepsTypesConsistent) {
  const int n = 16;
  Sim s(n, n, n, 0.8);
  double x = 5.0;
  long long covered = 0, uncovered = 0;
  for (int t = 0; t < 40; ++t) {
    Body b = cpltest::body_at(x, 8.0, 8.0);
    b.vcm[0] = 0.1;
    s.cpl.set_particles({cpltest::sphere(x, 8.0, 8.0, 3.5, 0)}, {b});
    s.step();
    covered += s.cpl.stats().covered;
    uncovered += s.cpl.stats().uncovered;
    x += 0.1;
  }
  EXPECT_GT(covered, 0);
  // every node uncovered was covered before; the difference is the body's
  // current solid volume (the first step covers it from scratch)
  EXPECT_GE(covered, uncovered);
  long long solid_now = 0;
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int xx = 0; xx < n; ++xx) solid_now += s.lat.node_type(s.lat.cell(xx, y, z)) == lbm::kSolid;
  EXPECT_EQ(solid_now, s.cpl.stats().solid_nodes);
  EXPECT_EQ(covered - uncovered, solid_now);
  EXPECT_LT(s.solver.diagnostics().nonfinite_node, 0);
}
