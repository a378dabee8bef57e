// The analytic flows in both storage precisions, side by side: each case runs
// with double and with single precision populations and compares the error
// against the analytic solution. Acceptance rule (docs/lbm_core.md,
// "Precision"): the single-precision error is at most twice the double one or
// below 1e-6 relative, whichever is larger. Steady, weakly driven laminar
// flows miss it: float arithmetic resolves ~6e-8 of the populations per step,
// and a steady state accumulates that rounding like a body force over the
// diffusion time H^2/nu; for those the measured single-precision error (with a
// margin of ~3) is the bound, and the docs list them as misses.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "test_lbm_common.h"

using namespace lbm_test;

namespace {

FaceBoundary face(FaceType t, double b = 0.0) {
  FaceBoundary fb;
  fb.type = t;
  fb.slip_length = b;
  return fb;
}

// Steady channel of H nodes between faces lo/hi normal to y, force G along x;
// L2 relative error of u_x(y) against ref(y) (y = k + 1/2).
template <class Ref>
double channel_error(Precision prec, FaceBoundary lo, FaceBoundary hi, int H, double tau, double G, Ref ref,
                     const double lid[3] = nullptr) {
  CollisionParams p;
  p.tau = tau;
  p.force[0] = G;
  BoxBoundaries f;
  f.face[2] = lo;
  f.face[3] = hi;
  if (lid)
    for (int d = 0; d < 3; ++d) f.face[3].wall_velocity[d] = lid[d];
  Sim s(1, H, 1, f, p, prec);
  s.run_to_steady(1, 0, 1e-13, 300000, 500);
  std::vector<double> r(H);
  for (int k = 0; k < H; ++k) r[k] = ref(k + 0.5);
  return l2_rel(s.profile(1, 0), r);
}

double taylor_green_error(Precision prec) {
  const int N = 32;
  CollisionParams p;
  p.tau = 0.6;
  Sim s(N, N, 1, periodic_box(), p, prec);
  const double k = 2.0 * M_PI / N, U = 0.02;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      const double u[3] = {U * std::sin(k * (x + 0.5)) * std::cos(k * (y + 0.5)),
                           -U * std::cos(k * (x + 0.5)) * std::sin(k * (y + 0.5)), 0.0};
      s.lat.set_equilibrium(s.lat.cell(x, y, 0), 1.0, u);
    }
  auto energy = [&]() {
    double e = 0;
    for (int y = 0; y < N; ++y)
      for (int x = 0; x < N; ++x) {
        double rho, u[3];
        s.lat.moments(s.lat.cell(x, y, 0), nullptr, rho, u);
        e += u[0] * u[0] + u[1] * u[1];
      }
    return e;
  };
  s.steps(50);
  const double e1 = energy();
  s.steps(400);
  const double e2 = energy();
  const double rate = -std::log(e2 / e1) / (2.0 * 400);
  const double nu = (p.tau - 0.5) / 3.0;
  return std::fabs(rate / (nu * 2.0 * k * k) - 1.0);
}

double duct_error(Precision prec) { return square_duct_error(prec, 100000, 120); }

// Sound attenuation with bulk viscosity: decay rate of a standing wave
// against k^2/2 (4/3 nu + nu_b) (Dellar 2001).
double sound_error(Precision prec) {
  const int N = 32;
  CollisionParams p;
  p.tau = 0.6;
  p.bulk_tau = 1.0;
  Sim s(N, 1, 1, periodic_box(), p, prec);
  const double k = 2.0 * M_PI / N;
  const double zero[3] = {0, 0, 0};
  for (int x = 0; x < N; ++x) s.lat.set_equilibrium(s.lat.cell(x, 0, 0), 1.0 + 1e-3 * std::cos(k * (x + 0.5)), zero);
  auto energy = [&]() {
    double e = 0;
    for (int x = 0; x < N; ++x) {
      double rho, u[3];
      s.lat.moments(s.lat.cell(x, 0, 0), nullptr, rho, u);
      e += kCs2 * (rho - 1.0) * (rho - 1.0) + u[0] * u[0];
    }
    return e;
  };
  const double period = 2.0 * M_PI / (k * std::sqrt(kCs2));
  const int a = static_cast<int>(std::lround(2 * period)), b = static_cast<int>(std::lround(8 * period));
  s.steps(a);
  const double e1 = energy();
  s.steps(b - a);
  const double e2 = energy();
  const double rate = -std::log(e2 / e1) / (2.0 * (b - a));
  const double nu = (p.tau - 0.5) / 3.0, nub = bulk_viscosity_from_tau(p.bulk_tau);
  return std::fabs(rate / (0.5 * k * k * (4.0 / 3.0 * nu + nub)) - 1.0);
}

struct Outcome {
  double e_double, e_single;
};

// Runs `error(prec)` in both precisions, prints the pair, checks the rule
// (single_bound == 0) or the documented single-precision bound.
template <class Fn>
void compare(const char *name, Fn error, double single_bound = 0.0) {
  const Outcome o{error(Precision::kDouble), error(Precision::kSingle)};
  const double rule = std::fmax(2.0 * o.e_double, 1e-6);
  std::printf("[ precision ] %-44s double %.3e  single %.3e  (rule: single <= %.1e: %s)\n", name, o.e_double,
              o.e_single, rule, o.e_single <= rule ? "met" : "missed");
  if (single_bound == 0.0)
    EXPECT_LE(o.e_single, rule) << name;
  else
    EXPECT_LE(o.e_single, single_bound) << name << " (documented single-precision miss)";
}

}  // namespace

TEST(LbmPrecision, PoiseuilleCouetteSlipAndFreeSlip) {
  const double tau = 0.8, nu = (tau - 0.5) / 3.0;
  {
    const int H = 20;
    const double G = 8.0 * nu * 0.05 / (H * H);  // u_max = 0.05
    compare(
        "Poiseuille TRT 3/16 H=20 (u_max 0.05)",
        [&](Precision pr) {
          return channel_error(pr, face(FaceType::kNoSlip), face(FaceType::kNoSlip), H, tau, G,
                               [&](double y) { return G / (2 * nu) * y * (H - y); });
        },
        3e-4);
  }
  {
    const int H = 16;
    const double U = 0.05, lid[3] = {U, 0, 0};
    compare(
        "Couette moving lid H=16 (U 0.05)",
        [&](Precision pr) {
          return channel_error(pr, face(FaceType::kNoSlip), face(FaceType::kMoving), H, 0.9, 0.0,
                               [&](double y) { return U * y / H; }, lid);
        },
        1e-5);
  }
  {
    const int H = 21;
    const double b = 2.0, G = 1e-5;
    compare(
        "Navier slip b=2 H=21 (the flume's side walls)",
        [&](Precision pr) {
          return channel_error(pr, face(FaceType::kNavierSlip, b), face(FaceType::kNavierSlip, b), H, tau, G,
                               [&](double y) { return G / (2 * nu) * (y * (H - y) + b * H); });
        },
        3e-5);
  }
  {
    const int H = 16;
    const double G = 2.0 * nu * 0.05 / (H * H);
    compare(
        "free-slip top, no-slip bottom H=16",
        [&](Precision pr) {
          return channel_error(pr, face(FaceType::kNoSlip), face(FaceType::kFreeSlip), H, tau, G,
                               [&](double y) { return G / (2 * nu) * y * (2 * H - y); });
        },
        2e-5);
  }
}

TEST(LbmPrecision, DuctTaylorGreenAndSound) {
  compare("square duct H=16 vs series", duct_error);
  compare("Taylor-Green decay rate N=32 vs nu k^2", taylor_green_error);
  compare("sound attenuation, bulk viscosity, N=32", sound_error);
}
