// Lattice storage, periodic ghost copy, wall-ghost marking and the edge /
// corner treatment of the box-face boundaries.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_lbm_common.h"

using namespace lbm_test;

TEST(LbmLattice, IndexingAndConstruction) {
  const int off[3] = {3, 4, 5};
  Lattice L(5, 4, 3, off, 1.2);
  EXPECT_EQ(L.cell_count(), std::size_t(7 * 6 * 5));
  EXPECT_EQ(L.cell(-1, -1, -1), 0u);
  EXPECT_EQ(L.cell(0, 0, 0), std::size_t(1 + 7 + 42));
  EXPECT_EQ(L.offset(2), 5);
  for (int i = 0; i < kQ; ++i)
    EXPECT_EQ(L.neighbour_offset(i), static_cast<std::ptrdiff_t>(L.cell(1 + kCx[i], 1 + kCy[i], 1 + kCz[i])) -
                                         static_cast<std::ptrdiff_t>(L.cell(1, 1, 1)));
  int fluid = 0;
  for (std::size_t c = 0; c < L.cell_count(); ++c) fluid += L.node_type(c) == kFluid;
  EXPECT_EQ(fluid, 5 * 4 * 3);
  EXPECT_EQ(L.node_type(L.cell(-1, 0, 0)), kGhost);
  double rho, u[3];
  L.moments(L.cell(2, 2, 2), nullptr, rho, u);
  EXPECT_NEAR(rho, 1.2, 1e-15);
  EXPECT_NEAR(u[0], 0.0, 1e-16);
}

TEST(LbmLattice, EquilibriumMomentsRoundTrip) {
  const int off[3] = {0, 0, 0};
  Lattice L(2, 2, 2, off);
  const double u0[3] = {0.03, -0.02, 0.05};
  const std::size_t c = L.cell(1, 0, 1);
  L.set_equilibrium(c, 1.07, u0);
  double rho, u[3];
  L.moments(c, nullptr, rho, u);
  EXPECT_NEAR(rho, 1.07, 1e-14);
  for (int d = 0; d < 3; ++d) EXPECT_NEAR(u[d], u0[d], 1e-15);
  // With a force, moments() returns (sum f c - F/2)/rho of the post-collision
  // populations (see lbm_lattice.h).
  const double F[3] = {1e-3, 0, 0};
  L.moments(c, F, rho, u);
  EXPECT_NEAR(u[0], u0[0] - 0.5e-3 / 1.07, 1e-15);
  // Second moment of the equilibrium: rho (u u + cs^2 I).
  double pxy = 0, pzz = 0;
  for (int i = 0; i < kQ; ++i) {
    pxy += kCx[i] * kCy[i] * L.post(i, c);
    pzz += kCz[i] * kCz[i] * L.post(i, c);
  }
  EXPECT_NEAR(pxy, 1.07 * u0[0] * u0[1], 1e-15);
  EXPECT_NEAR(pzz, 1.07 * (u0[2] * u0[2] + kCs2), 1e-15);
}

TEST(LbmLattice, ComputeMacroscopic) {
  const int off[3] = {0, 0, 0};
  Lattice L(3, 2, 2, off);
  const double u0[3] = {0.01, 0.02, 0.03};
  L.set_equilibrium(L.cell(2, 1, 0), 1.1, u0);
  L.node_type(L.cell(0, 0, 1)) = kSolid;
  std::vector<double> r(12), ux(12), uy(12), uz(12);
  compute_macroscopic(L, nullptr, r.data(), ux.data(), uy.data(), uz.data());
  const int k = (0 * 2 + 1) * 3 + 2;
  EXPECT_NEAR(r[k], 1.1, 1e-14);
  EXPECT_NEAR(uz[k], 0.03, 1e-15);
  EXPECT_EQ(r[(1 * 2 + 0) * 3 + 0], 0.0);
  EXPECT_NEAR(r[0], 1.0, 1e-15);
}

// Periodic image of ghost coordinate a in [−1, n].
static int wrap(int a, int n) { return (a + n) % n; }

TEST(LbmPeriodic, GhostsIncludingEdgesAndCornersMatchImages) {
  // Phase 1 (post values local): every slot of a ghost cell equals its
  // image's. Phase 0: the ghost-post store holds the image's 19 post values,
  // and every value streamed out of the block came back to the image's slot.
  const int off[3] = {0, 0, 0};
  const int n[3] = {5, 4, 3};
  for (int phase = 0; phase < 2; ++phase)
    for (int mask = 1; mask < 8; ++mask) {
      Lattice L(n[0], n[1], n[2], off);
      L.set_phase(phase);
      const bool per[3] = {(mask & 1) != 0, (mask & 2) != 0, (mask & 4) != 0};
      auto value = [](int i, int x, int y, int z) { return 1000.0 * i + 100 * z + 10 * y + x; };
      for (int i = 0; i < kQ; ++i)
        for (int z = 0; z < n[2]; ++z)
          for (int y = 0; y < n[1]; ++y)
            for (int x = 0; x < n[0]; ++x) L.set_post(i, L.cell(x, y, z), value(i, x, y, z));
      copy_periodic_ghosts(L, per, /*ghost_posts=*/true);
      int checked = 0;
      for (int z = -1; z <= n[2]; ++z)
        for (int y = -1; y <= n[1]; ++y)
          for (int x = -1; x <= n[0]; ++x) {
            const int a[3] = {x, y, z};
            bool ghost = false, reachable = true;
            int img[3];
            for (int d = 0; d < 3; ++d) {
              const bool out = a[d] < 0 || a[d] >= n[d];
              ghost = ghost || out;
              if (out && !per[d]) reachable = false;
              img[d] = wrap(a[d], n[d]);
            }
            if (!ghost || !reachable) continue;
            const std::size_t g = L.cell(x, y, z), o = L.cell(img[0], img[1], img[2]);
            for (int i = 0; i < kQ; ++i) {
              if (phase == 1) {
                ASSERT_EQ(L.post(i, g), L.post(i, o)) << "mask " << mask << " ghost " << x << "," << y << "," << z;
              } else {
                ASSERT_EQ(L.post_any(i, g), L.post(i, o)) << "mask " << mask << " ghost " << x << "," << y << "," << z;
                // the value node g streams into the block arrived at its image's post slot
                const int t[3] = {x + kCx[i], y + kCy[i], z + kCz[i]};
                if (t[0] >= 0 && t[1] >= 0 && t[2] >= 0 && t[0] < n[0] && t[1] < n[1] && t[2] < n[2]) {
                  ASSERT_EQ(L.raw(L.pull_index(i, L.cell(t[0], t[1], t[2]))) + kWeight[i],
                            value(i, img[0], img[1], img[2]))
                      << "mask " << mask << " ghost " << x << "," << y << "," << z << " direction " << i;
                }
              }
            }
            ++checked;
          }
      EXPECT_GT(checked, 0);
    }
}

TEST(LbmWalls, MarkWallGhosts) {
  const int off[3] = {0, 0, 0};
  Lattice L(4, 4, 4, off);
  BoxBoundaries f;
  f.face[2].type = FaceType::kNoSlip;
  f.face[5].type = FaceType::kFreeSlip;
  bool global[6] = {true, true, true, true, true, false};  // z hi is not this block's global face
  mark_wall_ghosts(L, f, global);
  EXPECT_EQ(L.node_type(L.cell(2, -1, 2)), kWall);
  EXPECT_EQ(L.node_type(L.cell(-1, -1, -1)), kWall);  // edge/corner of the y-lo plane
  EXPECT_EQ(L.node_type(L.cell(2, 4, 2)), kGhost);
  EXPECT_EQ(L.node_type(L.cell(2, 2, 4)), kGhost);
  EXPECT_EQ(L.node_type(L.cell(2, 2, 2)), kFluid);
}

namespace {
// Steady channel between walls normal to y, force along x, with z faces of
// type zt: with free-slip z faces the flow must equal the z-independent
// channel solution exactly (specular reflection = mirror symmetry), which
// exercises the edge links where the y walls meet the z walls.
std::vector<std::vector<double>> channel_with_z_faces(FaceType yt, double b, FaceType zt, int nz,
                                                      std::vector<double> *ref1d) {
  const int H = 12;
  CollisionParams p;
  p.tau = 0.8;
  p.force[0] = 1e-5;
  BoxBoundaries f;
  f.face[2].type = f.face[3].type = yt;
  f.face[2].slip_length = f.face[3].slip_length = b;
  f.face[4].type = f.face[5].type = zt;
  Sim s(2, H, nz, f, p);
  s.run_to_steady(1, 0, 1e-13, 200000);
  std::vector<std::vector<double>> prof(nz, std::vector<double>(H));
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < H; ++y) {
      double rho, u[3];
      s.lat.moments(s.lat.cell(1, y, z), p.force, rho, u);
      prof[z][y] = u[0];
    }
  if (ref1d) {
    BoxBoundaries g = f;
    g.face[4].type = g.face[5].type = FaceType::kPeriodic;
    Sim r(1, H, 1, g, p);
    r.run_to_steady(1, 0, 1e-13, 200000);
    *ref1d = r.profile(1, 0);
  }
  return prof;
}
}  // namespace

TEST(LbmWalls, FreeSlipEdgesAreMirrorSymmetric) {
  for (FaceType yt : {FaceType::kNoSlip, FaceType::kNavierSlip}) {
    std::vector<double> ref;
    const auto prof = channel_with_z_faces(yt, 2.0, FaceType::kFreeSlip, 3, &ref);
    double emax = 0;
    for (const auto &row : prof) emax = std::fmax(emax, l2_rel(row, ref));
    std::printf("[ edges ] %s y walls + free-slip z walls: max L2 rel vs 1D channel %.3e\n",
                yt == FaceType::kNoSlip ? "no-slip" : "Navier(b=2)", emax);
    EXPECT_LT(emax, 1e-10);
  }
}

TEST(LbmWalls, SquareDuctMatchesSeriesSolution) {
  // No-slip walls on y and z (edges where two walls meet), force along x.
  // Series solution (e.g. White, Viscous Fluid Flow) for the square duct
  // [0,H]^2: u = sum_{m,n odd} 16 G H^2 / (nu pi^4 m n (m^2 + n^2)) sin(m pi y/H) sin(n pi z/H).
  const int H = 16;
  const double e = square_duct_error(test_precision(), 200000, 200);
  std::printf("[ edges ] square duct H=%d TRT 3/16: L2 rel vs series %.3e\n", H, e);
  EXPECT_LT(e, 5e-3);
}
