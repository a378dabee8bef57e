// Fused in-place (AA) stream-collide kernel for D3Q19 (see lbm_collision.h,
// lbm_lattice.h for the phases, docs/lbm_core.md for the physics and the
// performance notes).
//
// Shifted form throughout (Lehmann et al. 2022): the kernel works on the
// stored g_i = f_i - w_i, never on f_i. Mass deviation drho = sum g_i, momentum
// j = sum c_i g_i (the w_i cancel), and the shifted equilibrium
//   g_i^eq = w_i (drho + rho (3 c.u + 4.5 (c.u)^2 - 1.5 u^2)),  rho = 1 + drho,
// so no digit is spent on the rest state: single-precision storage and
// arithmetic resolve the deviations, not the unit density.
//
// Structure: the owned block is swept row by row (x fastest); each row is split
// into runs of consecutive kFluid nodes, each run into chunks of at most kChunk
// nodes, and each chunk goes through two passes that the compiler vectorises:
//   pass 1 (pass_moments): load the 19 populations of every node of the chunk,
//     compute the node state (node_moments: drho, rho, u (Guo), |u|^2, u.F,
//     with LES the local rates, with bulk viscosity the trace correction) into
//     small row buffers (L1);
//   pass 2 (pass_collide without body force, else pass_rest and pass_pair):
//     re-load the populations (L1 hits) and collide the rest direction and
//     the 9 opposite pairs (collide_rest, collide_pair), storing into the
//     post slots.
// Every variant uses the same node_moments / collide_pair / collide_rest, so
// the LES kernel with Cs = 0 reproduces the plain one bit for bit (tested).
// Pass 2 touches no new memory, so while it computes the two-pass kernel
// prefetches the next row's lines of the chunk (prefetch_next_row), spread
// over pass 2; without it pass 1 waited on memory and pass 2 on the ALUs, one
// after the other.
// Storage type T (double or float) and arithmetic type R are template
// parameters: double storage computes in double, float storage in float
// (docs/lbm_core.md: measured error and speed of both). Every
// direction-dependent coefficient is a compile-time constant, so the hot
// loops have no per-direction branches and no multiplications by 0 or +-1.
#include "lbm_collision.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#include "lbm_boundary.h"
#include "lbm_prefetch.h"

#if defined(__AVX__) || defined(__SSE2__)
#include <immintrin.h>
#endif

namespace lbm {
namespace {

constexpr int kChunk = 128;  // 19 rows of 128 doubles = 19.5 KiB: stays in L1


// Body force variants: none, along x only (the flume's downslope drive: the
// Guo terms of the 9 directions normal to x reduce to -3 w u.F), general.
constexpr int kNoForce = 0, kForceX = 1, kForceGeneral = 2;

template <class R>
struct KernelConsts {
  R om_p = 0, om_m = 0;  // constant rates (LES off)
  R tau0 = 0, lambda = 0;
  R les_c = 0;  // 18 Cs^2
  R force[3] = {0, 0, 0};
  R cF[kQ] = {};  // c_i . F
  R om_b = 0;     // bulk relaxation rate 1/bulk_tau (BULK kernels only)
  R om_q = 0;     // energy-flux relaxation rate paired with om_b (BULK TRT kernels only)
};

template <class R>
struct alignas(64) RowBuffers {
  alignas(64) R drho[kChunk];
  alignas(64) R ux[kChunk];
  alignas(64) R uy[kChunk];
  alignas(64) R uz[kChunk];
  alignas(64) R usq[kChunk];   // |u|^2
  alignas(64) R uf[kChunk];    // u . F (forcing only)
  alignas(64) R omp[kChunk];   // omega+ (LES only)
  alignas(64) R omm[kChunk];   // omega- (LES only)
  alignas(64) R bulk[kChunk];  // bulk correction B (BULK only), see pass_moments()
  alignas(64) R qx[kChunk];    // energy-flux correction (BULK only), see pass_moments()
  alignas(64) R qy[kChunk];
  alignas(64) R qz[kChunk];
};

struct alignas(64) DiagLanes {
  alignas(64) double dmass[kChunk];  // sum of drho
  alignas(64) double mx[kChunk];
  alignas(64) double my[kChunk];
  alignas(64) double mz[kChunk];
  alignas(64) double u2max[kChunk];
  long long nodes = 0;
};

// c . u for a lattice vector with compile-time components in {-1, 0, 1}
// (at most two non-zero in D3Q19); no multiplications by 0 or 1.
template <int CX, int CY, int CZ, class R>
__attribute__((always_inline)) inline R cdot(R ux, R uy, R uz) {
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
    return R(0);
  }
}

// The state of one node from its 19 shifted populations: the one moments
// routine of every kernel variant.
template <class R>
struct NodeState {
  R drho, rho, ux, uy, uz, usq, uf, q2, trace;
  R qx, qy, qz;  // BULK: non-equilibrium energy flux (see node_moments), later times its rate change / 40
};

template <class R, bool LES, int FORCE, bool BULK>
__attribute__((always_inline)) inline NodeState<R> node_moments(const R (&g)[kQ], const KernelConsts<R> &k) {
  NodeState<R> s;
  const R dr = ((g[0] + (g[1] + g[2])) + ((g[3] + g[4]) + (g[5] + g[6]))) +
               (((g[7] + g[8]) + (g[9] + g[10])) + ((g[11] + g[12]) + (g[13] + g[14]))) +
               ((g[15] + g[16]) + (g[17] + g[18]));
  R jx = ((g[1] - g[2]) + (g[7] - g[8])) + ((g[9] - g[10]) + (g[11] - g[12])) + (g[15] - g[16]);
  R jy = ((g[3] - g[4]) + (g[7] - g[8])) + ((g[13] - g[14]) + (g[16] - g[15])) + (g[17] - g[18]);
  R jz = ((g[5] - g[6]) + (g[9] - g[10])) + ((g[12] - g[11]) + (g[13] - g[14])) + (g[18] - g[17]);
  if constexpr (BULK) {
    // Non-equilibrium energy flux of the orthogonal D3Q19 basis (d'Humieres
    // et al. 2002), q_a = sum_i (5|c_i|^2 - 9) c_ia f_i, q_a^eq = -(2/3) rho u_a,
    // with Guo's half source (q of S^- = -(2/3) F): q_a + (2/3) j_a, j the
    // raw momentum, = (5/3) (diagonals) - (10/3) (axis pair) per component.
    const R ax = g[1] - g[2], ay = g[3] - g[4], az = g[5] - g[6];
    s.qx = R(5.0 / 3.0) * (jx - ax) - R(10.0 / 3.0) * ax;
    s.qy = R(5.0 / 3.0) * (jy - ay) - R(10.0 / 3.0) * ay;
    s.qz = R(5.0 / 3.0) * (jz - az) - R(10.0 / 3.0) * az;
  } else {
    s.qx = s.qy = s.qz = R(0);
  }
  if constexpr (FORCE != kNoForce) {  // Guo et al. (2002): u = (j + F/2) / rho
    jx += R(0.5) * k.force[0];
    if constexpr (FORCE == kForceGeneral) {
      jy += R(0.5) * k.force[1];
      jz += R(0.5) * k.force[2];
    }
  }
  const R r = R(1) + dr;
  const R inv = R(1) / r;
  s.drho = dr;
  s.rho = r;
  s.ux = jx * inv;
  s.uy = jy * inv;
  s.uz = jz * inv;
  s.usq = s.ux * s.ux + s.uy * s.uy + s.uz * s.uz;
  if constexpr (FORCE == kForceGeneral)
    s.uf = s.ux * k.force[0] + s.uy * k.force[1] + s.uz * k.force[2];
  else if constexpr (FORCE == kForceX)
    s.uf = s.ux * k.force[0];
  else
    s.uf = R(0);
  if constexpr (BULK) {
    // trace of the non-equilibrium momentum flux, sum |c|^2 f - rho (|u|^2 + 3 cs^2)
    // = sum |c|^2 g - drho - rho |u|^2 (sum w |c|^2 = 1), plus u.F: the trace
    // of Guo's second-order source (its half-force part)
    const R c2g = (((g[1] + g[2]) + (g[3] + g[4])) + (g[5] + g[6])) +
                  R(2) * ((((g[7] + g[8]) + (g[9] + g[10])) + ((g[11] + g[12]) + (g[13] + g[14]))) +
                          ((g[15] + g[16]) + (g[17] + g[18])));
    R tr = c2g - dr - r * s.usq;
    if constexpr (FORCE) tr += s.uf;
    s.trace = tr;
  } else {
    s.trace = R(0);
  }
  if constexpr (LES) {
    // Pi^neq = sum_i c_i c_i f_i - rho (u u + cs^2 I); with f = g + w the
    // diagonal becomes sum c_a^2 g - rho u_a^2 - drho cs^2.
    const R rux = r * s.ux, ruy = r * s.uy, ruz = r * s.uz, dcs2 = dr * R(kCs2);
    const R pxx = (((g[1] + g[2]) + (g[7] + g[8])) + ((g[9] + g[10]) + (g[11] + g[12])) + (g[15] + g[16])) -
                  (rux * s.ux + dcs2);
    const R pyy = (((g[3] + g[4]) + (g[7] + g[8])) + ((g[13] + g[14]) + (g[15] + g[16])) + (g[17] + g[18])) -
                  (ruy * s.uy + dcs2);
    const R pzz = (((g[5] + g[6]) + (g[9] + g[10])) + ((g[11] + g[12]) + (g[13] + g[14])) + (g[17] + g[18])) -
                  (ruz * s.uz + dcs2);
    const R pxy = ((g[7] + g[8]) - (g[15] + g[16])) - rux * s.uy;
    const R pxz = ((g[9] + g[10]) - (g[11] + g[12])) - rux * s.uz;
    const R pyz = ((g[13] + g[14]) - (g[17] + g[18])) - ruy * s.uz;
    // 2 Q = 2 Pi^neq : Pi^neq; the rates follow in les_rates() (sqrt vectorised)
    s.q2 = R(2) * ((pxx * pxx + pyy * pyy + pzz * pzz) + R(2) * (pxy * pxy + pxz * pxz + pyz * pyz));
  } else {
    s.q2 = R(0);
  }
  return s;
}

// Collision of the rest population (TRT/BGK, Guo source, bulk correction B).
// Rest weight such that the weights sum to exactly 1 in binary (lbm_d3q19.h).
template <class R, int FORCE, bool BULK>
__attribute__((always_inline)) inline R collide_rest(R g0, R drho, R rho, R usq, R uf, R op, R bulk) {
  constexpr double w = kWeight[0];
  const R geq = R(w) * (drho - R(1.5) * rho * usq);
  R out = g0 - op * (g0 - geq);
  if constexpr (BULK) out -= R(w) * bulk;  // |c_0|^2 - 1 = -1
  if constexpr (FORCE) out += (R(1) - R(0.5) * op) * R(-3.0 * w) * uf;
  return out;
}

// Collision of the opposite pair (I, I+1): TRT with rates op (symmetric) and
// om (antisymmetric; BGK: om = op), Guo source split into
// S^+ = w (9 (c.u)(c.F) - 3 u.F) and S^- = 3 w c.F with their own (1 - omega/2),
// bulk correction w_i (|c_i|^2 - 1) B (zero on the axes).
template <int I, class R, int FORCE, bool BULK>
__attribute__((always_inline)) inline void collide_pair(R gi, R go, const NodeState<R> &s, R op, R om, R bulk,
                                                        const KernelConsts<R> &k, R &oi, R &oo) {
  constexpr int CX = kCx[I], CY = kCy[I], CZ = kCz[I];
  constexpr double w = kWeight[I];
  constexpr bool kDiagonal = (CX != 0) + (CY != 0) + (CZ != 0) == 2;
  const R cu = cdot<CX, CY, CZ>(s.ux, s.uy, s.uz);
  const R wr = R(w) * s.rho;
  const R geq_p = wr * (R(4.5) * cu * cu - R(1.5) * s.usq) + R(w) * s.drho;
  const R geq_m = wr * R(3) * cu;
  const R dp = op * (R(0.5) * (gi + go) - geq_p);
  const R dm = om * (R(0.5) * (gi - go) - geq_m);
  if constexpr (FORCE == kForceX && CX == 0) {
    // force along x only and c_i normal to it: c.F = 0, only the -3 w u.F part
    const R sp = (R(1) - R(0.5) * op) * (R(-3.0 * w) * s.uf);
    oi = gi - dp - dm + sp;
    oo = go - dp + dm + sp;
  } else if constexpr (FORCE != kNoForce) {
    const R cf = FORCE == kForceX ? (CX > 0 ? k.force[0] : -k.force[0]) : k.cF[I];
    const R sp = (R(1) - R(0.5) * op) * (R(9.0 * w) * cf * cu - R(3.0 * w) * s.uf);
    const R sm = (R(1) - R(0.5) * om) * R(3.0 * w) * cf;
    oi = gi - dp - dm + sp + sm;
    oo = go - dp + dm + sp - sm;
  } else {
    oi = gi - dp - dm;
    oo = go - dp + dm;
  }
  if constexpr (BULK && kDiagonal) {
    const R bw = R(w) * bulk;
    oi += bw;
    oo += bw;
  }
  if constexpr (BULK) {
    // energy flux relaxed at om_q instead of omega- (pass_moments): along the
    // basis vector (5|c|^2 - 9) c, -4 c on the axes, c on the diagonals
    const R cq = cdot<CX, CY, CZ>(s.qx, s.qy, s.qz);
    const R dq = kDiagonal ? cq : R(-4) * cq;
    oi += dq;
    oo -= dq;
  }
}

// LES rates of one node from 2Q. Hou et al. (1996), Yu, Girimaji & Luo
// (2005), lattice units dx = dt = 1:
//   tau = tau0 + tau_t,  tau_t = (sqrt(tau0^2 + 18 Cs^2 sqrt(2 Q) / rho) - tau0) / 2,
// omega+ = 1/tau, omega- from the magic parameter (TRT) or = omega+ (BGK).
// (std::sqrt vectorises: the file is built with -fno-math-errno.)
template <class R, bool BGK>
__attribute__((always_inline)) inline void les_rates(R q2, R rho, const KernelConsts<R> &k, R &omp, R &omm) {
  const R a = std::sqrt(k.tau0 * k.tau0 + k.les_c * std::sqrt(q2) / rho);
  const R tau = R(0.5) * (k.tau0 + a);
  omp = R(1) / tau;
  omm = BGK ? omp : R(1) / (R(0.5) + k.lambda / (tau - R(0.5)));
}

// Pass 1: state of every node of one chunk into the row buffers, with LES
// the local rates, with bulk viscosity the correction factor
// B = (3/2)(omega+ - omega_b) T (Dellar 2001; applied in collide_pair / collide_rest).
template <class T, class R, bool LES, int FORCE, bool BULK, bool BGK>
inline void pass_moments(const T *const *s, int n, RowBuffers<R> &b, const KernelConsts<R> &k) {
  const T *__restrict s0 = s[0], *__restrict s1 = s[1], *__restrict s2 = s[2], *__restrict s3 = s[3];
  const T *__restrict s4 = s[4], *__restrict s5 = s[5], *__restrict s6 = s[6], *__restrict s7 = s[7];
  const T *__restrict s8 = s[8], *__restrict s9 = s[9], *__restrict s10 = s[10], *__restrict s11 = s[11];
  const T *__restrict s12 = s[12], *__restrict s13 = s[13], *__restrict s14 = s[14];
  const T *__restrict s15 = s[15], *__restrict s16 = s[16], *__restrict s17 = s[17];
  const T *__restrict s18 = s[18];
  R *__restrict bdr = b.drho;
  R *__restrict bux = b.ux;
  R *__restrict buy = b.uy;
  R *__restrict buz = b.uz;
  R *__restrict busq = b.usq;
  R *__restrict buf = b.uf;
  R *__restrict bomp = b.omp;
  R *__restrict bomm = b.omm;
  R *__restrict bbulk = b.bulk;
  R *__restrict bqx = b.qx;
  R *__restrict bqy = b.qy;
  R *__restrict bqz = b.qz;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const R g[kQ] = {R(s0[x]),  R(s1[x]),  R(s2[x]),  R(s3[x]),  R(s4[x]),  R(s5[x]),  R(s6[x]),
                     R(s7[x]),  R(s8[x]),  R(s9[x]),  R(s10[x]), R(s11[x]), R(s12[x]), R(s13[x]),
                     R(s14[x]), R(s15[x]), R(s16[x]), R(s17[x]), R(s18[x])};
    const NodeState<R> st = node_moments<R, LES, FORCE, BULK>(g, k);
    bdr[x] = st.drho;
    bux[x] = st.ux;
    buy[x] = st.uy;
    buz[x] = st.uz;
    busq[x] = st.usq;
    if constexpr (FORCE) buf[x] = st.uf;
    R omp = k.om_p, omm = k.om_m;
    if constexpr (LES) {
      les_rates<R, BGK>(st.q2, st.rho, k, omp, omm);
      bomp[x] = omp;
      bomm[x] = omm;
    }
    // Dellar (2001): the trace T of the non-equilibrium momentum flux decays
    // with omega_b instead of omega+ when (3/2)(omega+ - omega_b) w_i (|c_i|^2 - 1) T
    // is added (no mass, momentum or deviatoric flux; zero on the axes)
    if constexpr (BULK) bbulk[x] = st.trace * (R(1.5) * (omp - k.om_b));
    // TRT pairs each even rate with the odd one through the magic parameter
    // (Ginzburg et al. 2008); with the trace at omega_b, the energy flux q
    // (the odd moment its wall closure pairs with) relaxes at om_q, which
    // gives the (omega_b, om_q) pair the same magic as (omega+, omega-).
    // Left at omega- (near tau = 1/2: magic 12 instead of 3/16), a bounce-
    // back wall layer grew into a blow-up. Added along q's basis vector
    // (norm 40): (omega- - om_q) Q / 40 (no mass, momentum or flux).
    if constexpr (BULK) {
      const R kq = BGK ? R(0) : (omm - k.om_q) * R(1.0 / 40.0);
      bqx[x] = kq * st.qx;
      bqy[x] = kq * st.qy;
      bqz[x] = kq * st.qz;
    }
  }
}

// Pass 2, rest population.
template <class T, class R, bool LES, int FORCE, bool BULK>
inline void pass_rest(const T *const *s, T *const *d, int n, const RowBuffers<R> &b, const KernelConsts<R> &k) {
  const T *__restrict s0 = s[0];
  T *__restrict d0 = d[0];
  const R *__restrict drho = b.drho;
  const R *__restrict usq = b.usq;
  const R *__restrict uf = b.uf;
  const R *__restrict bomp = b.omp;
  const R *__restrict bbulk = b.bulk;
  const R om_c = k.om_p;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    const R op = LES ? bomp[x] : om_c;
    d0[x] = T(collide_rest<R, FORCE, BULK>(R(s0[x]), drho[x], R(1) + drho[x], usq[x], FORCE ? uf[x] : R(0), op,
                                           BULK ? bbulk[x] : R(0)));
  }
}

// Pass 2, opposite pair (I, I+1), I odd.
template <class T, class R, int I, bool LES, int FORCE, bool BULK>
inline void pass_pair(const T *const *s, T *const *d, int n, const RowBuffers<R> &b, const KernelConsts<R> &k) {
  constexpr int O = kOpposite[I];
  static_assert(O == I + 1, "pairs are (odd, odd + 1)");
  const T *__restrict si = s[I];
  const T *__restrict so = s[O];
  T *__restrict di = d[I];
  T *__restrict dO = d[O];
  const R *__restrict drho = b.drho;
  const R *__restrict ux = b.ux;
  const R *__restrict uy = b.uy;
  const R *__restrict uz = b.uz;
  const R *__restrict usq = b.usq;
  const R *__restrict uf = b.uf;
  const R *__restrict bomp = b.omp;
  const R *__restrict bomm = b.omm;
  const R *__restrict bbulk = b.bulk;
  const R *__restrict bqx = b.qx;
  const R *__restrict bqy = b.qy;
  const R *__restrict bqz = b.qz;
  const R omp_c = k.om_p, omm_c = k.om_m;
#pragma GCC ivdep
  for (int x = 0; x < n; ++x) {
    NodeState<R> st;
    if constexpr (BULK) {
      st.qx = bqx[x];
      st.qy = bqy[x];
      st.qz = bqz[x];
    }
    st.drho = drho[x];
    st.rho = R(1) + drho[x];
    st.ux = ux[x];
    st.uy = uy[x];
    st.uz = uz[x];
    st.usq = usq[x];
    st.uf = FORCE ? uf[x] : R(0);
    R oi, oo;
    collide_pair<I, R, FORCE, BULK>(R(si[x]), R(so[x]), st, LES ? bomp[x] : omp_c, LES ? bomm[x] : omm_c,
                                    BULK ? bbulk[x] : R(0), k, oi, oo);
    di[x] = T(oi);
    dO[x] = T(oo);
  }
}

// The 9 pair loops, after_pair(p) after the p-th (p = 0..8).
template <class T, class R, bool LES, int FORCE, bool BULK, class After, int... P>
inline void pass_all_pairs(const T *const *s, T *const *d, int n, const RowBuffers<R> &b, const KernelConsts<R> &k,
                           After &&after_pair, std::integer_sequence<int, P...>) {
  ((pass_pair<T, R, 2 * P + 1, LES, FORCE, BULK>(s, d, n, b, k), after_pair(P)), ...);
}

template <int I, class T, class R, int FORCE, bool BULK>
__attribute__((always_inline)) inline void state_pair(const R (&g)[kQ], const NodeState<R> &st, R op, R om, R bulk,
                                                      const KernelConsts<R> &k, T *const *d, int x) {
  R a, c;
  collide_pair<I, R, FORCE, BULK>(g[I], g[I + 1], st, op, om, bulk, k, a, c);
  d[I][x] = T(a);
  d[I + 1][x] = T(c);
}

// Pass 2 of the two-pass kernel in one loop over the nodes [x0, n) of a row
// run: loads, the node state and the LES rates from the row buffers of pass
// 1, the collision of the rest population and the 9 pairs, stores. Same
// functions as pass_rest / pass_pair (bitwise identical results).
template <class T, class R, bool LES, int FORCE, bool BULK>
inline void pass_collide(const T *const *s, T *const *dp, int x0, int n, RowBuffers<R> &b, const KernelConsts<R> &k) {
  const T *__restrict s0 = s[0], *__restrict s1 = s[1], *__restrict s2 = s[2], *__restrict s3 = s[3];
  const T *__restrict s4 = s[4], *__restrict s5 = s[5], *__restrict s6 = s[6], *__restrict s7 = s[7];
  const T *__restrict s8 = s[8], *__restrict s9 = s[9], *__restrict s10 = s[10], *__restrict s11 = s[11];
  const T *__restrict s12 = s[12], *__restrict s13 = s[13], *__restrict s14 = s[14];
  const T *__restrict s15 = s[15], *__restrict s16 = s[16], *__restrict s17 = s[17];
  const T *__restrict s18 = s[18];
  T *__restrict d0 = dp[0], *__restrict d1 = dp[1], *__restrict d2 = dp[2], *__restrict d3 = dp[3];
  T *__restrict d4 = dp[4], *__restrict d5 = dp[5], *__restrict d6 = dp[6], *__restrict d7 = dp[7];
  T *__restrict d8 = dp[8], *__restrict d9 = dp[9], *__restrict d10 = dp[10], *__restrict d11 = dp[11];
  T *__restrict d12 = dp[12], *__restrict d13 = dp[13], *__restrict d14 = dp[14];
  T *__restrict d15 = dp[15], *__restrict d16 = dp[16], *__restrict d17 = dp[17];
  T *__restrict d18 = dp[18];
  T *const d[kQ] = {d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12, d13, d14, d15, d16, d17, d18};
  R *__restrict bdr = b.drho;
  R *__restrict bux = b.ux;
  R *__restrict buy = b.uy;
  R *__restrict buz = b.uz;
  R *__restrict busq = b.usq;
  R *__restrict buf = b.uf;
  R *__restrict bomp = b.omp;
  R *__restrict bomm = b.omm;
  R *__restrict bbulk = b.bulk;
  R *__restrict bqx = b.qx;
  R *__restrict bqy = b.qy;
  R *__restrict bqz = b.qz;
#pragma GCC ivdep
  for (int x = x0; x < n; ++x) {
    const R g[kQ] = {R(s0[x]),  R(s1[x]),  R(s2[x]),  R(s3[x]),  R(s4[x]),  R(s5[x]),  R(s6[x]),
                     R(s7[x]),  R(s8[x]),  R(s9[x]),  R(s10[x]), R(s11[x]), R(s12[x]), R(s13[x]),
                     R(s14[x]), R(s15[x]), R(s16[x]), R(s17[x]), R(s18[x])};
    NodeState<R> st;
    if constexpr (BULK) {
      st.qx = bqx[x];
      st.qy = bqy[x];
      st.qz = bqz[x];
    }
    st.drho = bdr[x];
    st.rho = R(1) + bdr[x];  // as node_moments: rho = 1 + drho
    st.ux = bux[x];
    st.uy = buy[x];
    st.uz = buz[x];
    st.usq = busq[x];
    st.uf = FORCE ? buf[x] : R(0);
    const R op = LES ? bomp[x] : k.om_p, om = LES ? bomm[x] : k.om_m;
    const R bulk = BULK ? bbulk[x] : R(0);
    d0[x] = T(collide_rest<R, FORCE, BULK>(g[0], st.drho, st.rho, st.usq, st.uf, op, bulk));
    state_pair<1, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<3, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<5, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<7, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<9, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<11, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<13, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<15, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
    state_pair<17, T, R, FORCE, BULK>(g, st, op, om, bulk, k, d, x);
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

// The wall captures of row (y, z), which the sweep has just finished
// (lbm_lattice.h, WallCapture): a face's first layer (and, for Navier slip,
// its second) is read back from the post slots just written, while those
// rows are in cache; post[i] + cell is node (0, y, z)'s post slot of i after
// the sweep. Same moments (row_velocity) and Navier rule as the walls. With
// fuse_interior the face row's links of nodes 1..nx-2 follow (rows 1..n_b-2):
// the walls' rule (ladd_bounce_row) on the values just captured, written into
// the pull slots of the phase after this sweep, pull(i) = post(i) - offset(i)
// and the bounce-back source post(opp(i)) (lbm_lattice.h). Their slots lie in
// the wall's ghost row (after an even sweep) or in the face nodes' own cells
// (after an odd one) away from the block's x and b ends, which are the only
// cells the halo passes write there, so the halo cannot overwrite them.
template <class T>
void capture_walls(Lattice &lat, T *A, const std::ptrdiff_t *post, int y, int z, const double *force,
                   std::vector<double> &scratch) {
  const int nx = lat.nx();
  for (WallCapture &c : lat.wall_captures()) {
    const int d = c.face / 2, hi = c.face % 2;
    const int n = d == 1 ? lat.ny() : lat.nz();
    const int here = d == 1 ? y : z;
    if (here != (hi ? n - 1 : (c.navier ? 1 : 0))) continue;
    const int l1 = hi ? n - 1 : 0, l2 = hi ? n - 2 : 1;
    const std::size_t k0 = static_cast<std::size_t>(d == 1 ? z : y) * static_cast<std::size_t>(nx);
    scratch.resize(7 * static_cast<std::size_t>(nx));
    double *ux = scratch.data(), *uy = ux + nx, *uz = uy + nx;
    double *r2 = uz + nx, *vx = r2 + nx, *vy = vx + nx, *vz = vy + nx;
    auto base = [&](int layer) {
      return static_cast<std::ptrdiff_t>(d == 1 ? lat.cell(0, layer, z) : lat.cell(0, y, layer));
    };
    double *rho = c.rho.data() + k0;
    row_velocity(A, post, base(l1), nx, force, rho, ux, uy, uz);
    // the fused walls of this face row (see above), after the wall velocity
    const int b_row = d == 1 ? z : y, n_b = d == 1 ? lat.nz() : lat.ny();
    auto fused_walls = [&](const double *uwx, const double *uwt) {
      if (!c.fuse_interior || b_row < 1 || b_row > n_b - 2 || nx < 3) return;
      const int inward = hi ? -1 : 1;
      int dirs[kQ], ndirs = 0;
      std::ptrdiff_t pull[kQ], bb[kQ];
      for (int i = 1; i < kQ; ++i) {
        if ((d == 1 ? kCy[i] : kCz[i]) != inward) continue;
        pull[ndirs] = post[i] - lat.neighbour_offset(i);
        bb[ndirs] = post[kOpposite[i]];
        dirs[ndirs++] = i;
      }
      const std::ptrdiff_t cb = base(l1) + 1;
      const int m = nx - 2;
      const std::uint8_t *t1 = lat.node_type() + cb;
      // the normal component of the wall velocity is 0 (Navier) or the given one (moving)
      double *zero = ux;  // the row's velocities are no longer needed
      const double *u[3];
      if (c.navier) {
        for (int x = 0; x < m; ++x) zero[x] = 0.0;
        u[0] = uwx + 1;
        u[d] = zero;
        u[d == 1 ? 2 : 1] = uwt + 1;
      } else {
        double *w[3] = {ux, uy, uz};
        for (int e = 0; e < 3; ++e) {
          for (int x = 0; x < m; ++x) w[e][x] = c.wall_velocity[e];
          u[e] = w[e];
        }
      }
      ladd_bounce_row(A, dirs, ndirs, pull, bb, cb, m, t1, all_of_type(t1, m, kFluid), rho + 1, u[0], u[1], u[2]);
    };
    if (!c.navier) {
      fused_walls(nullptr, nullptr);
      continue;
    }
    row_velocity(A, post, base(l2), nx, force, r2, vx, vy, vz);
    const double *u1t = d == 1 ? uz : uy, *u2t = d == 1 ? vz : vy;
    double *__restrict wx = c.uw_x.data() + k0;
    double *__restrict wt = c.uw_t.data() + k0;
    // the walls' rule (wall_velocity() in lbm_boundary.cpp): the quadratic
    // fit where node 2 is fluid, the linear one where it is not (a grain or
    // a blocked cell; node 2 is never a ghost, the block has >= 2 layers)
    const std::uint8_t *__restrict t2 = lat.node_type() + base(l2);
    const double b = c.slip_length, magic = c.magic;
    for (int x = 0; x < nx; ++x)
      wx[x] = t2[x] == kFluid ? navier_slip_velocity(ux[x], vx[x], b, magic) : navier_slip_velocity_linear(ux[x], b);
    for (int x = 0; x < nx; ++x)
      wt[x] = t2[x] == kFluid ? navier_slip_velocity(u1t[x], u2t[x], b, magic)
                              : navier_slip_velocity_linear(u1t[x], b);
    fused_walls(wx, wt);
  }
}

// One in-place sweep (lbm_lattice.h, phases): phase 0 reads A[i][x] and
// writes A[opp(i)][x]; phase 1 reads A[opp(i)][x - c_i] and writes
// A[i][x + c_i]. Either way node x reads and writes the same 19 slots and no
// other node touches them, so the sweep order is free and the pass functions
// see ordinary read rows s[i] and write rows d[i] (which alias s[opp(i)]:
// every store of node x depends on all its loads, so no store can overtake a
// load of the same slot).
// Prefetch of the lines [l0, l1) of the next row's 19 streams, the lines
// counted from the one holding the first node; a row of n nodes spans at most
// row_lines(n) of them.
constexpr int kLine = 64;
template <class T>
int row_lines(int n) {
  return (n * static_cast<int>(sizeof(T)) + kLine - 1) / kLine + 1;
}
template <class T>
inline void prefetch_next_row(const T *const *next, int l0, int l1) {
  for (int i = 0; i < kQ; ++i) {
    const char *line = reinterpret_cast<const char *>(
        reinterpret_cast<std::uintptr_t>(next[i]) & ~static_cast<std::uintptr_t>(kLine - 1));
    for (int l = l0; l < l1; ++l) prefetch_read(line + l * kLine);
  }
}

// Pass 2 without body force in spans of 4 lines per stream, each after the
// prefetch of the same span of the next row (periodic 128^3, AVX-512, 1 core,
// kernel MLUPS without -> with, 2 alternated rounds, 2026-12-24: TRT 84 -> 102
// (double), 158 -> 210 (single); TRT + LES 85 -> 93, 159 -> 187). All of the
// next row before pass 2, or spans of 2 lines, gained less.
constexpr int kPrefetchSpanBytes = 4 * kLine;

template <class T, class R, bool LES, int FORCE, bool BGK, bool BULK>
void run_kernel(Lattice &lat, T *A, const KernelConsts<R> &k, const double *force, double rest_removal,
                StepDiagnostics *diag) {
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

  RowBuffers<R> b;
  DiagLanes lanes;
  if (diag) {
    for (int j = 0; j < kChunk; ++j) lanes.dmass[j] = lanes.mx[j] = lanes.my[j] = lanes.mz[j] = lanes.u2max[j] = 0.0;
  }
  const T *s[kQ];
  T *d[kQ];
  const bool capture = !lat.wall_captures().empty();
  std::vector<double> capture_scratch;

  for (int z = 0; z < nz; ++z) {
    for (int y = 0; y < ny; ++y) {
      const std::size_t base = lat.cell(0, y, z);
      const std::uint8_t *t = type + base;
      // the row swept next: (y + 1, z), or the first of the next plane; none after the last
      const std::ptrdiff_t ahead = y + 1 < ny   ? static_cast<std::ptrdiff_t>(lat.stride_y())
                                   : z + 1 < nz ? static_cast<std::ptrdiff_t>(lat.cell(0, 0, z + 1)) -
                                                      static_cast<std::ptrdiff_t>(base)
                                                : 0;
      int x = 0;
      while (x < nx) {
        if (t[x] != kFluid) {
          // skip non-fluid cells (behind walls, inside particles) with a
          // vectorised byte search instead of one test per node
          const void *next = std::memchr(t + x, kFluid, static_cast<std::size_t>(nx - x));
          if (!next) break;
          x = static_cast<int>(static_cast<const std::uint8_t *>(next) - t);
        }
        // A run goes on through particle cells (kSolid) up to the next
        // fluid node: in a bed the pores cut the rows into runs of a few
        // nodes, which the vector loops would do in their scalar tails. The
        // particle cells' collisions are wasted work and their stores land
        // only in slots no fluid node reads before they are rewritten: the
        // cell's own slots (even steps) and its neighbours' slots towards it
        // (odd steps), which for a fluid neighbour are the pull slots the
        // particle links write every step (coupling_core.h; every owned fluid
        // node next to a particle cell has that link). kWall cells (behind box
        // faces or blocked regions, no links) end a run. Single precision
        // only: on the paper flume's bed the kernel went 17.6/14.4/20.8 ->
        // 12.2/10.7/15.2 ms (3 interleaved runs); in double, where the extra
        // cells' traffic costs as much as the tails, 24.5/22.0/24.0 ->
        // 26.0/20.8/25.9 ms.
        constexpr bool kThroughParticles = std::is_same_v<T, float>;
        int e = x + 1;
        const int emax = (nx - x > kChunk) ? x + kChunk : nx;
        if constexpr (kThroughParticles) {
          while (e < emax && (t[e] == kFluid || t[e] == kSolid)) ++e;
          while (t[e - 1] != kFluid) --e;
        } else {
          while (e < emax && t[e] == kFluid) ++e;
        }
        const int n = e - x;
        const std::ptrdiff_t c0 = static_cast<std::ptrdiff_t>(base) + x;
        for (int i = 0; i < kQ; ++i) {
          s[i] = A + (rd[i] + c0);
          d[i] = A + (wr[i] + c0);
        }
        if (rest_removal != 0.0) {
          // the rest population's pull slot is its post slot (rd[0] == wr[0]);
          // the run's row is in cache for the passes below. Particle cells of
          // the run get it too: their collisions are discarded (above).
          T *__restrict r0 = d[0];
          for (int j = 0; j < n; ++j) r0[j] = static_cast<T>(static_cast<double>(r0[j]) - rest_removal);
        }
        // Two passes (file head). The plain kernel as one loop with the node
        // state in registers, which AVX2 builds ran until 2026-12-24, gave
        // 0.62x / 0.61x (double / single) the two passes with the next row
        // prefetched, AVX2 code (x86-64-v3) on the AMD EPYC of family 26
        // (periodic 128^3 TRT, 1 core, 3 interleaved rounds: 62.6 / 118.4
        // against 101.6 / 193.5 MLUPS; 2 ranks 0.63x / 0.69x), and 0.87x /
        // 0.90x with AVX-512 before the prefetch.
        pass_moments<T, R, LES, FORCE, BULK, BGK>(s, n, b, k);
        const T *next[kQ];
        for (int i = 0; i < kQ; ++i) next[i] = s[i] + ahead;
        const int lines = ahead ? row_lines<T>(n) : 0;
        // pass 2 in one loop without body force (periodic 128^3, one core:
        // single LES +25 %, LES + bulk +16 %, double within 5 %), one loop
        // per pair with it (the one loop's register pressure: single
        // TRT + force -28 %, LES + bulk + force equal)
        if constexpr (FORCE == kNoForce) {
          constexpr int span = kPrefetchSpanBytes / static_cast<int>(sizeof(T));
          for (int x0 = 0; x0 < n; x0 += span) {
            const int x1 = n - x0 > span ? x0 + span : n;
            if (lines) prefetch_next_row(next, x0 / span * (span * static_cast<int>(sizeof(T)) / kLine),
                                         x1 == n ? lines : x1 / span * (span * static_cast<int>(sizeof(T)) / kLine));
            pass_collide<T, R, LES, FORCE, BULK>(s, d, x0, x1, b, k);
          }
        } else {
          // the next row's lines, a ninth after each pair loop (flume deck:
          // 240 x 21 x 300, Navier walls, force; AVX-512, 1 core, kernel
          // MLUPS without -> with, 2 alternated rounds, 2026-12-24: TRT +
          // LES + bulk 59 -> 76 (double), 110 -> 140 (single); TRT 78 -> 99,
          // 135 -> 170. Half before the rest population and half after the
          // pairs gained less in double.)
          pass_rest<T, R, LES, FORCE, BULK>(s, d, n, b, k);
          pass_all_pairs<T, R, LES, FORCE, BULK>(
              s, d, n, b, k,
              [&](int p) {
                if (lines) prefetch_next_row(next, p * lines / 9, (p + 1) * lines / 9);
              },
              std::make_integer_sequence<int, 9>{});
        }
        if (diag) {
          double *__restrict lm = lanes.dmass;
          double *__restrict lx = lanes.mx;
          double *__restrict ly = lanes.my;
          double *__restrict lz = lanes.mz;
          double *__restrict lu = lanes.u2max;
          const R *__restrict dr = b.drho;
          const R *__restrict ux = b.ux;
          const R *__restrict uy = b.uy;
          const R *__restrict uz = b.uz;
          const std::uint8_t *__restrict tt = t + x;
          for (int j = 0; j < n; ++j) {
            if (tt[j] != kFluid) continue;  // a particle cell inside the run
            ++lanes.nodes;
            const double r = 1.0 + static_cast<double>(dr[j]);
            const double vx = ux[j], vy = uy[j], vz = uz[j];
            lm[j] += static_cast<double>(dr[j]);
            lx[j] += r * vx;
            ly[j] += r * vy;
            lz[j] += r * vz;
            const double u2 = vx * vx + vy * vy + vz * vz;
            const double m = lu[j];
            lu[j] = u2 > m ? u2 : m;
          }
        }
        x = e;
      }
      if (capture) capture_walls(lat, A, wr, y, z, force, capture_scratch);
    }
  }
  lat.flip_phase();
  lat.set_wall_captures_valid();

  if (diag) {
    double m = 0, px = 0, py = 0, pz = 0, u2 = 0;
    bool bad = false;
    for (int j = 0; j < kChunk; ++j) {
      m += lanes.dmass[j];
      px += lanes.mx[j];
      py += lanes.my[j];
      pz += lanes.mz[j];
      if (!(lanes.u2max[j] <= u2)) u2 = lanes.u2max[j];
      if (std::isnan(lanes.u2max[j])) bad = true;
    }
    diag->mass = static_cast<double>(lanes.nodes) + m;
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

template <class R>
KernelConsts<R> make_consts(const CollisionParams &p) {
  if (!(p.tau > 0.5)) throw std::invalid_argument("lbm::stream_collide: tau must be > 1/2");
  if (p.model == CollisionModel::kTRT && !(p.magic > 0.0))
    throw std::invalid_argument("lbm::stream_collide: TRT magic parameter must be > 0");
  if (p.bulk_tau != 0.0 && !(p.bulk_tau > 0.5))
    throw std::invalid_argument("lbm::stream_collide: bulk_tau must be 0 (off) or > 1/2");
  KernelConsts<R> k;
  const double om_p = 1.0 / p.tau;
  k.tau0 = R(p.tau);
  k.lambda = R(p.magic);
  k.om_p = R(om_p);
  k.om_m = R((p.model == CollisionModel::kBGK) ? om_p : trt_omega_minus(p.tau, p.magic));
  k.les_c = R(18.0 * p.smagorinsky_cs * p.smagorinsky_cs);
  k.om_b = R(p.bulk_tau > 0.0 ? 1.0 / p.bulk_tau : 0.0);
  // the (omega_b, om_q) pair with the TRT pair's magic (pass_moments)
  if (p.bulk_tau > 0.5) k.om_q = R(trt_omega_minus(p.bulk_tau, p.magic));
  for (int d = 0; d < 3; ++d) k.force[d] = R(p.force[d]);
  for (int i = 0; i < kQ; ++i) k.cF[i] = R(kCx[i] * p.force[0] + kCy[i] * p.force[1] + kCz[i] * p.force[2]);
  return k;
}

// Storage double -> arithmetic double; storage float -> arithmetic float.
template <bool LES, int FORCE, bool BGK, bool BULK>
void run_kernel_any(Lattice &lat, const CollisionParams &p, StepDiagnostics *diag) {
  lat.with_data([&](auto *A) {
    using T = std::remove_pointer_t<decltype(A)>;
    using R = T;
    run_kernel<T, R, LES, FORCE, BGK, BULK>(lat, A, make_consts<R>(p), p.force, p.rest_removal, diag);
  });
}

using KernelFn = void (*)(Lattice &, const CollisionParams &, StepDiagnostics *);

void dispatch(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag, bool les) {
  const bool force = params.force[0] != 0.0 || params.force[1] != 0.0 || params.force[2] != 0.0;
  const bool bgk = params.model == CollisionModel::kBGK;
  const bool bulk = params.bulk_tau > 0.0;
  // The variant with exactly the terms the scene has, picked once per sweep.
  static const KernelFn table[2][3][2][2] = {
      {{{run_kernel_any<false, 0, false, false>, run_kernel_any<false, 0, false, true>},
        {run_kernel_any<false, 0, true, false>, run_kernel_any<false, 0, true, true>}},
       {{run_kernel_any<false, 1, false, false>, run_kernel_any<false, 1, false, true>},
        {run_kernel_any<false, 1, true, false>, run_kernel_any<false, 1, true, true>}},
       {{run_kernel_any<false, 2, false, false>, run_kernel_any<false, 2, false, true>},
        {run_kernel_any<false, 2, true, false>, run_kernel_any<false, 2, true, true>}}},
      {{{run_kernel_any<true, 0, false, false>, run_kernel_any<true, 0, false, true>},
        {run_kernel_any<true, 0, true, false>, run_kernel_any<true, 0, true, true>}},
       {{run_kernel_any<true, 1, false, false>, run_kernel_any<true, 1, false, true>},
        {run_kernel_any<true, 1, true, false>, run_kernel_any<true, 1, true, true>}},
       {{run_kernel_any<true, 2, false, false>, run_kernel_any<true, 2, false, true>},
        {run_kernel_any<true, 2, true, false>, run_kernel_any<true, 2, true, true>}}},
  };
  // BGK only changes the LES path (omega- per node); with LES off BGK is TRT
  // with omega- = omega+, same instantiation.
  const int fi = !force ? kNoForce : (params.force[1] == 0.0 && params.force[2] == 0.0 ? kForceX : kForceGeneral);
  table[les ? 1 : 0][fi][(les && bgk) ? 1 : 0][bulk ? 1 : 0](lattice, params, diag);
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
