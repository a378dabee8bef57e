// Steady channel flows against analytic profiles: body-force Poiseuille
// (TRT magic 3/16 near exact, BGK second order), Couette, Navier slip,
// free-slip half channel. Walls sit at the box faces (cell-centred nodes,
// node k at k + 1/2), see docs/lbm_core.md.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_lbm_common.h"

using namespace lbm_test;

namespace {

// Body-force channel: walls normal to dim `wd` (both faces of type `lo`/`hi`),
// force along dim `fd`, all other faces periodic, H nodes across.
struct Channel {
  int H, wd, fd;
  double nu, G;
};

Sim make_channel(const Channel &ch, const CollisionParams &p0, FaceBoundary lo, FaceBoundary hi) {
  BoxBoundaries f;
  f.face[2 * ch.wd] = lo;
  f.face[2 * ch.wd + 1] = hi;
  int n[3] = {1, 1, 1};
  n[ch.wd] = ch.H;
  CollisionParams p = p0;
  p.force[0] = p.force[1] = p.force[2] = 0.0;
  p.force[ch.fd] = ch.G;
  return Sim(n[0], n[1], n[2], f, p);
}

FaceBoundary face(FaceType t, double b = 0.0) {
  FaceBoundary fb;
  fb.type = t;
  fb.slip_length = b;
  return fb;
}

// u(y) = G/(2 nu) [y (H - y) + b H], y = k + 1/2 (slip length b on both walls).
std::vector<double> slip_poiseuille(int H, double G, double nu, double b) {
  std::vector<double> u(H);
  for (int k = 0; k < H; ++k) {
    const double y = k + 0.5;
    u[k] = G / (2 * nu) * (y * (H - y) + b * H);
  }
  return u;
}

double poiseuille_error(CollisionModel model, double tau, double magic, int H, int wd, int fd) {
  CollisionParams p;
  p.model = model;
  p.tau = tau;
  p.magic = magic;
  const double nu = (tau - 0.5) / 3.0;
  const double G = 8.0 * nu * 0.05 / (H * H);  // u_max = 0.05
  Sim s = make_channel({H, wd, fd, nu, G}, p, face(FaceType::kNoSlip), face(FaceType::kNoSlip));
  s.run_to_steady(wd, fd, 1e-13, 400000, 500);
  return l2_rel(s.profile(wd, fd), slip_poiseuille(H, G, nu, 0.0));
}

}  // namespace

TEST(LbmPoiseuille, TrtMagicNearExactAllOrientations) {
  // TRT with Lambda = 3/16: half-way bounce-back puts the wall exactly
  // mid-link for the parabolic profile (Ginzburg, Verhaeghe & d'Humieres 2008).
  const int wd_fd[6][2] = {{1, 0}, {2, 0}, {0, 1}, {2, 1}, {0, 2}, {1, 2}};
  for (auto &o : wd_fd) {
    const double e = poiseuille_error(CollisionModel::kTRT, 0.8, 3.0 / 16.0, 20, o[0], o[1]);
    std::printf("[ poiseuille ] TRT 3/16 H=20 walls dim %d flow dim %d: L2 rel = %.3e\n", o[0], o[1], e);
    EXPECT_LT(e, 1e-3);
    EXPECT_LT(e, bound(1e-9, 3e-4));  // exact up to round-off / convergence tolerance
  }
}

TEST(LbmPoiseuille, BgkAndTrtBothPassAt20Nodes) {
  // BGK: Lambda = (tau - 1/2)^2; at tau = 0.8 (Lambda = 0.09) the wall offset
  // gives u - u_exact = (16 Lambda - 3)/12 G/(2 nu) (He et al. 1997), at
  // tau = 1/2 + sqrt(3/16) BGK is exact like TRT 3/16.
  const int H = 20;
  const double e_bgk = poiseuille_error(CollisionModel::kBGK, 0.8, 3.0 / 16.0, H, 1, 0);
  const double e_bgk_magic = poiseuille_error(CollisionModel::kBGK, 0.5 + std::sqrt(3.0 / 16.0), 3.0 / 16.0, H, 1, 0);
  const double e_trt = poiseuille_error(CollisionModel::kTRT, 0.8, 3.0 / 16.0, H, 1, 0);
  // Theory for BGK tau = 0.8: uniform offset (16*0.09 - 3)/12 in units of G/(2 nu).
  double num = 0, den = 0;
  for (int k = 0; k < H; ++k) {
    const double y = k + 0.5;
    num += 1.0;
    den += (y * (H - y)) * (y * (H - y));
  }
  const double e_theory = std::fabs(16 * 0.09 - 3) / 12 * std::sqrt(num / den);
  std::printf("[ poiseuille ] H=20: BGK tau=0.8 L2 rel = %.3e (theory %.3e), BGK tau=0.933 %.3e, TRT 3/16 %.3e\n", e_bgk,
              e_theory, e_bgk_magic, e_trt);
  EXPECT_LT(e_bgk, 2e-3);
  EXPECT_NEAR(e_bgk, e_theory, 1e-3 * e_theory);
  EXPECT_LT(e_bgk_magic, 1e-9);
  EXPECT_LT(e_trt, 1e-3);
}

TEST(LbmPoiseuille, BgkSecondOrderConvergence) {
  // BGK at tau = 1.2 (Lambda_eff = (tau - 1/2)^2 = 0.49 != 3/16): wall-location
  // error O(dx^2).
  const int Hs[3] = {8, 16, 32};
  double e[3];
  for (int k = 0; k < 3; ++k) e[k] = poiseuille_error(CollisionModel::kBGK, 1.2, 3.0 / 16.0, Hs[k], 1, 0);
  const double p1 = std::log2(e[0] / e[1]), p2 = std::log2(e[1] / e[2]);
  std::printf("[ poiseuille ] BGK tau=1.2: L2 rel H=8 %.3e, H=16 %.3e, H=32 %.3e; observed order %.3f, %.3f\n", e[0],
              e[1], e[2], p1, p2);
  EXPECT_GT(p1, 1.8);
  EXPECT_LT(p1, 2.2);
  EXPECT_GT(p2, 1.8);
  EXPECT_LT(p2, 2.2);
}

TEST(LbmPoiseuille, TrtNonMagicSecondOrderConvergence) {
  const int Hs[3] = {8, 16, 32};
  double e[3];
  for (int k = 0; k < 3; ++k) e[k] = poiseuille_error(CollisionModel::kTRT, 0.8, 1.0, Hs[k], 2, 1);
  const double p1 = std::log2(e[0] / e[1]), p2 = std::log2(e[1] / e[2]);
  std::printf("[ poiseuille ] TRT Lambda=1: L2 rel H=8 %.3e, H=16 %.3e, H=32 %.3e; observed order %.3f, %.3f\n", e[0],
              e[1], e[2], p1, p2);
  EXPECT_GT(p1, 1.8);
  EXPECT_LT(p1, 2.2);
  EXPECT_GT(p2, 1.8);
  EXPECT_LT(p2, 2.2);
}

TEST(LbmCouette, MovingWallLinearProfile) {
  for (CollisionModel m : {CollisionModel::kTRT, CollisionModel::kBGK}) {
    CollisionParams p;
    p.model = m;
    p.tau = 0.9;
    const int H = 16;
    const double U = 0.05;
    BoxBoundaries f;
    f.face[4] = face(FaceType::kNoSlip);
    f.face[5] = face(FaceType::kMoving);
    f.face[5].wall_velocity[1] = U;  // top wall moves along y
    Sim s(1, 1, H, f, p);
    s.run_to_steady(2, 1, 1e-13, 200000);
    std::vector<double> ref(H);
    for (int k = 0; k < H; ++k) ref[k] = U * (k + 0.5) / H;
    const double e = l2_rel(s.profile(2, 1), ref);
    std::printf("[ couette ] %s H=%d: L2 rel = %.3e\n", m == CollisionModel::kTRT ? "TRT" : "BGK", H, e);
    EXPECT_LT(e, 1e-9);
    // No normal velocity, no spurious transverse flow.
    for (double v : s.profile(2, 2)) EXPECT_LT(std::fabs(v), 1e-12);
  }
}

// The fluid's force on the wall faces (add_face_forces, FluidSolver::face_forces):
// in steady Couette flow each wall takes the shear stress rho nu U / H
// (exact for the linear profile), the lower one along +U, the upper one
// along -U; nothing in the layers between.
TEST(LbmFaceForces, CouetteWallShearStress) {
  CollisionParams p;
  p.tau = 0.9;
  const int H = 16, nx = 3, ny = 2;
  const double U = 0.05, nu = (p.tau - 0.5) / 3.0;
  BoxBoundaries f;
  f.face[4] = face(FaceType::kNoSlip);
  f.face[5] = face(FaceType::kMoving);
  f.face[5].wall_velocity[0] = U;
  Sim s(nx, ny, H, f, p);
  s.run_to_steady(2, 0, 1e-13, 200000);
  EXPECT_TRUE(s.solver.face_forces().empty());  // none requested
  s.solver.request_face_forces(2);
  s.step();
  const std::vector<double> F = s.solver.face_forces();
  ASSERT_EQ(F.size(), 3u * H);
  const double expect = nu * U / H * nx * ny;  // rho = 1, node area 1
  std::printf("[ face forces ] Couette H=%d: lower %.12e upper %.12e, rho nu U / H x area %.12e\n", H, F[0],
              F[3 * (H - 1)], expect);
  EXPECT_NEAR(F[0], expect, 1e-9 * expect);
  EXPECT_NEAR(F[3 * (H - 1)], -expect, 1e-9 * expect);
  for (int k = 1; k < H - 1; ++k)
    for (int e = 0; e < 3; ++e) EXPECT_EQ(F[3 * k + e], 0.0);
  EXPECT_NEAR(F[1], 0.0, 1e-15);  // no force across the flow
}

// Steady body-force channel: the walls take the whole drive, G per fluid node,
// whatever their rule (the budget the flume analysis rests on), split equally
// between the two walls; profile along the walls' normal and along the flow.
TEST(LbmFaceForces, ChannelWallsTakeTheDrive) {
  const int H = 21;
  const double tau = 0.8, nu = (tau - 0.5) / 3.0, G = 1e-5;
  for (double b : {0.0, 0.5}) {
    CollisionParams p;
    p.tau = tau;
    FaceBoundary w = b > 0 ? face(FaceType::kNavierSlip, b) : face(FaceType::kNoSlip);
    Sim s = make_channel({H, 1, 0, nu, G}, p, w, w);
    s.run_to_steady(1, 0, 1e-13, 400000);
    s.solver.request_face_forces(1);
    s.step();
    const std::vector<double> F = s.solver.face_forces();
    ASSERT_EQ(F.size(), 3u * H);
    const double drive = G * H;  // 1 x H x 1 fluid nodes
    std::printf("[ face forces ] channel H=%d b=%.1f: walls %.12e + %.12e, drive %.12e\n", H, b, F[0],
                F[3 * (H - 1)], drive);
    EXPECT_NEAR(F[0] + F[3 * (H - 1)], drive, 1e-8 * drive);
    EXPECT_NEAR(F[0], F[3 * (H - 1)], 1e-8 * drive);
    s.solver.request_face_forces(0);  // along the flow: one layer
    s.step();
    const std::vector<double> Fx = s.solver.face_forces();
    ASSERT_EQ(Fx.size(), 3u);
    EXPECT_NEAR(Fx[0], drive, 1e-8 * drive);
  }
}

TEST(LbmNavierSlip, SlipPoiseuilleProfileTrt) {
  const int H = 21;  // the paper's flume: 21 cell-centred nodes across W = 10.5 mm at dx = 0.5 mm
  const double tau = 0.8, nu = (tau - 0.5) / 3.0;
  for (double b : {0.0, 0.5, 2.0, 10.0}) {
    CollisionParams p;
    p.tau = tau;
    const double G = 1e-5;
    Sim s = make_channel({H, 1, 0, nu, G}, p, face(FaceType::kNavierSlip, b), face(FaceType::kNavierSlip, b));
    s.run_to_steady(1, 0, 1e-13, 400000);
    const std::vector<double> ref = slip_poiseuille(H, G, nu, b);
    const std::vector<double> num = s.profile(1, 0);
    const double e = l2_rel(num, ref);
    // Slip velocity check: wall-extrapolated u vs b du/dn.
    std::printf("[ navier ] TRT 3/16 H=%d b=%.1f: L2 rel = %.3e (u_wall analytic %.4e, u(first node) %.4e)\n", H, b, e,
                G / (2 * nu) * b * H, num[0]);
    EXPECT_LT(e, 1e-3);
    EXPECT_LT(e, 1e-8);
  }
}

TEST(LbmNavierSlip, SlipPoiseuilleBgkAndNonMagicTrt) {
  // Collisions whose bounce-back wall is NOT exactly half-way (BGK at tau=1.2,
  // Lambda = (tau-1/2)^2 = 0.49; TRT with Lambda = 1): the Navier wall velocity
  // corrects the bounce-back offset when FaceBoundary::bounce_back_magic is set
  // to the collision's Lambda, so the slip profile is reproduced to round-off
  // at every resolution (b = H/4). Without the correction (magic left at 3/16)
  // the error is O(b (16 Lambda - 3) / H^2), i.e. first order at fixed b/H.
  const int Hs[3] = {8, 16, 32};
  for (int model = 0; model < 2; ++model) {
    double e[3], e_uncorr = 0;
    for (int k = 0; k < 3; ++k) {
      const int H = Hs[k];
      const double b = 0.25 * H;
      CollisionParams p;
      p.model = model == 0 ? CollisionModel::kBGK : CollisionModel::kTRT;
      p.tau = model == 0 ? 1.2 : 0.8;
      p.magic = 1.0;
      const double nu = (p.tau - 0.5) / 3.0;
      const double lam = model == 0 ? (p.tau - 0.5) * (p.tau - 0.5) : p.magic;
      const double G = 8.0 * nu * 0.03 / (H * H);
      FaceBoundary fb = face(FaceType::kNavierSlip, b);
      fb.bounce_back_magic = lam;
      Sim s = make_channel({H, 2, 0, nu, G}, p, fb, fb);
      s.run_to_steady(2, 0, 1e-13, 400000);
      e[k] = l2_rel(s.profile(2, 0), slip_poiseuille(H, G, nu, b));
      if (k == 1) {
        Sim s2 = make_channel({H, 2, 0, nu, G}, p, face(FaceType::kNavierSlip, b), face(FaceType::kNavierSlip, b));
        s2.run_to_steady(2, 0, 1e-13, 400000);
        e_uncorr = l2_rel(s2.profile(2, 0), slip_poiseuille(H, G, nu, b));
      }
    }
    std::printf("[ navier ] %s b=H/4: L2 rel H=8 %.3e, H=16 %.3e, H=32 %.3e (H=16 without Lambda correction %.3e)\n",
                model == 0 ? "BGK tau=1.2" : "TRT Lambda=1", e[0], e[1], e[2], e_uncorr);
    for (int k = 0; k < 3; ++k) EXPECT_LT(e[k], 1e-9);
    EXPECT_GT(e_uncorr, 1e-3);  // the correction matters
  }
}

TEST(LbmNavierSlip, MixedFaceOrder) {
  // Navier slip on the lo face, no-slip on the hi face: u = G/(2nu) (y - Y0)(H' ...)
  // general solution u = -G/(2nu) y^2 + A y + B with u(H) = 0 and u(0) = b u'(0).
  const int H = 20;
  const double tau = 0.7, nu = (tau - 0.5) / 3.0, G = 1e-5, b = 3.0;
  CollisionParams p;
  p.tau = tau;
  Sim s = make_channel({H, 0, 2, nu, G}, p, face(FaceType::kNavierSlip, b), face(FaceType::kNoSlip));
  s.run_to_steady(0, 2, 1e-13, 400000);
  // u = g (-y^2 + a y + c), g = G/(2 nu): u(H)=0 -> c = H^2 - aH; u(0) = b u'(0) -> c = b a.
  const double a = H * H / (H + b), c = b * a, g = G / (2 * nu);
  std::vector<double> ref(H);
  for (int k = 0; k < H; ++k) {
    const double y = k + 0.5;
    ref[k] = g * (-y * y + a * y + c);
  }
  const double e = l2_rel(s.profile(0, 2), ref);
  std::printf("[ navier ] lo Navier b=3 / hi no-slip: L2 rel = %.3e\n", e);
  EXPECT_LT(e, 1e-8);
}

TEST(LbmFreeSlip, HalfChannelIsHalfPoiseuille) {
  // no-slip bottom, free-slip top (the paper's flume top): u = G/(2nu) y (2H - y).
  for (int wd = 0; wd < 3; ++wd) {
    const int fd = (wd + 1) % 3;
    const int H = 16;
    const double tau = 0.8, nu = (tau - 0.5) / 3.0;
    const double G = 2.0 * nu * 0.05 / (H * H);
    CollisionParams p;
    p.tau = tau;
    Sim s = make_channel({H, wd, fd, nu, G}, p, face(FaceType::kNoSlip), face(FaceType::kFreeSlip));
    s.run_to_steady(wd, fd, 1e-13, 400000);
    std::vector<double> ref(H);
    for (int k = 0; k < H; ++k) {
      const double y = k + 0.5;
      ref[k] = G / (2 * nu) * y * (2 * H - y);
    }
    const double e = l2_rel(s.profile(wd, fd), ref);
    std::printf("[ free-slip ] TRT 3/16 H=%d walls dim %d: L2 rel = %.3e\n", H, wd, e);
    EXPECT_LT(e, 1e-3);
    EXPECT_LT(e, 1e-9);
  }
}

// The kernel's wall captures (lbm_lattice.h, WallCapture: density and Navier
// wall velocity of the first layers of the Navier-slip and moving y and z
// faces, taken during the sweep) give the walls' own values bit for bit:
// two solvers from one state, the second one's captures invalidated before
// every step (its walls then re-read the two layers and rewrite every link),
// stay bitwise equal. The first one's walls take the face rows' interior
// links the kernel wrote (fused walls, WallCapture::fuse_interior) and do
// only the rows' ends, so this also checks the fused links.
// Navier faces with different slip lengths and magic parameters, a moving
// lid, a general body force, LES and bulk viscosity, a non-uniform start and
// non-fluid cells in the wall layers (rows that fall back to the walls' reads).
TEST(LbmWallCapture, CapturedNavierAndMovingFacesAreTheWallsOwnValuesBitwise) {
  const int nx = 19, ny = 9, nz = 11;
  BoxBoundaries f;
  f.face[2] = face(FaceType::kNavierSlip, 1.5);
  f.face[3] = face(FaceType::kMoving);
  f.face[3].wall_velocity[0] = 0.03;
  f.face[3].wall_velocity[2] = -0.01;
  f.face[4] = face(FaceType::kNavierSlip, 0.5);
  f.face[5] = face(FaceType::kNavierSlip, 2.0);
  f.face[5].bounce_back_magic = 0.25;
  CollisionParams p;
  p.tau = 0.56;
  p.smagorinsky_cs = 0.1;
  p.bulk_tau = 1.0;
  p.force[0] = 2e-5;
  p.force[1] = -3e-6;
  p.force[2] = 1e-6;
  Sim a(nx, ny, nz, f, p), b(nx, ny, nz, f, p);
  for (Sim *s : {&a, &b}) {
    for (int z = 0; z < nz; ++z)
      for (int y = 0; y < ny; ++y)
        for (int x = 0; x < nx; ++x) {
          const double u[3] = {0.04 * std::sin(0.7 * x + 0.3 * z) * std::cos(0.5 * y),
                               0.01 * std::cos(0.4 * x + 0.9 * z), 0.02 * std::sin(0.6 * y + 0.2 * x)};
          s->lat.set_equilibrium(s->lat.cell(x, y, z), 1.0 + 0.002 * std::cos(x + 2.0 * y + 3.0 * z), u);
        }
    // non-fluid cells in layer 1 and 2 of the y lo face and in layer 2 of z lo
    const int solid[3][3] = {{4, 0, 5}, {9, 1, 3}, {13, 4, 1}};
    for (const auto &c : solid) s->lat.node_type(s->lat.cell(c[0], c[1], c[2])) = kSolid;
  }
  const std::size_t bytes = a.lat.population_bytes();
  for (int step = 0; step < 40; ++step) {
    b.lat.invalidate_wall_captures();
    a.step();
    b.step();
    const bool same = a.lat.with_data([&](const auto *pa) {
      return b.lat.with_data([&](const auto *pb) { return std::memcmp(pa, pb, bytes) == 0; });
    });
    ASSERT_TRUE(same) << "populations differ after step " << step + 1;
    // the captured path was taken: after a sweep every captured face is valid
    for (int face_index : {2, 3, 4, 5}) ASSERT_NE(a.lat.wall_capture(face_index), nullptr) << face_index;
  }
  // and the walls made a difference: the flow at the moving lid follows it
  double rho, u[3];
  a.lat.moments(a.lat.cell(7, ny - 1, 6), p.force, rho, u);
  EXPECT_GT(u[0], 0.005);
  // writing a post value invalidates the captures
  a.lat.set_post(0, a.lat.cell(1, 1, 1), a.lat.post(0, a.lat.cell(1, 1, 1)));
  EXPECT_EQ(a.lat.wall_capture(2), nullptr);
}
