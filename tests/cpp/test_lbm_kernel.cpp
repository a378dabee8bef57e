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

void reference_step(const Lattice &L, const CollisionParams &p, std::vector<double> &out) {
  const std::size_t N = L.cell_count();
  out.assign(L.dst(), L.dst() + kQ * N);
  for (int z = 0; z < L.nz(); ++z)
    for (int y = 0; y < L.ny(); ++y)
      for (int x = 0; x < L.nx(); ++x) {
        const std::size_t c = L.cell(x, y, z);
        if (L.node_type(c) != kFluid) continue;
        double f[kQ], rho = 0, j[3] = {0, 0, 0};
        for (int i = 0; i < kQ; ++i) {
          f[i] = L.src(i, c - L.neighbour_offset(i));
          rho += f[i];
          j[0] += kCx[i] * f[i];
          j[1] += kCy[i] * f[i];
          j[2] += kCz[i] * f[i];
        }
        double u[3];
        for (int d = 0; d < 3; ++d) u[d] = (j[d] + 0.5 * p.force[d]) / rho;
        double feq[kQ];
        for (int i = 0; i < kQ; ++i) feq[i] = equilibrium(i, rho, u);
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
          tau = les_total_tau(p.tau, p.smagorinsky_cs, Q, rho);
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
          out[i * N + c] = f[i] - omp * (fp - ep) - omm * (fm - em) + (1 - 0.5 * omp) * Sp + (1 - 0.5 * omm) * Sm;
        }
      }
}

void random_state(Lattice &L, unsigned seed) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<double> d(-1, 1);
  for (std::size_t c = 0; c < L.cell_count(); ++c) {
    const double u[3] = {0.05 * d(g), 0.05 * d(g), 0.05 * d(g)};
    L.set_equilibrium(c, 1 + 0.05 * d(g), u);
    for (int i = 0; i < kQ; ++i) L.src(i, c) *= 1 + 0.02 * d(g);  // non-equilibrium part
  }
  for (std::size_t c = 0; c < L.cell_count(); ++c)
    if (L.node_type(c) == kFluid && d(g) > 0.8) L.node_type(c) = kSolid;
}

}  // namespace

TEST(LbmKernel, MatchesReferenceImplementation) {
  const int off[3] = {0, 0, 0};
  struct Case {
    CollisionModel m;
    double cs;
    double F;
  };
  const Case cases[] = {{CollisionModel::kTRT, 0, 0},   {CollisionModel::kTRT, 0, 1e-4},
                        {CollisionModel::kTRT, 0.2, 0}, {CollisionModel::kTRT, 0.2, 1e-4},
                        {CollisionModel::kBGK, 0, 1e-4}, {CollisionModel::kBGK, 0.3, 1e-4}};
  for (const Case &cs : cases) {
    Lattice L(300, 3, 2, off);  // rows longer than one kernel chunk (128)
    random_state(L, 11);
    CollisionParams p;
    p.model = cs.m;
    p.tau = 0.62;
    p.magic = 0.25;
    p.smagorinsky_cs = cs.cs;
    p.force[0] = cs.F;
    p.force[1] = -0.5 * cs.F;
    p.force[2] = 0.25 * cs.F;
    std::vector<double> ref;
    reference_step(L, p, ref);
    StepDiagnostics d;
    stream_collide(L, p, &d);
    double emax = 0;
    const std::size_t N = L.cell_count();
    for (std::size_t k = 0; k < kQ * N; ++k) emax = std::fmax(emax, std::fabs(L.dst()[k] - ref[k]));
    EXPECT_LT(emax, 1e-14) << "model " << int(cs.m) << " Cs " << cs.cs << " F " << cs.F;
    // Non-fluid nodes untouched (ref copied dst there), diagnostics consistent.
    double mass = 0;
    for (int z = 0; z < L.nz(); ++z)
      for (int y = 0; y < L.ny(); ++y)
        for (int x = 0; x < L.nx(); ++x) {
          const std::size_t c = L.cell(x, y, z);
          if (L.node_type(c) != kFluid) continue;
          for (int i = 0; i < kQ; ++i) mass += L.src(i, c - L.neighbour_offset(i));
        }
    EXPECT_NEAR(d.mass, mass, 1e-10);
    EXPECT_EQ(d.nonfinite_cell, -1);
  }
}

TEST(LbmKernel, StreamingStoresBitwiseIdentical) {
  const int off[3] = {0, 0, 0};
  Lattice A(131, 4, 3, off), B(131, 4, 3, off);
  random_state(A, 5);
  random_state(B, 5);
  CollisionParams p;
  p.force[0] = 1e-5;
  p.smagorinsky_cs = 0.1;
  stream_collide(A, p, nullptr);
  p.streaming_stores = true;
  stream_collide(B, p, nullptr);
  EXPECT_EQ(std::memcmp(A.dst(), B.dst(), sizeof(double) * kQ * A.cell_count()), 0);
}
