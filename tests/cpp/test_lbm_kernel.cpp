// The optimised kernel against a straightforward per-node reference
// implementation (TRT / BGK, Guo forcing, Smagorinsky), on random states with
// solid nodes breaking the rows into runs and rows longer than one chunk.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "test_lbm_common.h"

using namespace lbm_test;

namespace {

// Post-collision values ref[19 c + i] of every fluid cell from the
// populations the next sweep reads (pull slots), straightforward per node.
void reference_collide(const Lattice &L, const CollisionParams &p, std::vector<double> &out) {
  const std::size_t N = L.cell_count();
  out.assign(kQ * N, 0.0);
  for (int z = 0; z < L.nz(); ++z)
    for (int y = 0; y < L.ny(); ++y)
      for (int x = 0; x < L.nx(); ++x) {
        const std::size_t c = L.cell(x, y, z);
        if (L.node_type(c) != kFluid) continue;
        double f[kQ], rho = 0, j[3] = {0, 0, 0};
        for (int i = 0; i < kQ; ++i) {
          f[i] = L.raw(L.pull_index(i, c)) + kWeight[i];
          rho += f[i];
          j[0] += kCx[i] * f[i];
          j[1] += kCy[i] * f[i];
          j[2] += kCz[i] * f[i];
        }
        double u[3];
        for (int d = 0; d < 3; ++d) u[d] = (j[d] + 0.5 * p.force[d]) / rho;
        // written out here, not the production lbm::equilibrium: the
        // second-order D3Q19 equilibrium (Qian, d'Humieres & Lallemand 1992)
        // with the weights 1/3, 1/18, 1/36
        double feq[kQ];
        const double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        for (int i = 0; i < kQ; ++i) {
          const double w = i == 0 ? 1.0 / 3.0 : (i <= 6 ? 1.0 / 18.0 : 1.0 / 36.0);
          const double cu = kCx[i] * u[0] + kCy[i] * u[1] + kCz[i] * u[2];
          feq[i] = w * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu);
        }
        double tau = p.tau;
        if (p.smagorinsky_cs > 0) {
          double P[3][3] = {};
          for (int i = 0; i < kQ; ++i) {
            const int ci[3] = {kCx[i], kCy[i], kCz[i]};
            for (int a = 0; a < 3; ++a)
              for (int b = 0; b < 3; ++b) P[a][b] += ci[a] * ci[b] * (f[i] - feq[i]);
          }
          double Q = 0;
          for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b) Q += P[a][b] * P[a][b];
          // Smagorinsky closed form (Hou et al. 1996), written out here too:
          // tau = (tau0 + sqrt(tau0^2 + 18 Cs^2 sqrt(2 Q) / rho)) / 2
          tau = 0.5 * (p.tau + std::sqrt(p.tau * p.tau + 18.0 * p.smagorinsky_cs * p.smagorinsky_cs *
                                                           std::sqrt(2.0 * Q) / rho));
        }
        const double omp = 1.0 / tau;
        const double omm = p.model == CollisionModel::kBGK ? omp : 1.0 / (0.5 + p.magic / (tau - 0.5));
        for (int i = 0; i < kQ; ++i) {
          const int o = kOpposite[i];
          const double ci[3] = {double(kCx[i]), double(kCy[i]), double(kCz[i])};
          const double cu = ci[0] * u[0] + ci[1] * u[1] + ci[2] * u[2];
          const double cF = ci[0] * p.force[0] + ci[1] * p.force[1] + ci[2] * p.force[2];
          const double uF = u[0] * p.force[0] + u[1] * p.force[1] + u[2] * p.force[2];
          const double Sp = kWeight[i] * (9 * cu * cF - 3 * uF), Sm = kWeight[i] * 3 * cF;
          const double fp = 0.5 * (f[i] + f[o]), fm = 0.5 * (f[i] - f[o]);
          const double ep = 0.5 * (feq[i] + feq[o]), em = 0.5 * (feq[i] - feq[o]);
          out[kQ * c + i] =
              f[i] - omp * (fp - ep) - omm * (fm - em) + (1 - 0.5 * omp) * Sp + (1 - 0.5 * omm) * Sm;
        }
      }
}

void random_state(Lattice &L, unsigned seed) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<double> d(-1, 1);
  for (std::size_t c = 0; c < L.cell_count(); ++c) {
    const double u[3] = {0.05 * d(g), 0.05 * d(g), 0.05 * d(g)};
    L.set_equilibrium(c, 1 + 0.05 * d(g), u);
    if (L.in_ghost_layer(c)) continue;
    for (int i = 0; i < kQ; ++i) L.set_post(i, c, L.post(i, c) * (1 + 0.02 * d(g)));  // non-equilibrium part
  }
  for (std::size_t c = 0; c < L.cell_count(); ++c)
    if (L.node_type(c) == kFluid && d(g) > 0.8) L.node_type(c) = kSolid;
}

}  // namespace

TEST(LbmKernel, MatchesReferenceImplementation) {
  // Both phases of the in-place sweep, both storage precisions: the sweep's
  // post values equal the per-node reference (double, unshifted f) computed
  // from the values it read (single: up to float arithmetic round-off).
  const int off[3] = {0, 0, 0};
  struct Case {
    CollisionModel m;
    double cs;
    double F;
    bool x_only = false;  // force along x only (its own kernel variant)
    double bulk_tau = 0.0;
  };
  const Case cases[] = {{CollisionModel::kTRT, 0, 0},          {CollisionModel::kTRT, 0, 1e-4},
                        {CollisionModel::kTRT, 0, 1e-4, true},  {CollisionModel::kTRT, 0.2, 0},
                        {CollisionModel::kTRT, 0.2, 1e-4},      {CollisionModel::kTRT, 0.2, 1e-4, true},
                        {CollisionModel::kBGK, 0, 1e-4},        {CollisionModel::kBGK, 0.3, 1e-4},
                        {CollisionModel::kBGK, 0.3, 1e-4, true}};
  for (Precision prec : {Precision::kDouble, Precision::kSingle}) {
    for (const Case &cs : cases) {
      Lattice L(300, 3, 2, off, 1.0, prec);  // rows longer than one kernel chunk (128)
      random_state(L, 11);
      CollisionParams p;
      p.model = cs.m;
      p.tau = 0.62;
      p.magic = 0.25;
      p.smagorinsky_cs = cs.cs;
      p.force[0] = cs.F;
      p.force[1] = cs.x_only ? 0.0 : -0.5 * cs.F;
      p.force[2] = cs.x_only ? 0.0 : 0.25 * cs.F;
      for (int phase = 0; phase < 2; ++phase) {
        ASSERT_EQ(L.phase(), phase);
        std::vector<double> ref;
        reference_collide(L, p, ref);
        long double mass = 0;
        for (int z = 0; z < L.nz(); ++z)
          for (int y = 0; y < L.ny(); ++y)
            for (int x = 0; x < L.nx(); ++x) {
              const std::size_t c = L.cell(x, y, z);
              if (L.node_type(c) != kFluid) continue;
              for (int i = 0; i < kQ; ++i) mass += (long double)L.raw(L.pull_index(i, c)) + kWeight[i];
            }
        StepDiagnostics d;
        stream_collide(L, p, &d);
        ASSERT_EQ(L.phase(), 1 - phase);
        double emax = 0, excess = 0;
        for (int z = 0; z < L.nz(); ++z)
          for (int y = 0; y < L.ny(); ++y)
            for (int x = 0; x < L.nx(); ++x) {
              const std::size_t c = L.cell(x, y, z);
              if (L.node_type(c) != kFluid) continue;
              for (int i = 0; i < kQ; ++i) {
                const double r = ref[kQ * c + i];
                const double e = std::fabs(L.post(i, c) - r);
                // single: float arithmetic on values |g| <~ 0.05 (eps 6e-8), ~20 operations
                const double tol = prec == Precision::kSingle ? 5e-8 : 1e-14;
                emax = std::fmax(emax, e);
                excess = std::fmax(excess, e - tol);
              }
            }
        EXPECT_LE(excess, 0.0) << "model " << int(cs.m) << " Cs " << cs.cs << " F " << cs.F << " x only " << cs.x_only
                               << " phase " << phase
                               << " single " << (prec == Precision::kSingle) << " max error " << emax;
        EXPECT_NEAR(d.mass, static_cast<double>(mass), prec == Precision::kSingle ? 1e-6 : 1e-10);
        EXPECT_EQ(d.nonfinite_cell, -1);
      }
    }
  }
}

namespace {
// Independent reference of the whole fluid step on a periodic box: two
// arrays, f_i(x) = f*_i(x - c_i) with periodic wrap, then reference_collide's
// collision (on a scratch lattice holding f in its phase-0 pull slots).
struct TwoGrid {
  int n[3];
  std::vector<double> f;  // post values, 19 per node, x fastest
  double &at(int x, int y, int z, int i) { return f[kQ * ((static_cast<std::size_t>(z) * n[1] + y) * n[0] + x) + i]; }
};
}  // namespace

TEST(LbmKernel, InPlaceStepsMatchTwoGridReference) {
  // 7 full steps of the shipped step (FluidSolver::step: halo exchange, box
  // walls (none here), kernel) on a periodic box with body force and LES
  // against a plain two-grid pull implementation: the AA pattern's even/odd
  // phases and the periodic ghost handling (edges, corners) must give the
  // same populations.
  const int off[3] = {0, 0, 0};
  const int n[3] = {9, 6, 5};
  CollisionParams p;
  p.tau = 0.58;
  p.smagorinsky_cs = 0.15;
  p.force[0] = 2e-5;
  p.force[2] = -1e-5;
  for (Precision prec : {Precision::kDouble, Precision::kSingle}) {
    Sim sim(n[0], n[1], n[2], periodic_box(), p, prec);
    Lattice &L = sim.lat;
    for (std::size_t c = 0; c < L.cell_count(); ++c) {
      if (L.in_ghost_layer(c)) continue;
      int x[3];
      L.coords(c, x);
      const double u[3] = {0.03 * std::sin(0.7 * x[1] + 0.3 * x[2]), 0.02 * std::cos(0.5 * x[0]), 0.01 * std::sin(x[0] + x[1])};
      L.set_equilibrium(c, 1.0 + 0.01 * std::cos(0.9 * x[2] + x[0]), u);
      for (int i = 0; i < kQ; ++i) L.set_post(i, c, L.post(i, c) * (1 + 0.01 * std::sin(3.0 * i + x[0] - 2 * x[1])));
    }
    TwoGrid ref{{n[0], n[1], n[2]}, std::vector<double>(kQ * n[0] * n[1] * n[2])};
    for (int z = 0; z < n[2]; ++z)
      for (int y = 0; y < n[1]; ++y)
        for (int x = 0; x < n[0]; ++x)
          for (int i = 0; i < kQ; ++i) ref.at(x, y, z, i) = L.post(i, L.cell(x, y, z));
    Lattice scratch(n[0], n[1], n[2], off);
    std::vector<double> out;
    double emax = 0;
    for (int s = 0; s < 7; ++s) {
      // reference: pull with wrap into the scratch lattice's pull slots, collide
      for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
          for (int x = 0; x < n[0]; ++x)
            for (int i = 0; i < kQ; ++i) {
              const int xs = (x - kCx[i] + n[0]) % n[0], ys = (y - kCy[i] + n[1]) % n[1], zs = (z - kCz[i] + n[2]) % n[2];
              scratch.set_raw(scratch.pull_index(i, scratch.cell(x, y, z)), ref.at(xs, ys, zs, i) - kWeight[i]);
            }
      reference_collide(scratch, p, out);
      for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
          for (int x = 0; x < n[0]; ++x)
            for (int i = 0; i < kQ; ++i) ref.at(x, y, z, i) = out[kQ * scratch.cell(x, y, z) + i];
      // shipped: the solver's step
      sim.step();
      for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
          for (int x = 0; x < n[0]; ++x)
            for (int i = 0; i < kQ; ++i) {
              const double e = std::fabs(L.post(i, L.cell(x, y, z)) - ref.at(x, y, z, i));
              emax = std::fmax(emax, e);
              // single: the reference keeps double, the lattice rounds every step
              if (prec == Precision::kSingle) ref.at(x, y, z, i) = L.post(i, L.cell(x, y, z));
            }
    }
    EXPECT_LT(emax, prec == Precision::kDouble ? 1e-14 : 1e-8) << "single " << (prec == Precision::kSingle);
  }
}
