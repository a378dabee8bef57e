// Fused in-place (AA) stream-collide kernel for D3Q19 (see lbm_collision.h,
// lbm_lattice.h for the phases, docs/lbm_core.md for the physics and the
// performance notes).
//
// Structure: the owned block is swept row by row (x fastest); each row is split
// into runs of consecutive kFluid nodes, each run into chunks of at most kChunk
// nodes. LES off and no body force: one fused unit-stride loop per chunk (pass_fused):
// pull the 19 populations into registers, moments, collision of the rest
// population and the 9 opposite pairs, 19 stores. LES on or body force: two
// passes that the compiler vectorises:
//   pass 1 ("moments"): load the 19 populations of every node of the chunk
//     from its pull slots, compute rho, u (Guo), |u|^2, u.F and, with
//     LES, the local relaxation rates; store them in small row buffers (L1);
//   pass 2 ("collide"): for the rest direction and for each of the 9 opposite
//     pairs (i, i+1) re-load the two loaded populations (now L1/L2 hits), do
//     the TRT/BGK collision with Guo forcing and store them into the post slots.
// Both evaluate the same expressions in the same order, so the LES kernel with
// Cs = 0 reproduces the fused path bit for bit (tested).
// Every direction-dependent coefficient is a compile-time constant (templates
// over the direction index), so the hot loops have no per-direction branches
// and no multiplications by 0 or +-1. Macroscopic fields are not written.
#include "lbm_collision.h"


#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <type_traits>
#include <utility>

#if defined(__AVX__) || defined(__SSE2__)
#include <immintrin.h>
#endif

namespace lbm {
namespace {

constexpr int kChunk = 128;  // 19 pulled rows of 128 doubles = 19.5 KiB: stays in L1

struct KernelConsts {
  double om_p = 0.0, om_m = 0.0;  // constant rates (LES off)
  double tau0 = 0.0, lambda = 0.0;
  double les_c = 0.0;  // 18 Cs^2
  double force[3] = {0.0, 0.0, 0.0};
  double cF[kQ] = {};  // c_i . F
  double om_b = 0.0;   // bulk relaxation rate 1/bulk_tau (BULK kernels only)
};

struct alignas(64) RowBuffers {
  alignas(64) double rho[kChunk];
  alignas(64) double ux[kChunk];
  alignas(64) double uy[kChunk];
  alignas(64) double uz[kChunk];
  alignas(64) double usq[kChunk];  // |u|^2 (the 1.5 is applied by the users, as in pass_fused)
  alignas(64) double uf[kChunk];   // u . F (forcing only)
  alignas(64) double omp[kChunk];  // omega+ (LES only)
  alignas(64) double omm[kChunk];  // omega- (LES only)
  alignas(64) double bulk[kChunk];  // trace correction B (BULK only), see bulk_terms()
};

struct alignas(64) DiagLanes {
  alignas(64) double mass[kChunk];
  alignas(64) double mx[kChunk];
  alignas(64) double my[kChunk];
  alignas(64) double mz[kChunk];
  alignas(64) double u2max[kChunk];
};

// In-place sqrt of a[0..n) (arguments >= 0). std::sqrt in a loop is not
// vectorised by GCC unless -fno-math-errno (the errno branch is control flow),
// so the LES pass calls this on its row buffers instead.
inline void sqrt_inplace(double *__restrict a, int n) {
  int x = 0;
#if defined(__AVX__)
  for (; x + 4 <= n; x += 4) _mm256_storeu_pd(a + x, _mm256_sqrt_pd(_mm256_loadu_pd(a + x)));
#elif defined(__SSE2__)
  for (; x + 2 <= n; x += 2) _mm_storeu_pd(a + x, _mm_sqrt_pd(_mm_loadu_pd(a + x)));
#endif
  for (; x < n; ++x) a[x] = std::sqrt(a[x]);
}

// c . u for a lattice vector with compile-time components in {-1, 0, 1}
// (at most two non-zero in D3Q19); no multiplications by 0 or 1.
template <int CX, int CY, int CZ>
inline double cdot(double ux, double uy, double uz) {
  static_assert(!(CX != 0 && CY != 0 && CZ != 0), "D3Q19 has no body diagonals");
  if constexpr (CX != 0 && CY != 0) {
    return (CX > 0 ? ux : -ux) + (CY > 0 ? uy : -uy);
  } else if constexpr (CX != 0 && CZ != 0) {
    return (CX > 0 ? ux : -ux) + (CZ > 0 ? uz : -uz);
  } else if constexpr (CY != 0 && CZ != 0) {
    return (CY > 0 ? uy : -uy) + (CZ > 0 ? uz : -uz);
  } else if constexpr (CX != 0) {
    return CX > 0 ? ux : -ux;
  } else if constexpr (CY != 0) {
    return CY > 0 ? uy : -uy;
  } else if constexpr (CZ != 0) {
    return CZ > 0 ? uz : -uz;
  } else {
    return 0.0;
  }
}

// Load of a stored (shifted) population as f = A + w_i, store of f as A = f - w_i
// (lbm_lattice.h): double arithmetic whatever the storage precision.
template <int I, class T>
__attribute__((always_inline)) inline double ld(T v) {
  return static_cast<double>(v) + kWeight[I];
}
template <int I, class T>
__attribute__((always_inline)) inline T st(double f) {
  return static_cast<T>(f - kWeight[I]);
}

// Pass 1: pulled moments of one chunk.
template <class T, bool LES, bool FORCE, bool BGK, bool BULK>
inline void pass_moments(const T *const *s, int n, RowBuffers &b, const KernelConsts &k) {
  const T *__restrict s0 = s[0], *__restrict s1 = s[1], *__restrict s2 = s[2], *__restrict s3 = s[3];
  const T *__restrict s4 = s[4], *__restrict s5 = s[5], *__restrict s6 = s[6], *__restrict s7 = s[7];
  const T *__restrict s8 = s[8], *__restrict s9 = s[9], *__restrict s10 = s[10], *__restrict s11 = s[11];
  const T *__restrict s12 = s[12], *__restrict s13 = s[13], *__restrict s14 = s[14];
  const T *__restrict s15 = s[15], *__restrict s16 = s[16], *__restrict s17 = s[17];
  const T *__restrict s18 = s[18];
  double *__restrict rho = b.rho;
  double *__restrict bux = b.ux;
  double *__restrict buy = b.uy;
  double *__restrict buz = b.uz;
  double *__restrict busq = b.usq;
  double *__restrict buf = b.uf;
  double *__restrict bomp = b.omp;
  double *__restrict bbulk = b.bulk;
  const double hfx = 0.5 * k.force[0], hfy = 0.5 * k.force[1], hfz = 0.5 * k.force[2];
  const double fx = k.force[0], fy = k.force[1], fz = k.force[2];
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const double f0 = ld<0>(s0[x]), f1 = ld<1>(s1[x]), f2 = ld<2>(s2[x]), f3 = ld<3>(s3[x]), f4 = ld<4>(s4[x]), f5 = ld<5>(s5[x]), f6 = ld<6>(s6[x]);
    const double f7 = ld<7>(s7[x]), f8 = ld<8>(s8[x]), f9 = ld<9>(s9[x]), f10 = ld<10>(s10[x]), f11 = ld<11>(s11[x]), f12 = ld<12>(s12[x]);
    const double f13 = ld<13>(s13[x]), f14 = ld<14>(s14[x]), f15 = ld<15>(s15[x]), f16 = ld<16>(s16[x]), f17 = ld<17>(s17[x]), f18 = ld<18>(s18[x]);
    const double r = ((f0 + (f1 + f2)) + ((f3 + f4) + (f5 + f6))) +
                     (((f7 + f8) + (f9 + f10)) + ((f11 + f12) + (f13 + f14))) + ((f15 + f16) + (f17 + f18));
    double jx = ((f1 - f2) + (f7 - f8)) + ((f9 - f10) + (f11 - f12)) + (f15 - f16);
    double jy = ((f3 - f4) + (f7 - f8)) + ((f13 - f14) + (f16 - f15)) + (f17 - f18);
    double jz = ((f5 - f6) + (f9 - f10)) + ((f12 - f11) + (f13 - f14)) + (f18 - f17);
    if constexpr (FORCE) {
      jx += hfx;
      jy += hfy;
      jz += hfz;
    }
    const double inv = 1.0 / r;
    const double ux = jx * inv, uy = jy * inv, uz = jz * inv;
    rho[x] = r;
    bux[x] = ux;
    buy[x] = uy;
    buz[x] = uz;
    const double u2 = ux * ux + uy * uy + uz * uz;
    busq[x] = u2;
    if constexpr (FORCE) buf[x] = ux * fx + uy * fy + uz * fz;
    if constexpr (BULK) {
      // trace of the non-equilibrium momentum flux, sum |c|^2 f - rho (|u|^2 + 3 cs^2),
      // plus u.F: the trace of Guo's second-order source (its half-force part)
      const double c2f = (((f1 + f2) + (f3 + f4)) + (f5 + f6)) +
                         2.0 * ((((f7 + f8) + (f9 + f10)) + ((f11 + f12) + (f13 + f14))) + ((f15 + f16) + (f17 + f18)));
      double tr = c2f - r * (u2 + 1.0);
      if constexpr (FORCE) tr += ux * fx + uy * fy + uz * fz;
      bbulk[x] = tr;
    }
    if constexpr (LES) {
      // Non-equilibrium momentum flux Pi^neq = sum_i c_i c_i f_i - rho (u u + cs^2 I).
      const double rux = r * ux, ruy = r * uy, ruz = r * uz, rcs2 = r * kCs2;
      const double pxx = (((f1 + f2) + (f7 + f8)) + ((f9 + f10) + (f11 + f12)) + (f15 + f16)) - (rux * ux + rcs2);
      const double pyy = (((f3 + f4) + (f7 + f8)) + ((f13 + f14) + (f15 + f16)) + (f17 + f18)) - (ruy * uy + rcs2);
      const double pzz = (((f5 + f6) + (f9 + f10)) + ((f11 + f12) + (f13 + f14)) + (f17 + f18)) - (ruz * uz + rcs2);
      const double pxy = ((f7 + f8) - (f15 + f16)) - rux * uy;
      const double pxz = ((f9 + f10) - (f11 + f12)) - rux * uz;
      const double pyz = ((f13 + f14) - (f17 + f18)) - ruy * uz;
      // Q = Pi^neq : Pi^neq; the rates follow in les_rates() (sqrt vectorised).
      bomp[x] = 2.0 * ((pxx * pxx + pyy * pyy + pzz * pzz) + 2.0 * (pxy * pxy + pxz * pxz + pyz * pyz));
    }
  }
}

// LES rates from 2Q (left in b.omp by pass_moments). Hou et al. (1996), Yu,
// Girimaji & Luo (2005), lattice units dx = dt = 1:
//   tau = tau0 + tau_t,  tau_t = (sqrt(tau0^2 + 18 Cs^2 sqrt(2 Q) / rho) - tau0) / 2,
// omega+ = 1/tau, omega- from the magic parameter (TRT) or = omega+ (BGK).
template <bool BGK>
inline void les_rates(int n, RowBuffers &b, const KernelConsts &k) {
  double *__restrict a = b.omp;
  double *__restrict om = b.omm;
  const double *__restrict rho = b.rho;
  const double tau0 = k.tau0, tau0sq = k.tau0 * k.tau0, les_c = k.les_c, lambda = k.lambda;
  sqrt_inplace(a, n);  // sqrt(2Q)
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) a[x] = tau0sq + les_c * a[x] / rho[x];
  sqrt_inplace(a, n);
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const double tau = 0.5 * (tau0 + a[x]);
    const double omp = 1.0 / tau;
    a[x] = omp;
    if constexpr (BGK) {
      om[x] = omp;
    } else {
      om[x] = 1.0 / (0.5 + lambda / (tau - 0.5));
    }
  }
}

// Bulk-viscosity correction (Dellar 2001): after the TRT/BGK collision the
// trace T of the non-equilibrium momentum flux (with Guo's source) must decay
// with omega_b instead of omega+. Adding
//   Delta f_i = (omega+ - omega_b) (3/2) w_i (|c_i|^2 - 1) T
// does it: it carries no mass or momentum, an isotropic second moment
// (omega+ - omega_b) T I / 3, and is zero for the 6 axis directions, so only
// the rest and the 12 diagonal populations change. Leaves B = (3/2)(omega+ - omega_b) T.
template <bool LES>
inline void bulk_terms(int n, RowBuffers &b, const KernelConsts &k) {
  double *__restrict t = b.bulk;
  const double *__restrict bomp = b.omp;
  const double om_c = k.om_p, om_b = k.om_b;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) t[x] *= 1.5 * ((LES ? bomp[x] : om_c) - om_b);
}

// Pass 2, rest population.
template <class T, bool LES, bool FORCE, bool BULK>
inline void pass_rest(const T *const *s, T *const *d, int n, const RowBuffers &b, const KernelConsts &k) {
  // Rest weight chosen so that the weights sum to exactly 1 in binary:
  // fl(1/3) + 6 fl(1/18) + 12 fl(1/36) = 1 - 5.6e-17, which would make the
  // equilibrium lose omega * 5.6e-17 * rho of mass per node and step (a
  // systematic drift of ~1e-12 per 1e4 steps); 1 - (6 w1 + 12 w7) is exact.
  constexpr double w = 1.0 - (6.0 * kWeight[1] + 12.0 * kWeight[7]);
  const T *__restrict s0 = s[0];
  T *__restrict d0 = d[0];
  const double *__restrict rho = b.rho;
  const double *__restrict usq = b.usq;
  const double *__restrict uf = b.uf;
  const double *__restrict bomp = b.omp;
  const double *__restrict bbulk = b.bulk;
  const double om_c = k.om_p;
  const double src_c = (1.0 - 0.5 * k.om_p) * w * -3.0;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const double f = ld<0>(s0[x]);
    const double op = LES ? bomp[x] : om_c;
    double out = f - op * (f - w * rho[x] * (1.0 - 1.5 * usq[x]));
    if constexpr (BULK) out -= w * bbulk[x];  // |c_0|^2 - 1 = -1
    if constexpr (FORCE) {
      if constexpr (LES) {
        out += (1.0 - 0.5 * op) * w * -3.0 * uf[x];
      } else {
        out += src_c * uf[x];
      }
    }
    d0[x] = st<0, T>(out);
  }
}

// Pass 2, opposite pair (I, I+1), I odd.
template <class T, int I, bool LES, bool FORCE, bool BULK>
inline void pass_pair(const T *const *s, T *const *d, int n, const RowBuffers &b, const KernelConsts &k) {
  constexpr int O = kOpposite[I];
  static_assert(O == I + 1, "pairs are (odd, odd + 1)");
  constexpr int CX = kCx[I], CY = kCy[I], CZ = kCz[I];
  constexpr double w = kWeight[I];
  const T *__restrict si = s[I];
  const T *__restrict so = s[O];
  T *__restrict di = d[I];
  T *__restrict dO = d[O];
  const double *__restrict rho = b.rho;
  const double *__restrict ux = b.ux;
  const double *__restrict uy = b.uy;
  const double *__restrict uz = b.uz;
  const double *__restrict usq = b.usq;
  const double *__restrict uf = b.uf;
  const double *__restrict bomp = b.omp;
  const double *__restrict bomm = b.omm;
  const double *__restrict bbulk = b.bulk;
  // the bulk correction is w_i (|c_i|^2 - 1) B: zero on the axes, +w B on the diagonals
  constexpr bool kDiagonal = (CX != 0) + (CY != 0) + (CZ != 0) == 2;
  const double omp_c = k.om_p, omm_c = k.om_m;
  const double cf = k.cF[I];
  const double w9cf = 9.0 * w * cf, w3 = 3.0 * w;
  const double sp_c = 1.0 - 0.5 * k.om_p;             // (1 - omega+/2), LES off
  const double sm_c = (1.0 - 0.5 * k.om_m) * w3 * cf;  // (1 - omega-/2) S_i^-, LES off
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const double fi = ld<I>(si[x]), fo = ld<O>(so[x]);
    const double cu = cdot<CX, CY, CZ>(ux[x], uy[x], uz[x]);
    const double wr = w * rho[x];
    const double feq_p = wr * (1.0 + 4.5 * cu * cu - 1.5 * usq[x]);
    const double feq_m = wr * 3.0 * cu;
    const double op = LES ? bomp[x] : omp_c;
    const double om = LES ? bomm[x] : omm_c;
    const double dp = op * (0.5 * (fi + fo) - feq_p);
    const double dm = om * (0.5 * (fi - fo) - feq_m);
    double oi, oo;
    if constexpr (FORCE) {
      // Guo source split into S^+ = w (9 (c.u)(c.F) - 3 u.F), S^- = 3 w c.F,
      // each with its own (1 - omega/2) prefactor.
      const double sp = (LES ? (1.0 - 0.5 * op) : sp_c) * (w9cf * cu - w3 * uf[x]);
      const double sm = LES ? (1.0 - 0.5 * om) * w3 * cf : sm_c;
      oi = fi - dp - dm + sp + sm;
      oo = fo - dp + dm + sp - sm;
    } else {
      oi = fi - dp - dm;
      oo = fo - dp + dm;
    }
    if constexpr (BULK && kDiagonal) {
      const double bw = w * bbulk[x];
      oi += bw;
      oo += bw;
    }
    di[x] = st<I, T>(oi);
    dO[x] = st<O, T>(oo);
  }
}

template <class T, bool LES, bool FORCE, bool BULK, int... P>
inline void pass_all_pairs(const T *const *s, T *const *d, int n, const RowBuffers &b,
                           const KernelConsts &k, std::integer_sequence<int, P...>) {
  (pass_pair<T, 2 * P + 1, LES, FORCE, BULK>(s, d, n, b, k), ...);
}

// Collision of one opposite pair (I, I+1) from values in registers; the
// same expressions, in the same order, as pass_pair<I, false, FORCE> (so the
// fused and the two-pass paths give identical bits).
template <int I, bool FORCE>
__attribute__((always_inline)) inline void collide_pair(double fi, double fo, double r, double ux, double uy,
                                                        double uz, double usq, double uf, const KernelConsts &k,
                                                        double &oi, double &oo) {
  constexpr int CX = kCx[I], CY = kCy[I], CZ = kCz[I];
  constexpr double w = kWeight[I];
  const double cu = cdot<CX, CY, CZ>(ux, uy, uz);
  const double wr = w * r;
  const double feq_p = wr * (1.0 + 4.5 * cu * cu - 1.5 * usq);
  const double feq_m = wr * 3.0 * cu;
  const double dp = k.om_p * (0.5 * (fi + fo) - feq_p);
  const double dm = k.om_m * (0.5 * (fi - fo) - feq_m);
  if constexpr (FORCE) {
    const double cf = k.cF[I];
    const double w9cf = 9.0 * w * cf, w3 = 3.0 * w;
    const double sp = (1.0 - 0.5 * k.om_p) * (w9cf * cu - w3 * uf);
    const double sm = (1.0 - 0.5 * k.om_m) * w3 * cf;
    oi = fi - dp - dm + sp + sm;
    oo = fo - dp + dm + sp - sm;
  } else {
    oi = fi - dp - dm;
    oo = fo - dp + dm;
  }
}

// Single fused pass (LES off): pull, moments and collision of every node in
// one loop, all 19 populations in registers (one AVX-512/AVX2 vector of
// nodes at a time), 19 loads and 19 stores per node and no row buffers except
// rho/u for the optional diagnostics. Same arithmetic as pass_moments +
// pass_rest + pass_pair (bitwise identical results).
template <class T, bool FORCE, bool DIAG>
inline void pass_fused(const T *const *s, T *const *d, int n, RowBuffers &b, const KernelConsts &k) {
  const T *__restrict s0 = s[0], *__restrict s1 = s[1], *__restrict s2 = s[2], *__restrict s3 = s[3];
  const T *__restrict s4 = s[4], *__restrict s5 = s[5], *__restrict s6 = s[6], *__restrict s7 = s[7];
  const T *__restrict s8 = s[8], *__restrict s9 = s[9], *__restrict s10 = s[10], *__restrict s11 = s[11];
  const T *__restrict s12 = s[12], *__restrict s13 = s[13], *__restrict s14 = s[14];
  const T *__restrict s15 = s[15], *__restrict s16 = s[16], *__restrict s17 = s[17];
  const T *__restrict s18 = s[18];
  T *__restrict d0 = d[0], *__restrict d1 = d[1], *__restrict d2 = d[2], *__restrict d3 = d[3];
  T *__restrict d4 = d[4], *__restrict d5 = d[5], *__restrict d6 = d[6], *__restrict d7 = d[7];
  T *__restrict d8 = d[8], *__restrict d9 = d[9], *__restrict d10 = d[10], *__restrict d11 = d[11];
  T *__restrict d12 = d[12], *__restrict d13 = d[13], *__restrict d14 = d[14];
  T *__restrict d15 = d[15], *__restrict d16 = d[16], *__restrict d17 = d[17];
  T *__restrict d18 = d[18];
  double *__restrict brho = b.rho;
  double *__restrict bux = b.ux;
  double *__restrict buy = b.uy;
  double *__restrict buz = b.uz;
  const double hfx = 0.5 * k.force[0], hfy = 0.5 * k.force[1], hfz = 0.5 * k.force[2];
  const double fx = k.force[0], fy = k.force[1], fz = k.force[2];
  constexpr double w0 = 1.0 - (6.0 * kWeight[1] + 12.0 * kWeight[7]);
  const double om_c = k.om_p;
  const double src_c = (1.0 - 0.5 * k.om_p) * w0 * -3.0;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const double f0 = ld<0>(s0[x]), f1 = ld<1>(s1[x]), f2 = ld<2>(s2[x]), f3 = ld<3>(s3[x]), f4 = ld<4>(s4[x]), f5 = ld<5>(s5[x]), f6 = ld<6>(s6[x]);
    const double f7 = ld<7>(s7[x]), f8 = ld<8>(s8[x]), f9 = ld<9>(s9[x]), f10 = ld<10>(s10[x]), f11 = ld<11>(s11[x]), f12 = ld<12>(s12[x]);
    const double f13 = ld<13>(s13[x]), f14 = ld<14>(s14[x]), f15 = ld<15>(s15[x]), f16 = ld<16>(s16[x]), f17 = ld<17>(s17[x]), f18 = ld<18>(s18[x]);
    const double r = ((f0 + (f1 + f2)) + ((f3 + f4) + (f5 + f6))) +
                     (((f7 + f8) + (f9 + f10)) + ((f11 + f12) + (f13 + f14))) + ((f15 + f16) + (f17 + f18));
    double jx = ((f1 - f2) + (f7 - f8)) + ((f9 - f10) + (f11 - f12)) + (f15 - f16);
    double jy = ((f3 - f4) + (f7 - f8)) + ((f13 - f14) + (f16 - f15)) + (f17 - f18);
    double jz = ((f5 - f6) + (f9 - f10)) + ((f12 - f11) + (f13 - f14)) + (f18 - f17);
    if constexpr (FORCE) {
      jx += hfx;
      jy += hfy;
      jz += hfz;
    }
    const double inv = 1.0 / r;
    const double ux = jx * inv, uy = jy * inv, uz = jz * inv;
    const double usq = ux * ux + uy * uy + uz * uz;  // |u|^2; 1.5 applied in the same statements as in pass 2
    const double uf = FORCE ? ux * fx + uy * fy + uz * fz : 0.0;
    if constexpr (DIAG) {
      brho[x] = r;
      bux[x] = ux;
      buy[x] = uy;
      buz[x] = uz;
    }
    double out0 = f0 - om_c * (f0 - w0 * r * (1.0 - 1.5 * usq));
    if constexpr (FORCE) out0 += src_c * uf;
    d0[x] = st<0, T>(out0);
    double a, c;
    collide_pair<1, FORCE>(f1, f2, r, ux, uy, uz, usq, uf, k, a, c);
    d1[x] = st<1, T>(a), d2[x] = st<2, T>(c);
    collide_pair<3, FORCE>(f3, f4, r, ux, uy, uz, usq, uf, k, a, c);
    d3[x] = st<3, T>(a), d4[x] = st<4, T>(c);
    collide_pair<5, FORCE>(f5, f6, r, ux, uy, uz, usq, uf, k, a, c);
    d5[x] = st<5, T>(a), d6[x] = st<6, T>(c);
    collide_pair<7, FORCE>(f7, f8, r, ux, uy, uz, usq, uf, k, a, c);
    d7[x] = st<7, T>(a), d8[x] = st<8, T>(c);
    collide_pair<9, FORCE>(f9, f10, r, ux, uy, uz, usq, uf, k, a, c);
    d9[x] = st<9, T>(a), d10[x] = st<10, T>(c);
    collide_pair<11, FORCE>(f11, f12, r, ux, uy, uz, usq, uf, k, a, c);
    d11[x] = st<11, T>(a), d12[x] = st<12, T>(c);
    collide_pair<13, FORCE>(f13, f14, r, ux, uy, uz, usq, uf, k, a, c);
    d13[x] = st<13, T>(a), d14[x] = st<14, T>(c);
    collide_pair<15, FORCE>(f15, f16, r, ux, uy, uz, usq, uf, k, a, c);
    d15[x] = st<15, T>(a), d16[x] = st<16, T>(c);
    collide_pair<17, FORCE>(f17, f18, r, ux, uy, uz, usq, uf, k, a, c);
    d17[x] = st<17, T>(a), d18[x] = st<18, T>(c);
  }
}

// First owned fluid cell (sweep order) whose density or velocity after the
// sweep is not finite (a NaN/Inf input always gives a non-finite output).
long long find_nonfinite(const Lattice &lat) {
  for (int z = 0; z < lat.nz(); ++z)
    for (int y = 0; y < lat.ny(); ++y)
      for (int x = 0; x < lat.nx(); ++x) {
        const std::size_t c = lat.cell(x, y, z);
        if (lat.node_type(c) != kFluid) continue;
        double r = 0, j[3] = {0, 0, 0};
        for (int i = 0; i < kQ; ++i) {
          const double f = lat.post(i, c);
          r += f;
          j[0] += kCx[i] * f;
          j[1] += kCy[i] * f;
          j[2] += kCz[i] * f;
        }
        if (!std::isfinite(r) || !std::isfinite(j[0] / r) || !std::isfinite(j[1] / r) || !std::isfinite(j[2] / r))
          return static_cast<long long>(c);
      }
  return -1;
}

// One in-place sweep (lbm_lattice.h, phases): phase 0 reads A[i][x] and
// writes A[opp(i)][x]; phase 1 reads A[opp(i)][x - c_i] and writes
// A[i][x + c_i]. Either way node x reads and writes the same 19 slots and no
// other node touches them, so the sweep order is free and the pass functions
// see ordinary read rows s[i] and write rows d[i] (which alias s[opp(i)]:
// every store of node x depends on all its loads, so no store can overtake a
// load of the same slot).
template <class T, bool LES, bool FORCE, bool BGK, bool BULK>
void run_kernel(Lattice &lat, T *A, const KernelConsts &k, StepDiagnostics *diag) {
  const int nx = lat.nx(), ny = lat.ny(), nz = lat.nz();
  const std::size_t N = lat.cell_count();
  const std::uint8_t *type = lat.node_type();
  const bool even = lat.phase() == 0;
  // per-direction row origins relative to the cell index
  std::ptrdiff_t rd[kQ], wr[kQ];
  for (int i = 0; i < kQ; ++i) {
    const std::ptrdiff_t o = lat.neighbour_offset(i);
    const std::ptrdiff_t bi = static_cast<std::ptrdiff_t>(i) * static_cast<std::ptrdiff_t>(N);
    const std::ptrdiff_t bo = static_cast<std::ptrdiff_t>(kOpposite[i]) * static_cast<std::ptrdiff_t>(N);
    rd[i] = even ? bi : bo - o;
    wr[i] = even ? bo : bi + o;
  }

  RowBuffers b;
  DiagLanes lanes;
  if (diag) {
    for (int j = 0; j < kChunk; ++j) lanes.mass[j] = lanes.mx[j] = lanes.my[j] = lanes.mz[j] = lanes.u2max[j] = 0.0;
  }
  const T *s[kQ];
  T *d[kQ];

  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      const std::size_t base = lat.cell(0, y, z);
      const std::uint8_t *t = type + base;
      int x = 0;
      while (x < nx) {
        if (t[x] != kFluid) {
          ++x;
          continue;
        }
        int e = x + 1;
        const int emax = (nx - x > kChunk) ? x + kChunk : nx;
        while (e < emax && t[e] == kFluid) ++e;
        const int n = e - x;
        const std::ptrdiff_t c0 = static_cast<std::ptrdiff_t>(base) + x;
        for (int i = 0; i < kQ; ++i) {
          s[i] = A + (rd[i] + c0);
          d[i] = A + (wr[i] + c0);
        }
#ifndef LBM_TWO_PASS
#ifdef LBM_FUSED_FORCE
        constexpr bool kFused = !LES && !BULK;
#else
        // Fused only without body force: with the Guo terms the fused loop
        // ran 8 % slower than the two passes (register pressure; interleaved
        // A/B on the flume, docs/performance.md), without it 8 % faster.
        constexpr bool kFused = !LES && !FORCE && !BULK;
#endif
        if constexpr (kFused) {
          if (diag)
            pass_fused<T, FORCE, true>(s, d, n, b, k);
          else
            pass_fused<T, FORCE, false>(s, d, n, b, k);
        } else
#endif
        {
          pass_moments<T, LES, FORCE, BGK, BULK>(s, n, b, k);
          if constexpr (LES) les_rates<BGK>(n, b, k);
          if constexpr (BULK) bulk_terms<LES>(n, b, k);
          pass_rest<T, LES, FORCE, BULK>(s, d, n, b, k);
          pass_all_pairs<T, LES, FORCE, BULK>(s, d, n, b, k, std::make_integer_sequence<int, 9>{});
        }
        if (diag) {
          double *__restrict lm = lanes.mass;
          double *__restrict lx = lanes.mx;
          double *__restrict ly = lanes.my;
          double *__restrict lz = lanes.mz;
          double *__restrict lu = lanes.u2max;
          const double *__restrict rho = b.rho;
          const double *__restrict ux = b.ux;
          const double *__restrict uy = b.uy;
          const double *__restrict uz = b.uz;
          for (int j = 0; j < n; ++j) {
            const double r = rho[j];
            lm[j] += r;
            lx[j] += r * ux[j];
            ly[j] += r * uy[j];
            lz[j] += r * uz[j];
            const double u2 = ux[j] * ux[j] + uy[j] * uy[j] + uz[j] * uz[j];
            const double m = lu[j];
            lu[j] = u2 > m ? u2 : m;
          }
        }
        x = e;
      }
    }
  }
  lat.flip_phase();

  if (diag) {
    double m = 0, px = 0, py = 0, pz = 0, u2 = 0;
    bool bad = false;
    for (int j = 0; j < kChunk; ++j) {
      m += lanes.mass[j];
      px += lanes.mx[j];
      py += lanes.my[j];
      pz += lanes.mz[j];
      if (!(lanes.u2max[j] <= u2)) u2 = lanes.u2max[j];
      if (std::isnan(lanes.u2max[j])) bad = true;
    }
    diag->mass = m;
    diag->momentum[0] = px;
    diag->momentum[1] = py;
    diag->momentum[2] = pz;
    diag->max_speed = std::sqrt(u2);
    diag->nonfinite_cell = -1;
    // One cheap test on the accumulated sums; only on failure the block is
    // rescanned to find the first offending cell.
    if (bad || !std::isfinite(m + px + py + pz + u2)) diag->nonfinite_cell = find_nonfinite(lat);
  }
}

template <bool LES, bool FORCE, bool BGK, bool BULK>
void run_kernel_any(Lattice &lat, const KernelConsts &k, StepDiagnostics *diag) {
  lat.with_data([&](auto *A) { run_kernel<std::remove_pointer_t<decltype(A)>, LES, FORCE, BGK, BULK>(lat, A, k, diag); });
}

using KernelFn = void (*)(Lattice &, const KernelConsts &, StepDiagnostics *);

KernelConsts make_consts(const CollisionParams &p) {
  if (!(p.tau > 0.5)) throw std::invalid_argument("lbm::stream_collide: tau must be > 1/2");
  if (p.model == CollisionModel::kTRT && !(p.magic > 0.0))
    throw std::invalid_argument("lbm::stream_collide: TRT magic parameter must be > 0");
  if (p.bulk_tau != 0.0 && !(p.bulk_tau > 0.5))
    throw std::invalid_argument("lbm::stream_collide: bulk_tau must be 0 (off) or > 1/2");
  KernelConsts k;
  k.tau0 = p.tau;
  k.lambda = p.magic;
  k.om_p = 1.0 / p.tau;
  k.om_m = (p.model == CollisionModel::kBGK) ? k.om_p : trt_omega_minus(p.tau, p.magic);
  k.les_c = 18.0 * p.smagorinsky_cs * p.smagorinsky_cs;
  k.om_b = p.bulk_tau > 0.0 ? 1.0 / p.bulk_tau : 0.0;
  for (int d = 0; d < 3; ++d) k.force[d] = p.force[d];
  for (int i = 0; i < kQ; ++i) k.cF[i] = kCx[i] * p.force[0] + kCy[i] * p.force[1] + kCz[i] * p.force[2];
  return k;
}

void dispatch(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag, bool les) {
  const KernelConsts k = make_consts(params);
  const bool force = params.force[0] != 0.0 || params.force[1] != 0.0 || params.force[2] != 0.0;
  const bool bgk = params.model == CollisionModel::kBGK;
  const bool bulk = params.bulk_tau > 0.0;
  static const KernelFn table[2][2][2][2] = {
      {{{run_kernel_any<false, false, false, false>, run_kernel_any<false, false, false, true>},
        {run_kernel_any<false, false, true, false>, run_kernel_any<false, false, true, true>}},
       {{run_kernel_any<false, true, false, false>, run_kernel_any<false, true, false, true>},
        {run_kernel_any<false, true, true, false>, run_kernel_any<false, true, true, true>}}},
      {{{run_kernel_any<true, false, false, false>, run_kernel_any<true, false, false, true>},
        {run_kernel_any<true, false, true, false>, run_kernel_any<true, false, true, true>}},
       {{run_kernel_any<true, true, false, false>, run_kernel_any<true, true, false, true>},
        {run_kernel_any<true, true, true, false>, run_kernel_any<true, true, true, true>}}},
  };
  // BGK only changes the LES path (omega- per node); with LES off BGK is TRT
  // with omega- = omega+, same instantiation.
  table[les ? 1 : 0][force ? 1 : 0][(les && bgk) ? 1 : 0][bulk ? 1 : 0](lattice, k, diag);
}

}  // namespace

double trt_omega_minus(double tau, double magic) { return 1.0 / (0.5 + magic / (tau - 0.5)); }

double les_total_tau(double tau0, double smagorinsky_cs, double q, double rho) {
  return 0.5 * (tau0 + std::sqrt(tau0 * tau0 + 18.0 * smagorinsky_cs * smagorinsky_cs * std::sqrt(2.0 * q) / rho));
}

void stream_collide(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag) {
  dispatch(lattice, params, diag, params.smagorinsky_cs != 0.0);
}

void stream_collide_les_kernel(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag) {
  dispatch(lattice, params, diag, true);
}

}  // namespace lbm
