// Run time versus error, and a numerical-stability map, for the D3Q19 core
// (serial: lbm::FluidSolver on MPI_COMM_SELF, the shipped step; lattice
// units). A measurement, not a test: prints tables.
//
//   bench_accuracy [--modes accuracy,stability] [--quick]
//
// accuracy (error vs wall time, "Pareto" table):
//   * Poiseuille: force-driven channel between half-way bounce-back walls
//     (y), periodic x and z (1 node each), H = 8..64 fluid nodes, tau = 0.8,
//     TRT (Lambda 3/16) and BGK, from rest until steady (max change of u
//     over 100 steps < 1e-12 u_max); error = L2 relative of u_x vs the
//     parabola G/(2 nu) y (H - y) with y at the cell centres; time = wall
//     time to steady state.
//   * Taylor-Green vortex (2D, N x N x 1 periodic), decaying to t = 1/(2 nu k^2)
//     (velocity amplitude decayed by 1/e), L2
//     relative velocity error vs the analytic solution
//     u = u0 (sin kx cos ky, -cos kx sin ky) exp(-2 nu k^2 t); initial state:
//     equilibrium with the analytic velocity and pressure. Two scalings:
//     "acoustic" (u0 = 0.05 fixed, Re = u0 N / nu = 100 fixed, so tau -> 1/2
//     as N falls) and "diffusive" (tau = 0.8 fixed, u0 = 0.05 * 16/N). TRT,
//     BGK, TRT + LES (Cs = 0.1: the model error of LES on a laminar flow).
//   A row is marked "*" when no other row of the same flow has both a lower
//   error and a lower time (Pareto front).
//
// stability (max stable lattice velocity vs tau near 1/2):
//   double shear layer (Minion & Brown 1997), 2D periodic N = 64:
//   u_x = u0 tanh(kappa (y/N - 1/4)) for y/N <= 1/2, u0 tanh(kappa (3/4 - y/N))
//   above, u_y = 0.05 u0 sin(2 pi (x/N + 1/4)), kappa = 80 (under-resolved on
//   purpose), run for 20 N steps; "blown up" = NaN/Inf or max |u| > 0.5
//   (checked every 25 steps). For each tau and model (TRT Lambda 3/16, TRT
//   Lambda 1/4 ("trt14"), BGK; TRT 3/16 and BGK with LES Cs = 0.1) the largest u0 of a fixed ladder that survives is
//   printed (searched by bisection on the ladder, assuming stability is
//   monotone in u0).
// Output: tables plus one "ACC {...}" / "STAB {...}" JSON line per result.
#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "../tests/cpp/test_lbm_common.h"
#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_lattice.h"
#include "lbm_solver.h"

using namespace lbm;

namespace {

const double kPi = 3.14159265358979323846;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// The shipped solver (lbm::FluidSolver on MPI_COMM_SELF, lattice units,
// double populations): every step is FluidSolver::step().
lbm_test::Sim make_sim(int nx, int ny, int nz, const BoxBoundaries &f, const CollisionParams &p) {
  return lbm_test::Sim(nx, ny, nz, f, p, Precision::kDouble);
}

struct AccRow {
  std::string flow, scaling, model;
  int n = 0;
  double tau = 0, u0 = 0;
  long steps = 0;
  double error = 0, seconds = 0;
  bool pareto = false;
};

const char *model_name(CollisionModel m, double cs, double magic = 3.0 / 16.0) {
  if (m == CollisionModel::kTRT && magic != 3.0 / 16.0) return cs > 0 ? "trt14_les" : "trt14";
  if (m == CollisionModel::kTRT) return cs > 0 ? "trt_les" : "trt";
  return cs > 0 ? "bgk_les" : "bgk";
}

AccRow poiseuille(int H, CollisionModel model, double tau) {
  BoxBoundaries f;
  f.face[2].type = f.face[3].type = FaceType::kNoSlip;
  CollisionParams p;
  p.model = model;
  p.tau = tau;
  const double nu = (tau - 0.5) / 3.0;
  const double umax = 0.02;
  const double G = 8.0 * nu * umax / (H * H);
  p.force[0] = G;
  lbm_test::Sim s = make_sim(1, H, 1, f, p);
  std::vector<double> ux(H), prev(H, 0.0);
  const auto t0 = Clock::now();
  long steps = 0;
  for (;;) {
    for (int k = 0; k < 100; ++k) s.step();
    steps += 100;
    compute_macroscopic(s.lat, p.force, nullptr, ux.data(), nullptr, nullptr);
    double dmax = 0;
    for (int y = 0; y < H; ++y) dmax = std::max(dmax, std::fabs(ux[y] - prev[y]));
    prev = ux;
    if (dmax < 1e-12 * umax || steps > 2000000) break;
  }
  const double secs = seconds_since(t0);
  double num = 0, den = 0;
  for (int y = 0; y < H; ++y) {
    const double yc = y + 0.5;
    const double ua = G / (2 * nu) * yc * (H - yc);
    num += (ux[y] - ua) * (ux[y] - ua);
    den += ua * ua;
  }
  AccRow r;
  r.flow = "poiseuille";
  r.scaling = "steady";
  r.model = model_name(model, 0);
  r.n = H;
  r.tau = tau;
  r.u0 = umax;
  r.steps = steps;
  r.error = std::sqrt(num / den);
  r.seconds = secs;
  return r;
}

AccRow taylor_green(int N, CollisionModel model, double tau, double u0, double cs, const char *scaling) {
  BoxBoundaries f;  // all periodic
  CollisionParams p;
  p.model = model;
  p.tau = tau;
  p.smagorinsky_cs = cs;
  lbm_test::Sim s = make_sim(N, N, 1, f, p);
  const double k = 2 * kPi / N;
  const double nu = (tau - 0.5) / 3.0;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      const double X = x + 0.5, Y = y + 0.5;
      const double u[3] = {u0 * std::sin(k * X) * std::cos(k * Y), -u0 * std::cos(k * X) * std::sin(k * Y), 0.0};
      const double pr = 0.25 * u0 * u0 * (std::cos(2 * k * X) + std::cos(2 * k * Y));  // rho0 = 1
      s.lat.set_equilibrium(s.lat.cell(x, y, 0), 1.0 + 3.0 * pr, u);
    }
  const long steps = std::max(1L, std::lround(1.0 / (2.0 * nu * k * k)));
  const auto t0 = Clock::now();
  for (long t = 0; t < steps; ++t) s.step();
  const double secs = seconds_since(t0);
  std::vector<double> ux(N * N), uy(N * N);
  compute_macroscopic(s.lat, p.force, nullptr, ux.data(), uy.data(), nullptr);
  const double decay = std::exp(-2.0 * nu * k * k * steps);
  double num = 0, den = 0;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      const double X = x + 0.5, Y = y + 0.5;
      const double ax = u0 * decay * std::sin(k * X) * std::cos(k * Y);
      const double ay = -u0 * decay * std::cos(k * X) * std::sin(k * Y);
      const double ex = ux[y * N + x] - ax, ey = uy[y * N + x] - ay;
      num += ex * ex + ey * ey;
      den += ax * ax + ay * ay;
    }
  AccRow r;
  r.flow = "taylor_green";
  r.scaling = scaling;
  r.model = model_name(model, cs);
  r.n = N;
  r.tau = tau;
  r.u0 = u0;
  r.steps = steps;
  r.error = std::isfinite(num) ? std::sqrt(num / den) : INFINITY;
  r.seconds = secs;
  return r;
}

void mark_pareto(std::vector<AccRow> &rows) {
  for (auto &a : rows) {
    a.pareto = std::isfinite(a.error);
    for (const auto &b : rows)
      if (&a != &b && b.flow == a.flow && b.error < a.error && b.seconds < a.seconds) a.pareto = false;
  }
}

void run_accuracy(bool quick) {
  std::vector<AccRow> rows;
  const std::vector<int> Hs = quick ? std::vector<int>{8, 16, 32} : std::vector<int>{8, 16, 32, 64};
  for (int H : Hs)
    for (CollisionModel m : {CollisionModel::kTRT, CollisionModel::kBGK}) rows.push_back(poiseuille(H, m, 0.8));
  const std::vector<int> Ns = quick ? std::vector<int>{16, 32, 64} : std::vector<int>{16, 32, 64, 128};
  for (int N : Ns) {
    // acoustic scaling: u0 fixed, Re = u0 N / nu = 100
    const double u0a = 0.05, nua = u0a * N / 100.0, taua = 0.5 + 3.0 * nua;
    // diffusive scaling: tau fixed, u0 ~ 1/N
    const double taud = 0.8, u0d = 0.05 * 16.0 / N;
    for (CollisionModel m : {CollisionModel::kTRT, CollisionModel::kBGK}) {
      rows.push_back(taylor_green(N, m, taua, u0a, 0.0, "acoustic"));
      rows.push_back(taylor_green(N, m, taud, u0d, 0.0, "diffusive"));
    }
    rows.push_back(taylor_green(N, CollisionModel::kTRT, taua, u0a, 0.1, "acoustic"));
  }
  std::vector<AccRow> pois, tg;
  for (auto &r : rows) (r.flow == "poiseuille" ? pois : tg).push_back(r);
  mark_pareto(pois);
  mark_pareto(tg);
  std::printf("\nRun time versus error (serial, wall time; * = Pareto-optimal within the flow)\n");
  std::printf("%-13s %-9s %-8s %5s %7s %7s %8s %11s %9s %s\n", "flow", "scaling", "model", "n", "tau", "u0", "steps",
              "L2 rel err", "time [s]", "P");
  for (auto *set : {&pois, &tg}) {
    std::vector<AccRow> v = *set;
    std::stable_sort(v.begin(), v.end(), [](const AccRow &a, const AccRow &b) {
      return a.scaling != b.scaling ? a.scaling < b.scaling : (a.model != b.model ? a.model < b.model : a.n < b.n);
    });
    for (const auto &r : v) {
      std::printf("%-13s %-9s %-8s %5d %7.4f %7.4f %8ld %11.3e %9.3f %s\n", r.flow.c_str(), r.scaling.c_str(),
                  r.model.c_str(), r.n, r.tau, r.u0, r.steps, r.error, r.seconds, r.pareto ? "*" : "");
      std::printf("ACC {\"flow\": \"%s\", \"scaling\": \"%s\", \"model\": \"%s\", \"n\": %d, \"tau\": %.6f, "
                  "\"u0\": %.6f, \"steps\": %ld, \"error\": %.6e, \"seconds\": %.6f, \"pareto\": %s}\n",
                  r.flow.c_str(), r.scaling.c_str(), r.model.c_str(), r.n, r.tau, r.u0, r.steps, r.error, r.seconds,
                  r.pareto ? "true" : "false");
    }
  }
  std::fflush(stdout);
}

// true if the double shear layer stays finite and below |u| = 0.5
bool shear_layer_survives(int N, CollisionModel model, double tau, double cs, double magic, double u0, long steps) {
  BoxBoundaries f;
  CollisionParams p;
  p.model = model;
  p.magic = magic;
  p.tau = tau;
  p.smagorinsky_cs = cs;
  lbm_test::Sim s = make_sim(N, N, 1, f, p);
  const double kappa = 80.0;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      const double Y = (y + 0.5) / N, X = (x + 0.5) / N;
      const double ux = Y <= 0.5 ? u0 * std::tanh(kappa * (Y - 0.25)) : u0 * std::tanh(kappa * (0.75 - Y));
      const double u[3] = {ux, 0.05 * u0 * std::sin(2 * kPi * (X + 0.25)), 0.0};
      s.lat.set_equilibrium(s.lat.cell(x, y, 0), 1.0, u);
    }
  for (long t = 0; t < steps; ++t) {
    s.step();
    if (t % 25 == 24) {
      const FluidDiagnostics d = s.solver.diagnostics();
      if (d.nonfinite_node >= 0 || !(d.max_speed <= 0.5)) return false;
    }
  }
  return true;
}

void run_stability(bool quick) {
  const int N = quick ? 48 : 64;
  const long steps = 20L * N;
  const std::vector<double> taus = quick ? std::vector<double>{0.5005, 0.505, 0.52, 0.6}
                                         : std::vector<double>{0.5001, 0.5005, 0.501, 0.505, 0.51, 0.52, 0.55, 0.6};
  const std::vector<double> ladder = {0.0025, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.4};
  struct M {
    CollisionModel m;
    double cs;
    double magic;
  };
  const double l316 = 3.0 / 16.0;
  const std::vector<M> models = {{CollisionModel::kTRT, 0.0, l316}, {CollisionModel::kTRT, 0.0, 0.25},
                                 {CollisionModel::kBGK, 0.0, l316}, {CollisionModel::kTRT, 0.1, l316},
                                 {CollisionModel::kBGK, 0.1, l316}};
  std::printf("\nStability map: largest stable u0 of the ladder (double shear layer, %dx%d, kappa 80, %ld steps)\n", N,
              N, steps);
  std::printf("%-8s", "tau");
  for (const M &m : models) std::printf(" %9s", model_name(m.m, m.cs, m.magic));
  std::printf("   (Re_max = u0 N / nu for trt)\n");
  const auto t0 = Clock::now();
  for (double tau : taus) {
    std::printf("%-8.4f", tau);
    double first = 0;
    for (std::size_t mi = 0; mi < models.size(); ++mi) {
      const M &m = models[mi];
      // bisection on the ladder: lo survives (or -1), hi fails (or size)
      int lo = -1, hi = static_cast<int>(ladder.size());
      while (hi - lo > 1) {
        const int mid = (lo + hi) / 2;
        if (shear_layer_survives(N, m.m, tau, m.cs, m.magic, ladder[mid], steps))
          lo = mid;
        else
          hi = mid;
      }
      const double u = lo >= 0 ? ladder[lo] : 0.0;
      if (mi == 0) first = u;
      if (lo < 0)
        std::printf(" %9s", "<0.0025");
      else if (hi == static_cast<int>(ladder.size()))
        std::printf(" %8.4f+", u);
      else
        std::printf(" %9.4f", u);
      std::printf("%s", "");
      std::fflush(stdout);
      char line[256];
      std::snprintf(line, sizeof line,
                    "STAB {\"tau\": %.6f, \"model\": \"%s\", \"n\": %d, \"steps\": %ld, \"u0_max\": %.5f, "
                    "\"at_ladder_top\": %s}",
                    tau, model_name(m.m, m.cs, m.magic), N, steps, u, hi == static_cast<int>(ladder.size()) ? "true" : "false");
      static std::vector<std::string> json;
      json.push_back(line);
      if (mi + 1 == models.size()) {
        std::printf("   (%.0f)\n", first * N / ((tau - 0.5) / 3.0));
        for (const auto &j : json) std::printf("%s\n", j.c_str());
        json.clear();
      }
    }
  }
  std::printf("stability map took %.1f s\n", seconds_since(t0));
  std::fflush(stdout);
}

bool has(const std::string &list, const std::string &item) {
  return ("," + list + ",").find("," + item + ",") != std::string::npos;
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  std::string modes = "accuracy,stability";
  bool quick = false;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--modes" && a + 1 < argc) {
      modes = argv[++a];
    } else if (arg == "--quick") {
      quick = true;
    } else {
      std::fprintf(stderr, "usage: bench_accuracy [--modes accuracy,stability] [--quick]\n");
      MPI_Finalize();
      return arg == "--help" ? 0 : 2;
    }
  }
  if (has(modes, "accuracy")) run_accuracy(quick);
  if (has(modes, "stability")) run_stability(quick);
  MPI_Finalize();
  return 0;
}
