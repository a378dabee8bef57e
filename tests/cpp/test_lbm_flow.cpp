// Unsteady and conservation tests of the lattice core: Taylor-Green decay,
// mass conservation in periodic and walled boxes, LES switches, diagnostics.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <type_traits>

#include "test_lbm_common.h"

using namespace lbm_test;

namespace {

// 2D Taylor-Green vortex in the x-y plane of an N x N x nz periodic box:
// u = -U cos(kx) sin(ky), v = U sin(kx) cos(ky), p = -rho U^2/4 (cos 2kx + cos 2ky).
void init_taylor_green(Sim &s, double U) {
  const int N = s.lat.nx();
  const double k = 2.0 * M_PI / N;
  for (int z = 0; z < s.lat.nz(); ++z)
    for (int y = 0; y < s.lat.ny(); ++y)
      for (int x = 0; x < N; ++x) {
        const double X = k * (x + 0.5), Y = k * (y + 0.5);
        const double u[3] = {-U * std::cos(X) * std::sin(Y), U * std::sin(X) * std::cos(Y), 0.0};
        const double p = -0.25 * U * U * (std::cos(2 * X) + std::cos(2 * Y));
        s.lat.set_equilibrium(s.lat.cell(x, y, z), 1.0 + p / kCs2, u);
      }
}

double kinetic_energy(const Sim &s) {
  double e = 0;
  for (int z = 0; z < s.lat.nz(); ++z)
    for (int y = 0; y < s.lat.ny(); ++y)
      for (int x = 0; x < s.lat.nx(); ++x) {
        double rho, u[3];
        s.lat.moments(s.lat.cell(x, y, z), s.params.force, rho, u);
        e += 0.5 * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
      }
  return e;
}

// Velocity-amplitude decay rate measured between steps t1 and t2.
double tg_decay_rate(const CollisionParams &p, int N, int t1, int t2, double U = 0.01) {
  Sim s(N, N, 2, periodic_box(), p);
  init_taylor_green(s, U);
  s.steps(t1);
  const double e1 = kinetic_energy(s);
  s.steps(t2 - t1);
  const double e2 = kinetic_energy(s);
  return -std::log(e2 / e1) / (2.0 * (t2 - t1));
}

void randomise(Sim &s, unsigned seed, double amp) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> d(-1.0, 1.0);
  for (int z = 0; z < s.lat.nz(); ++z)
    for (int y = 0; y < s.lat.ny(); ++y)
      for (int x = 0; x < s.lat.nx(); ++x) {
        const double u[3] = {amp * d(gen), amp * d(gen), amp * d(gen)};
        s.lat.set_equilibrium(s.lat.cell(x, y, z), 1.0 + amp * d(gen), u);
        // and a random non-equilibrium part that keeps rho and j
        const std::size_t c = s.lat.cell(x, y, z);
        const double a = 0.1 * amp * d(gen);
        s.lat.set_post(7, c, s.lat.post(7, c) + a);
        s.lat.set_post(8, c, s.lat.post(8, c) + a);
        s.lat.set_post(1, c, s.lat.post(1, c) - a);
        s.lat.set_post(2, c, s.lat.post(2, c) - a);
      }
}

}  // namespace

TEST(LbmTaylorGreen, DecayRateMatchesViscosity) {
  const int N = 32;
  const double k2 = 2.0 * std::pow(2.0 * M_PI / N, 2);
  for (CollisionModel m : {CollisionModel::kTRT, CollisionModel::kBGK}) {
    for (double tau : {0.6, 0.8}) {
      CollisionParams p;
      p.model = m;
      p.tau = tau;
      const double nu = (tau - 0.5) / 3.0;
      const double rate = tg_decay_rate(p, N, 50, 450);
      const double err = rate / (nu * k2) - 1.0;
      std::printf("[ taylor-green ] %s tau=%.2f N=%d: decay rate %.6e, nu k^2 %.6e, rel err %.3e\n",
                  m == CollisionModel::kTRT ? "TRT" : "BGK", tau, N, rate, nu * k2, err);
      EXPECT_LT(std::fabs(err), 0.01);
    }
  }
}

TEST(LbmTaylorGreen, SmagorinskyIncreasesDissipation) {
  CollisionParams p;
  p.tau = 0.51;
  const int N = 32;
  const double U = 0.05;
  const double r0 = tg_decay_rate(p, N, 20, 220, U);
  p.smagorinsky_cs = 0.17;
  const double r1 = tg_decay_rate(p, N, 20, 220, U);
  p.smagorinsky_cs = 0.3;
  const double r2 = tg_decay_rate(p, N, 20, 220, U);
  // Rough expectation: nu_t ~ Cs^2 |S|, |S| ~ U k (spatial mean), vs nu0 = 1/300.
  std::printf("[ les ] TG tau0=0.51 U=%.2f: decay rate Cs=0 %.4e, Cs=0.17 %.4e, Cs=0.3 %.4e\n", U, r0, r1, r2);
  EXPECT_GT(r1, 1.05 * r0);
  EXPECT_GT(r2, r1);
  EXPECT_LT(r2, 10.0 * r0);
}

namespace {

// Hook that checks, in every step of the solver it is registered with, the
// LES kernel instantiation with Cs = 0 against the step's own kernel: before
// the kernel (halo and walls done) it runs stream_collide_les_kernel on a copy
// of the lattice, after the step the copy must equal the lattice bitwise.
struct LesKernelProbe : CouplingHook {
  const CollisionParams *params = nullptr;
  Lattice copy;
  int steps = 0, differing = 0;
  void before_collide(FluidContext &ctx) override {
    copy = ctx.lattice;
    stream_collide_les_kernel(copy, *params, nullptr);
  }
  void after_step(FluidContext &ctx) override {
    ++steps;
    if (std::memcmp(copy.slot_address(0), ctx.lattice.slot_address(0), copy.population_bytes()) != 0) ++differing;
  }
};

// Post values of the owned nodes of a and b bitwise equal.
bool owned_posts_equal(const Lattice &a, const Lattice &b) {
  for (int z = 0; z < a.nz(); ++z)
    for (int y = 0; y < a.ny(); ++y)
      for (int x = 0; x < a.nx(); ++x)
        for (int i = 0; i < kQ; ++i) {
          const double va = a.post(i, a.cell(x, y, z)), vb = b.post(i, b.cell(x, y, z));
          if (std::memcmp(&va, &vb, sizeof va) != 0) return false;
        }
  return true;
}

}  // namespace

TEST(LbmLes, CsZeroIsBitwiseIdenticalToLesOff) {
  for (int forced = 0; forced < 2; ++forced) {
    for (CollisionModel m : {CollisionModel::kTRT, CollisionModel::kBGK}) {
      CollisionParams p;
      p.model = m;
      p.tau = 0.7;
      if (forced) p.force[0] = 1e-5;
      BoxBoundaries f;
      f.face[2].type = FaceType::kNoSlip;
      f.face[3].type = FaceType::kFreeSlip;
      CollisionParams pc = p;
      pc.smagorinsky_cs = 0.0;  // explicit "LES with Cs = 0"
      Sim a(16, 12, 4, f, p), b(16, 12, 4, f, p), c(16, 12, 4, f, pc);
      // b: every step's kernel also through the LES kernel instantiation with Cs = 0
      LesKernelProbe probe;
      probe.params = &b.params;
      b.solver.add_hook(&probe);
      init_taylor_green(a, 0.05);
      init_taylor_green(b, 0.05);
      init_taylor_green(c, 0.05);
      for (int t = 0; t < 100; ++t) {
        a.step();
        b.step();
        c.step();
      }
      const std::size_t bytes = a.lat.population_bytes();
      EXPECT_EQ(std::memcmp(a.lat.slot_address(0), c.lat.slot_address(0), bytes), 0);
      EXPECT_EQ(probe.steps, 100);
      EXPECT_EQ(probe.differing, 0) << "LES kernel with Cs=0 differs";
      // the hook only switches the solver to the coupled step (full halo, twice)
      EXPECT_TRUE(owned_posts_equal(a.lat, b.lat)) << "coupled step with a no-op hook differs";
    }
  }
}

namespace {

// Hook that hands the sweep a uniform removal from the rest populations
// (FluidContext::rest_removal) and checks each step against the removal done
// by a sweep of its own, node by node on a copy, followed by the kernel
// without it: the owned nodes' post values must be bitwise equal.
struct RestRemovalProbe : CouplingHook {
  const CollisionParams *params = nullptr;
  double removal = 0.0;
  Lattice copy;
  int steps = 0, differing = 0, not_deferred = 0;
  void before_collide(FluidContext &ctx) override {
    copy = ctx.lattice;
    const std::uint8_t *type = copy.node_type();
    const std::size_t rest = copy.pull_index(0, 0);
    copy.with_data([&](auto *a) {
      using S = std::remove_pointer_t<decltype(a)>;
      for (std::size_t c = 0; c < copy.cell_count(); ++c)
        if (type[c] == kFluid) a[rest + c] = static_cast<S>(static_cast<double>(a[rest + c]) - removal);
    });
    stream_collide(copy, *params, nullptr);
    if (!ctx.sweep_follows) ++not_deferred;
    ctx.rest_removal += removal;
  }
  void after_step(FluidContext &ctx) override {
    ++steps;
    if (!owned_posts_equal(copy, ctx.lattice)) ++differing;
  }
};

}  // namespace

TEST(LbmMass, SweepTakesOffTheRestRemovalAsItsOwnSweepWould) {
  // The flume's faces (Navier side walls, whose first layers the sweep
  // captures), a body force and LES: FluidSolver passes a hook's uniform
  // removal to the kernel, which takes it off as it reads the rest
  // populations; the fluid loses exactly removal x nodes per step.
  BoxBoundaries f;
  f.face[2].type = f.face[3].type = FaceType::kNavierSlip;
  f.face[2].slip_length = f.face[3].slip_length = 1.5;
  f.face[4].type = FaceType::kNoSlip;
  f.face[5].type = FaceType::kFreeSlip;
  CollisionParams p;
  p.tau = 0.52;
  p.smagorinsky_cs = 0.17;
  p.bulk_tau = 0.8;
  p.force[0] = 1e-5;
  Sim s(24, 8, 12, f, p);
  randomise(s, 3, 0.02);
  RestRemovalProbe probe;
  probe.params = &s.params;
  probe.removal = 3.7e-6;
  s.solver.add_hook(&probe);
  const double m0 = s.mass();
  for (int t = 0; t < 50; ++t) s.step();
  const double m1 = s.mass(), nodes = 24.0 * 8.0 * 12.0;
  std::printf("[ mass ] removal through the sweep, 50 steps: mass change %.6e, expected %.6e\n", m1 - m0,
              -50 * nodes * probe.removal);
  EXPECT_EQ(probe.steps, 50);
  EXPECT_EQ(probe.not_deferred, 0);
  EXPECT_EQ(probe.differing, 0) << "the sweep's removal differs from a removal sweep before the kernel";
  EXPECT_LT(std::fabs(m1 - m0 + 50 * nodes * probe.removal) / m0, bound(1e-13, 1e-6));
}

TEST(LbmLes, SmagorinskyPoiseuilleMatchesEddyViscosityOde) {
  // Steady channel with LES: (nu0 + Cs^2 |u'|) u' = G (H/2 - y) (filter width
  // dx = 1); integrate the ODE and compare. Tests the closed-form tau_total.
  const int H = 16;
  CollisionParams p;
  p.tau = 0.51;
  p.smagorinsky_cs = 0.4;
  const double nu0 = (p.tau - 0.5) / 3.0, Cs2 = p.smagorinsky_cs * p.smagorinsky_cs;
  const double G = 2.5e-5;
  BoxBoundaries f;
  f.face[2].type = FaceType::kNoSlip;
  f.face[3].type = FaceType::kNoSlip;
  p.force[0] = G;
  Sim s(1, H, 1, f, p);
  s.run_to_steady(1, 0, 1e-11, 400000, 1000);
  const std::vector<double> num = s.profile(1, 0);
  // ODE solution (fine trapezoid integration of u' from the wall).
  auto slope = [&](double y) {
    const double g = G * std::fabs(H / 2.0 - y);
    const double sl = (-nu0 + std::sqrt(nu0 * nu0 + 4 * Cs2 * g)) / (2 * Cs2);
    return y < H / 2.0 ? sl : -sl;
  };
  std::vector<double> ref(H), lam(H);
  for (int k = 0; k < H; ++k) {
    const double y = k + 0.5;
    const int M = 20000;
    double u = 0;
    for (int m = 0; m < M; ++m) {
      const double ya = y * m / M, yb = y * (m + 1) / M;
      u += 0.5 * (slope(ya) + slope(yb)) * (yb - ya);
    }
    ref[k] = u;
    lam[k] = G / (2 * nu0) * y * (H - y);
  }
  const double e = l2_rel(num, ref), e_lam = l2_rel(num, lam);
  std::printf("[ les ] Smagorinsky Poiseuille H=%d tau0=0.51 Cs=0.4: L2 rel vs eddy-viscosity ODE %.3e (vs laminar %.3e)\n",
              H, e, e_lam);
  EXPECT_LT(e, 2e-2);
  EXPECT_GT(e_lam, 0.2);
}

TEST(LbmMass, PeriodicBoxConservesMass) {
  for (double tau : {0.55, 1.0}) {
  CollisionParams p;
  p.tau = tau;
  Sim s(16, 16, 16, periodic_box(), p);
  randomise(s, 42, 0.02);
  const double m0 = s.mass();
  FluidDiagnostics d;
  for (int t = 0; t < 10000; ++t) {
    s.step();
    if (t % 1000 == 999) d = s.solver.diagnostics();
  }
  const double m1 = s.mass();
  std::printf("[ mass ] periodic 16^3 tau=%.2f, 1e4 steps: relative drift %.3e (solver diagnostics mass %.15e)\n",
              tau, std::fabs(m1 - m0) / m0, d.mass);
  EXPECT_LT(std::fabs(m1 - m0) / m0, bound(1e-12, 2e-7));
  EXPECT_LT(std::fabs(d.mass - m0) / m0, bound(1e-12, 2e-7));
  EXPECT_EQ(d.nonfinite_node, -1);
  }
}

TEST(LbmMass, WalledBoxesConserveMass) {
  struct Case {
    const char *name;
    FaceType t[6];
  };
  const Case cases[] = {
      {"closed no-slip", {FaceType::kNoSlip, FaceType::kNoSlip, FaceType::kNoSlip, FaceType::kNoSlip,
                          FaceType::kNoSlip, FaceType::kNoSlip}},
      {"flume (x periodic, y Navier, z no-slip/free-slip)",
       {FaceType::kPeriodic, FaceType::kPeriodic, FaceType::kNavierSlip, FaceType::kNavierSlip, FaceType::kNoSlip,
        FaceType::kFreeSlip}},
      {"closed mixed (free-slip x, Navier y, moving lid z)",
       {FaceType::kFreeSlip, FaceType::kFreeSlip, FaceType::kNavierSlip, FaceType::kNavierSlip, FaceType::kNoSlip,
        FaceType::kMoving}},
  };
  for (const Case &cs : cases) {
    BoxBoundaries f;
    for (int k = 0; k < 6; ++k) f.face[k].type = cs.t[k];
    f.face[2].slip_length = f.face[3].slip_length = 1.5;
    f.face[5].wall_velocity[0] = 0.02;
    f.face[5].wall_velocity[1] = 0.01;
    CollisionParams p;
    p.tau = 0.6;
    p.force[0] = 1e-5;
    Sim s(16, 16, 16, f, p);
    randomise(s, 7, 0.02);
    const double m0 = s.mass();
    for (int t = 0; t < 10000; ++t) s.step();
    const double m1 = s.mass();
    std::printf("[ mass ] %s 16^3, 1e4 steps: relative drift %.3e\n", cs.name, std::fabs(m1 - m0) / m0);
    EXPECT_LT(std::fabs(m1 - m0) / m0, bound(1e-12, 2e-7)) << cs.name;
  }
}

TEST(LbmMass, ClosedBoxOver1e5Steps) {
  // The acceptance bound of the storage precisions: a closed no-slip box with
  // a decaying random flow, 1e5 steps: round-off in double, < 1e-7 relative
  // drift in single (docs/lbm_core.md, "Precision").
  BoxBoundaries f;
  for (int k = 0; k < 6; ++k) f.face[k].type = FaceType::kNoSlip;
  CollisionParams p;
  p.tau = 0.6;
  Sim s(16, 16, 16, f, p);
  randomise(s, 3, 0.02);
  const double m0 = s.mass();
  for (int t = 0; t < 100000; ++t) s.step();
  const double drift = std::fabs(s.mass() - m0) / m0;
  std::printf("[ mass ] closed no-slip 16^3, 1e5 steps, %s: relative drift %.3e\n",
              testing_single() ? "single" : "double", drift);
  EXPECT_LT(drift, testing_single() ? 1e-7 : 1e-12);
}

TEST(LbmDiagnostics, ReportsFirstNonFiniteCell) {
  CollisionParams p;
  Sim s(8, 6, 5, periodic_box(), p);
  copy_periodic_ghosts(s.lat, s.periodic);
  // Poison what node (3,2,1) pulls in direction 5 and what (5,4,3) pulls in direction 0.
  const std::size_t c1 = s.lat.cell(3, 2, 1), c2 = s.lat.cell(5, 4, 3);
  s.lat.set_raw(s.lat.pull_index(5, c1), std::nan(""));
  s.lat.set_raw(s.lat.pull_index(0, c2), INFINITY);
  StepDiagnostics d;
  stream_collide(s.lat, s.params, &d);
  EXPECT_EQ(d.nonfinite_cell, static_cast<long long>(c1));
  // A clean step reports -1 and the right mass.
  Sim t(8, 6, 5, periodic_box(), p);
  copy_periodic_ghosts(t.lat, t.periodic);
  stream_collide(t.lat, t.params, &d);
  EXPECT_EQ(d.nonfinite_cell, -1);
  EXPECT_NEAR(d.mass, 8 * 6 * 5, 1e-12);
  EXPECT_NEAR(d.max_speed, 0.0, 1e-15);
}

// --- bulk viscosity (Dellar 2001) ------------------------------------------

namespace {

// Standing sound wave rho = 1 + eps cos(k x), u = 0 in an N x 2 x 2 periodic
// box; returns the decay rate of its acoustic energy sum cs^2 (rho - 1)^2 + u^2
// (potential <-> kinetic exchange leaves it constant up to the damping) / 2.
double sound_decay_rate(const CollisionParams &p, int N, int t1, int t2) {
  Sim s(N, 2, 2, periodic_box(), p);
  const double k = 2.0 * M_PI / N;
  const double zero[3] = {0, 0, 0};
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < N; ++x) s.lat.set_equilibrium(s.lat.cell(x, y, z), 1.0 + 1e-4 * std::cos(k * (x + 0.5)), zero);
  auto energy = [&]() {
    double e = 0;
    for (int x = 0; x < N; ++x) {
      double rho, u[3];
      s.lat.moments(s.lat.cell(x, 0, 0), p.force, rho, u);
      e += kCs2 * (rho - 1.0) * (rho - 1.0) + u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    }
    return e;
  };
  // sample at whole acoustic periods so that the dispersive energy exchange cancels
  const double period = 2.0 * M_PI / (k * std::sqrt(kCs2));
  const int a = static_cast<int>(std::lround(std::round(t1 / period) * period));
  const int b = static_cast<int>(std::lround(std::round(t2 / period) * period));
  s.steps(a);
  const double e1 = energy();
  s.steps(b - a);
  const double e2 = energy();
  return -std::log(e2 / e1) / (2.0 * (b - a));
}

}  // namespace

TEST(LbmBulkViscosity, SoundDampingMatchesShearPlusBulkViscosity) {
  // sound attenuation Gamma = k^2/2 (4/3 nu + nu_b) (Landau-Lifshitz; Dellar 2001);
  // TRT/BGK alone have nu_b = 2/3 nu, i.e. Gamma = nu k^2
  const int N = 32;
  const double k2 = std::pow(2.0 * M_PI / N, 2);
  for (double tau : {0.6, 0.8}) {
    for (double bulk_tau : {0.0, 1.0, 1.5}) {
      CollisionParams p;
      p.tau = tau;
      p.bulk_tau = bulk_tau;
      const double nu = (tau - 0.5) / 3.0;
      const double nu_b = bulk_tau > 0 ? bulk_viscosity_from_tau(bulk_tau) : 2.0 / 3.0 * nu;
      const double expect = 0.5 * k2 * (4.0 / 3.0 * nu + nu_b);
      const double rate = sound_decay_rate(p, N, 40, 400);
      std::printf("[ bulk ] tau=%.2f bulk_tau=%.2f: sound decay %.6e, k^2/2 (4/3 nu + nu_b) %.6e, rel err %.2e\n", tau,
                  bulk_tau, rate, expect, rate / expect - 1.0);
      EXPECT_NEAR(rate / expect, 1.0, 0.02);
    }
  }
}

TEST(LbmBulkViscosity, ShearDecayUnchangedAndMassMomentumConserved) {
  // A divergence-free Taylor-Green vortex does not see the bulk viscosity:
  // its decay rate nu (kx^2 + ky^2) is that of plain TRT. What differs is
  // O(k^4): with bulk viscosity the energy flux relaxes at its paired rate
  // (lbm_collision.cpp), not at omega-; the difference falls as 1/N^2.
  CollisionParams p;
  p.tau = 0.6;
  const double nu = (p.tau - 0.5) / 3.0;
  double diff[2];
  for (int r = 0; r < 2; ++r) {
    const int N = 32 << r, t1 = 50 << (2 * r), t2 = 450 << (2 * r);
    p.bulk_tau = 0.0;
    const double r0 = tg_decay_rate(p, N, t1, t2);
    p.bulk_tau = 1.5;
    const double r1 = tg_decay_rate(p, N, t1, t2);
    const double exact = nu * 2.0 * std::pow(2.0 * M_PI / N, 2);
    std::printf("[ bulk ] Taylor-Green decay, N %d: exact %.8e, TRT %.8e (%+.2e), with bulk_tau 1.5 %.8e (%+.2e)\n",
                N, exact, r0, r0 / exact - 1, r1, r1 / exact - 1);
    EXPECT_NEAR(r1 / exact, 1.0, 3e-3) << "N " << N;
    EXPECT_LE(std::fabs(r1 / exact - 1), std::fabs(r0 / exact - 1) + 1e-4) << "N " << N;
    diff[r] = r1 / r0 - 1;
  }
  EXPECT_LT(std::fabs(diff[0]), 1e-3);
  EXPECT_NEAR(diff[1] / diff[0], 0.25, 0.1);  // O(k^4): a quarter at twice the resolution
  p.bulk_tau = 1.5;
  // mass and momentum of a random state with a body force, LES and bulk
  p.smagorinsky_cs = 0.17;
  p.force[0] = 1e-6;
  Sim s(12, 12, 12, periodic_box(), p);
  randomise(s, 7, 0.02);
  s.step();
  const FluidDiagnostics d0 = s.solver.diagnostics();
  s.steps(999);
  const FluidDiagnostics d1 = s.solver.diagnostics();
  EXPECT_NEAR(d1.mass, d0.mass, bound(1e-11, 2e-8) * d0.mass);
  // the force adds 1e-6 per node and step: momentum after 999 more steps
  const double cells = 12.0 * 12 * 12;
  EXPECT_NEAR(d1.momentum[0] - d0.momentum[0], 999 * 1e-6 * cells, bound(1e-9, 5e-5));
  EXPECT_NEAR(d1.momentum[1], d0.momentum[1], bound(1e-11, 3e-5));
  EXPECT_NEAR(d1.momentum[2], d0.momentum[2], bound(1e-11, 3e-5));
  EXPECT_EQ(d1.nonfinite_node, -1);
}

TEST(LbmBulkViscosity, NoSlipWallLayerNearHalfTauStaysStable) {
  // The flume's fluid without LES at tau 1/2 + 0.0078 (the cost/accuracy
  // map's bed flow, no grains): a uniform stream started over a no-slip floor
  // under a free-slip lid, periodic sides, a downslope drive, bulk_tau 1.
  // The exact flow is a 1-D boundary layer with uniform density. With the
  // energy flux left at omega- (magic 12 for the bulk pair) the wall layer
  // grew from round-off and passed Mach 0.3 after 256 steps; with its paired
  // rate the density stays uniform to 1e-4 and the speed that of the drive.
  CollisionParams p;
  p.tau = 0.5 + 0.0078;
  p.bulk_tau = 1.0;
  p.force[0] = 9.8e-6;
  BoxBoundaries f;
  f.face[4].type = FaceType::kNoSlip;
  f.face[5].type = FaceType::kFreeSlip;
  Sim s(36, 18, 48, f, p);
  const double u0[3] = {0.052, 0.0, 0.0};
  for (int z = 0; z < 48; ++z)
    for (int y = 0; y < 18; ++y)
      for (int x = 0; x < 36; ++x) s.lat.set_equilibrium(s.lat.cell(x, y, z), 1.0, u0);
  double max_dev = 0.0, max_speed = 0.0;
  for (int k = 0; k < 12; ++k) {
    s.steps(50);
    const FluidDiagnostics d = s.solver.diagnostics();
    ASSERT_EQ(d.nonfinite_node, -1) << "step " << 50 * (k + 1);
    max_dev = std::max(max_dev, d.max_density_deviation);
    max_speed = std::max(max_speed, d.max_speed);
  }
  std::printf("[ bulk ] no-slip wall layer, 600 steps: max |rho/rho0 - 1| %.2e, max speed %.4f (start 0.052)\n",
              max_dev, max_speed);
  EXPECT_LT(max_dev, 1e-3);
  EXPECT_LT(max_speed, 0.065);  // the drive adds 0.0059 in 600 steps
}
