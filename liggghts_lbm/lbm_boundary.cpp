// Box-face boundary conditions, serial periodic copy and wall-ghost marking.
// See lbm_boundary.h and docs/lbm_core.md ("Boundaries").
//
// Every boundary link is handled per link: a fluid node x in the layer next to
// a wall face reads f_i(x) from its pull slot (lbm_lattice.h); if x - c_i lies
// beyond one or more global wall faces (the set D of crossed faces: one face
// for ordinary links, two for links through an edge, three through a corner)
// the link is a boundary link and its value is written into that pull slot.
// One rule per wall type (wall_velocity(), ladd_term(), the specular copy):
//   * every face in D free-slip  -> specular reflection in all crossed
//     dimensions: f_i(x) = f*_j(x_s), c_j = c_i with the crossed components
//     negated, x_s = x - c_i with the crossed components reset to x (the
//     half-way mirror image); falls back to bounce-back if x_s is not fluid;
//   * otherwise (some bounce-type face in D) -> bounce-back plus the Ladd
//     (1994) moving-wall term of every moving / Navier face g in D:
//       f_i(x) = f*_opp(i)(x) + sum_g 2 w_i rho (c_i . u_w,g) / cs^2
//     u_w,g = 0 (kNoSlip), the given velocity (kMoving) or the Navier slip
//     velocity of face g at x (kNavierSlip, see navier_slip_velocity()).
//     Summing over g at edge links keeps, for each face, the sum of its
//     moving-wall terms over the node's links zero, so mass is conserved
//     exactly also where a moving lid meets another moving / Navier wall.
// Each link is written once, by the lowest-index face of D. All writes go to
// pull slots of boundary links (no fluid node streams into them), all reads
// are post values of fluid cells (owned, or ghosts filled by the halo /
// periodic copy), so the result does not depend on the order of the faces.
// The interior of each face (links crossing that face only) runs row-wise on
// the typed array (face_interior), bit for bit the per-link values; on moving
// and Navier y and z faces it takes node 1's density and the wall velocity
// from the kernel's capture of the last sweep when that is valid
// (lbm_lattice.h, WallCapture), the same values.
#include "lbm_boundary.h"

#include <algorithm>

#include "lbm_prefetch.h"

namespace lbm {
namespace {

inline int cvec(int i, int d) { return d == 0 ? kCx[i] : (d == 1 ? kCy[i] : kCz[i]); }

inline bool is_bounce_type(FaceType t) {
  return t == FaceType::kNoSlip || t == FaceType::kMoving || t == FaceType::kNavierSlip;
}

// Direction with the components of c_i in the dimensions flagged in dim_mask negated.
int mirror_direction(int i, int dim_mask) {
  int c[3] = {kCx[i], kCy[i], kCz[i]};
  for (int d = 0; d < 3; ++d)
    if (dim_mask & (1 << d)) c[d] = -c[d];
  for (int j = 0; j < kQ; ++j)
    if (kCx[j] == c[0] && kCy[j] == c[1] && kCz[j] == c[2]) return j;
  return -1;  // unreachable for D3Q19
}

// ---- one rule per wall type ------------------------------------------------
// Wall velocity u_w of face h seen by the fluid node at x (cell c), for the
// Ladd moving-wall term: kNoSlip 0, kMoving the given velocity, kNavierSlip
// the slip velocity of the quadratic through the first two fluid nodes along
// the normal (navier_slip_velocity()). u1: velocity at x.
struct NodeVelocity {
  double rho, u[3];
};

// node2(u2) gives the velocity of the second fluid node along the normal of
// face h and returns false when there is none (then the linear fit).
template <class Node2>
void wall_velocity(const FaceBoundary &fb, int h, const NodeVelocity &node1, Node2 &&node2, double uw[3]) {
  switch (fb.type) {
    case FaceType::kMoving:
      for (int e = 0; e < 3; ++e) uw[e] = fb.wall_velocity[e];
      return;
    case FaceType::kNavierSlip: {
      const int dg = h / 2;
      double u2[3] = {0, 0, 0};
      const bool quad = node2(u2);
      for (int e = 0; e < 3; ++e)
        uw[e] = e == dg ? 0.0
                        : (quad ? navier_slip_velocity(node1.u[e], u2[e], fb.slip_length, fb.bounce_back_magic)
                                : navier_slip_velocity_linear(node1.u[e], fb.slip_length));
      return;
    }
    default:
      uw[0] = uw[1] = uw[2] = 0.0;
      return;
  }
}

// Second node of the Navier fit for the node at x next to face h: cell c2 =
// x + n (n the inward normal). It may be owned (kFluid) or, on a block one
// node thick along the normal, the halo copy of the neighbour rank's node
// (kGhost): the fit must not depend on the decomposition. A ghost's post
// values need the full halo (HaloMode::kAll, which FluidSolver picks for such
// blocks; Lattice::moments reads the ghost-post store in phase 0). Ghost node
// 2 is never a boundary slot (it lies beyond an internal face only).
inline std::size_t navier_second_cell(const Lattice &lat, int h, const int x[3]) {
  int x2[3] = {x[0], x[1], x[2]};
  x2[h / 2] += (h % 2) ? -1 : 1;
  return lat.cell(x2[0], x2[1], x2[2]);
}

inline bool has_wall_velocity(FaceType t) { return t == FaceType::kMoving || t == FaceType::kNavierSlip; }

// Interior of a wall face (nodes whose links cross face f only), row-wise on
// the typed array: bounce-back (kNoSlip), specular reflection (kFreeSlip:
// f_i(x) = f*_j(x_s), x_s = x - c_i with the normal component reset; bounce-
// back if x_s is neither fluid nor a ghost), bounce-back plus the Ladd term
// (kMoving, kNavierSlip). The same values, bit for bit, as the per-link code
// of apply_face_boundaries(), which then skips these nodes. Equal weights of
// i, opp(i) and j: stored (shifted) values are copied as they are.
template <class T>
void face_interior(Lattice &lat, T *A, const FaceBoundary &fb, int f, int layer, const int *dirs, int ndirs,
                   const int in_lo[3], const int in_hi[3], const int (*mirror)[8], const double *force,
                   const WallCapture *capture) {
  const int d = f / 2;
  const std::uint8_t *type = lat.node_type();
  int lo[3], hi[3];
  for (int e = 0; e < 3; ++e) {
    lo[e] = e == d ? layer : in_lo[e];
    hi[e] = e == d ? layer : in_hi[e];
  }
  if (lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2]) return;
  const std::ptrdiff_t stride[3] = {1, static_cast<std::ptrdiff_t>(lat.stride_y()),
                                    static_cast<std::ptrdiff_t>(lat.stride_z())};
  const std::ptrdiff_t ref = static_cast<std::ptrdiff_t>(lat.cell(0, 0, 0));  // offsets relative to an owned cell
  std::ptrdiff_t pull[kQ], bb[kQ], spec[kQ], ds[kQ], post[kQ];
  for (int i = 0; i < kQ; ++i) post[i] = static_cast<std::ptrdiff_t>(lat.post_index(i, ref)) - ref;
  for (int k = 0; k < ndirs; ++k) {
    const int i = dirs[k];
    pull[k] = static_cast<std::ptrdiff_t>(lat.pull_index(i, ref)) - ref;
    bb[k] = post[kOpposite[i]];
    ds[k] = -lat.neighbour_offset(i) + cvec(i, d) * stride[d];
    spec[k] = post[mirror[i][1 << d]] + ds[k];
  }
  const int w = hi[0] - lo[0] + 1;
  const FaceType ft = fb.type;
  // The rows of a y face are a z plane apart: the hardware prefetchers see
  // each as a new stream. The next row's lines of every direction's source
  // and target are fetched while this row is worked on (flume deck, AVX-512,
  // 1 core, 3 alternated rounds, 2026-12-24: the walls' time -21 % in single,
  // -3..-6 % in double).
  const int row_lines = (w * static_cast<int>(sizeof(T)) + 63) / 64 + 1;
  auto prefetch_row = [&](std::ptrdiff_t cn) {
    for (int k = 0; k < ndirs; ++k) {
      const char *to = reinterpret_cast<const char *>(A + (pull[k] + cn));
      const char *from = reinterpret_cast<const char *>(A + (bb[k] + cn));
      for (int l = 0; l < row_lines; ++l) {
        prefetch_write(to + 64 * l);
        prefetch_read(from + 64 * l);
      }
    }
  };
  // rows whose interior the kernel has written (WallCapture::fuse_interior):
  // only their two ends are left, so only those are prefetched
  const bool bounce_rows = ft == FaceType::kMoving || ft == FaceType::kNavierSlip;
  auto row_fused = [&](int y, int z) {
    if (!bounce_rows || !capture || !capture->fuse_interior) return false;
    const int row = d == 1 ? z : y, rows = d == 1 ? lat.nz() : lat.ny();
    return row >= 1 && row <= rows - 2 && capture->row_valid(row);
  };
  auto prefetch_ends = [&](std::ptrdiff_t cn) {
    for (int k = 0; k < ndirs; ++k)
      for (const int xe : {0, lat.nx() - 1}) {
        if (xe < lo[0] || xe > hi[0]) continue;
        prefetch_write(A + (pull[k] + cn + (xe - lo[0])));
        prefetch_read(A + (bb[k] + cn + (xe - lo[0])));
      }
  };
  // a fused row's ends are a few misses of work: theirs are fetched
  // kEndsAhead rows ahead (the rows of a y face are z planes apart, those of
  // a z face y rows apart), a whole row's lines one row ahead
  constexpr int kEndsAhead = 4;
  auto prefetch_next = [&](int y, int z) {
    if (!row_fused(y, z)) prefetch_row(static_cast<std::ptrdiff_t>(lat.cell(lo[0], y, z)));
    const int ya = d == 2 ? y + kEndsAhead - 1 : y, za = d == 1 ? z + kEndsAhead - 1 : z;
    if (d > 0 && ya <= hi[1] && za <= hi[2] && row_fused(ya, za))
      prefetch_ends(static_cast<std::ptrdiff_t>(lat.cell(lo[0], ya, za)));
  };
  for (int z = lo[2]; z <= hi[2]; ++z)
    for (int y = lo[1]; y <= hi[1]; ++y) {
      const std::ptrdiff_t c0 = static_cast<std::ptrdiff_t>(lat.cell(lo[0], y, z));
      if (y < hi[1])
        prefetch_next(y + 1, z);
      else if (z < hi[2])
        prefetch_next(lo[1], z + 1);
      // restrict: the rows of different directions never overlap, and
      // without it every store could alias the node types (char aliasing)
      const std::uint8_t *__restrict t = type + c0;
      if (ft == FaceType::kNoSlip) {
        for (int k = 0; k < ndirs; ++k) {
          T *__restrict to = A + (pull[k] + c0);
          const T *__restrict from = A + (bb[k] + c0);
          for (int x = 0; x < w; ++x)
            if (t[x] == kFluid) to[x] = from[x];
        }
      } else if (ft == FaceType::kFreeSlip) {
        for (int k = 0; k < ndirs; ++k) {
          T *__restrict to = A + (pull[k] + c0);
          const T *__restrict from_bb = A + (bb[k] + c0);
          const T *__restrict from_sp = A + (spec[k] + c0);
          const std::uint8_t *__restrict ts = type + (c0 + ds[k]);
          for (int x = 0; x < w; ++x)
            if (t[x] == kFluid) to[x] = (ts[x] == kFluid || ts[x] == kGhost) ? from_sp[x] : from_bb[x];
        }
      } else {
        // moving / Navier: row-wise in chunks, direction by direction (unit
        // stride), the same arithmetic per node as Lattice::moments() and the
        // per-link code
        const std::ptrdiff_t to2 = (f % 2 ? -1 : 1) * stride[d];  // node 2 along the inward normal
        const bool navier = ft == FaceType::kNavierSlip;
        constexpr int kRow = 256;
        double r1[kRow], j1[3][kRow], r2[kRow], j2[3][kRow], uw[3][kRow];
        for (int x0 = 0; x0 < w; x0 += kRow) {
          const int m = std::min(kRow, w - x0);
          const std::ptrdiff_t cb = c0 + x0;
          // the common case, a row of fluid nodes: one vectorised loop
          const bool all_fluid = all_of_type(t + x0, m, kFluid);
          const double *rho1 = r1;
          const double *uwr[3] = {uw[0], uw[1], uw[2]};
          const bool fused = row_fused(y, z);
          if (capture && capture->row_valid(d == 1 ? z : y)) {
            // the kernel's capture of the last sweep (lbm_lattice.h, WallCapture):
            // the values below, without re-reading the two layers
            const std::size_t k0 = static_cast<std::size_t>(d == 1 ? z : y) * static_cast<std::size_t>(lat.nx()) +
                                   static_cast<std::size_t>(lo[0] + x0);
            rho1 = capture->rho.data() + k0;
            if (navier) {
              for (int x = 0; x < m; ++x) uw[d][x] = 0.0;
              uwr[0] = capture->uw_x.data() + k0;
              uwr[d == 1 ? 2 : 1] = capture->uw_t.data() + k0;
            } else {
              for (int e = 0; e < 3; ++e)
                for (int x = 0; x < m; ++x) uw[e][x] = fb.wall_velocity[e];
            }
          } else {
            // without a capture: the moments of both layers, the quadratic fit
            // for the whole row where all second nodes are fluid too
            const bool plain = navier && all_fluid && all_of_type(type + (cb + to2), m, kFluid);
            auto row_moments = [&](std::ptrdiff_t base, double *r, double (*j)[kRow]) {
              row_velocity(A, post, base, m, force, r, j[0], j[1], j[2]);
            };
            row_moments(cb, r1, j1);
            if (navier) row_moments(cb + to2, r2, j2);
            if (plain) {
              const double b = fb.slip_length, magic = fb.bounce_back_magic;
              for (int e = 0; e < 3; ++e) {
                if (e == d) {
                  for (int x = 0; x < m; ++x) uw[e][x] = 0.0;
                  continue;
                }
                const double *__restrict u1 = j1[e];
                const double *__restrict u2 = j2[e];
                double *__restrict v = uw[e];
                for (int x = 0; x < m; ++x) v[x] = navier_slip_velocity(u1[x], u2[x], b, magic);
              }
            }
            for (int x = 0; x < m && !plain; ++x) {
              const std::ptrdiff_t c = cb + x;
              if (t[x0 + x] != kFluid) continue;
              NodeVelocity n1{r1[x], {j1[0][x], j1[1][x], j1[2][x]}};
              double v[3];
              wall_velocity(fb, f, n1,
                            [&](double u2[3]) {
                              const std::uint8_t t2 = type[c + to2];
                              double rr;
                              if (t2 == kFluid) {
                                for (int e = 0; e < 3; ++e) u2[e] = j2[e][x];
                              } else if (t2 == kGhost) {
                                lat.moments(static_cast<std::size_t>(c + to2), force, rr, u2);
                              }
                              return t2 == kFluid || t2 == kGhost;
                            },
                            v);
              for (int e = 0; e < 3; ++e) uw[e][x] = v[e];
            }
          }
          if (!fused) {
            ladd_bounce_row(A, dirs, ndirs, pull, bb, cb, m, t + x0, all_fluid, rho1, uwr[0], uwr[1], uwr[2]);
            continue;
          }
          // the kernel wrote the links of nodes 1..nx-2 (fused walls): the
          // row's ends only
          const int ends[2] = {0, lat.nx() - 1};
          for (int e = 0; e < (ends[1] > 0 ? 2 : 1); ++e) {
            const int x = ends[e] - (lo[0] + x0);
            if (x < 0 || x >= m) continue;
            ladd_bounce_row(A, dirs, ndirs, pull, bb, cb + x, 1, t + x0 + x, t[x0 + x] == kFluid, rho1 + x,
                            uwr[0] + x, uwr[1] + x, uwr[2] + x);
          }
        }
      }
    }
}

}  // namespace

void apply_face_boundaries(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6],
                           const double body_force[3]) {
  const int n[3] = {lattice.nx(), lattice.ny(), lattice.nz()};
  bool wall[6];
  bool any = false;
  for (int f = 0; f < 6; ++f) {
    wall[f] = is_global_face[f] && faces.face[f].type != FaceType::kPeriodic;
    any = any || wall[f];
  }
  if (!any) return;
  // The kernel's captures of this face's first layers (lbm_lattice.h), looked
  // up before any write: the per-link code below writes raw slots.
  const WallCapture *captures[6];
  for (int f = 0; f < 6; ++f) {
    captures[f] = wall[f] ? lattice.wall_capture(f) : nullptr;
    // a capture holds the rule's parameters of its set-up: they must be the face's
    if (captures[f] && (captures[f]->navier != (faces.face[f].type == FaceType::kNavierSlip) ||
                        (captures[f]->navier && (captures[f]->slip_length != faces.face[f].slip_length ||
                                                 captures[f]->magic != faces.face[f].bounce_back_magic)) ||
                        (!captures[f]->navier && !std::equal(faces.face[f].wall_velocity,
                                                             faces.face[f].wall_velocity + 3,
                                                             captures[f]->wall_velocity))))
      captures[f] = nullptr;
  }
  // Precomputed mirror directions for every (direction, crossed-dimension mask).
  int mirror[kQ][8];
  for (int i = 0; i < kQ; ++i)
    for (int m = 0; m < 8; ++m) mirror[i][m] = mirror_direction(i, m);

  for (int f = 0; f < 6; ++f) {
    if (!wall[f]) continue;
    const int d = f / 2;
    const int hi = f % 2;
    const int layer = hi ? n[d] - 1 : 0;
    const int inward = hi ? -1 : 1;  // c_i[d] of the links entering the fluid through face f
    // tangential axes, the inner loop along the lower one (x when it is
    // tangential): consecutive nodes are then adjacent in memory in all 19
    // arrays. Nodes are independent, so the order changes no value.
    const int t1 = std::min((d + 1) % 3, (d + 2) % 3), t2 = std::max((d + 1) % 3, (d + 2) % 3);
    int dirs[kQ], ndirs = 0;
    for (int i = 1; i < kQ; ++i)
      if (cvec(i, d) == inward) dirs[ndirs++] = i;

    // Interior of the face: nodes whose links cross no wall face but f (the
    // tangential neighbours stay inside the block or beyond periodic / halo
    // faces): row-wise on the typed array (face_interior); the per-link code
    // below does the rest (edges and corners, where links cross several faces).
    int in_lo[3], in_hi[3];
    for (int e = 0; e < 3; ++e) {
      in_lo[e] = wall[2 * e] ? 1 : 0;
      in_hi[e] = wall[2 * e + 1] ? n[e] - 2 : n[e] - 1;
    }
    lattice.with_data([&](auto *A) {
      face_interior(lattice, A, faces.face[f], f, layer, dirs, ndirs, in_lo, in_hi, mirror, body_force,
                    captures[f]);
    });

    int x[3];
    x[d] = layer;
    for (int b = 0; b < n[t2]; ++b) {
      x[t2] = b;
      const bool b_in = b >= in_lo[t2] && b <= in_hi[t2];
      for (int a = 0; a < n[t1]; ++a) {
        x[t1] = a;
        if (b_in && a >= in_lo[t1] && a <= in_hi[t1]) continue;  // done by face_interior
        const std::size_t c = lattice.cell(x[0], x[1], x[2]);
        if (lattice.node_type(c) != kFluid) continue;
        bool have_node = false;
        NodeVelocity node1{1.0, {0, 0, 0}};
        bool have_uw[6] = {false, false, false, false, false, false};
        double uw_face[6][3];
        for (int k = 0; k < ndirs; ++k) {
          const int i = dirs[k];
          const int xu[3] = {x[0] - kCx[i], x[1] - kCy[i], x[2] - kCz[i]};
          int face_mask = 0, dim_mask = 0;
          for (int e = 0; e < 3; ++e) {
            if (xu[e] < 0 && wall[2 * e]) {
              face_mask |= 1 << (2 * e);
              dim_mask |= 1 << e;
            } else if (xu[e] >= n[e] && wall[2 * e + 1]) {
              face_mask |= 1 << (2 * e + 1);
              dim_mask |= 1 << e;
            }
          }
          // The lowest-index crossed face owns the link.
          if ((face_mask & -face_mask) != (1 << f)) continue;
          bool bounce = false;  // some bounce-type face crossed
          for (int h = 0; h < 6; ++h)
            if ((face_mask & (1 << h)) && is_bounce_type(faces.face[h].type)) bounce = true;
          if (!bounce) {
            // Specular reflection (all crossed faces free-slip). The post slot
            // of j at a ghost x_s in phase 0 lies in the wall ghost row behind
            // x, which the halo keeps (lbm_halo.h).
            const int j = mirror[i][dim_mask];
            int xs[3];
            for (int e = 0; e < 3; ++e) xs[e] = (dim_mask & (1 << e)) ? x[e] : xu[e];
            const std::size_t cs = lattice.cell(xs[0], xs[1], xs[2]);
            const std::uint8_t ts = lattice.node_type(cs);
            lattice.copy_raw(lattice.pull_index(i, c),
                             (ts == kFluid || ts == kGhost) ? lattice.post_index(j, cs)
                                                            : lattice.post_index(kOpposite[i], c));
            continue;
          }
          // Bounce-back plus the Ladd term of every moving / Navier face the
          // link crosses (one face for ordinary links; at an edge the sum
          // keeps sum_i 2 w_i rho c_i.u_w = 0 per face, i.e. mass exact).
          double value = 0.0;
          for (int h = 0; h < 6; ++h) {
            if (!(face_mask & (1 << h)) || !has_wall_velocity(faces.face[h].type)) continue;
            if (!have_node) {
              lattice.moments(c, body_force, node1.rho, node1.u);
              have_node = true;
            }
            if (!have_uw[h]) {
              have_uw[h] = true;
              wall_velocity(faces.face[h], h, node1,
                            [&](double u2[3]) {
                              const std::size_t c2 = navier_second_cell(lattice, h, x);
                              const std::uint8_t t2 = lattice.node_type(c2);
                              double r2;
                              if (t2 == kFluid || t2 == kGhost) lattice.moments(c2, body_force, r2, u2);
                              return t2 == kFluid || t2 == kGhost;
                            },
                            uw_face[h]);
            }
            value += ladd_term(i, node1.rho, uw_face[h]);
          }
          // equal weights of i and opp(i): the shift cancels
          lattice.set_raw(lattice.pull_index(i, c), lattice.raw(lattice.post_index(kOpposite[i], c)) + value);
        }
      }
    }
  }
}

void add_wall_captures(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6]) {
  for (int f = 2; f < 6; ++f) {
    const FaceBoundary &fb = faces.face[f];
    const bool navier = fb.type == FaceType::kNavierSlip;
    if (!is_global_face[f] || !(navier || fb.type == FaceType::kMoving)) continue;
    if ((f / 2 == 1 ? lattice.ny() : lattice.nz()) < (navier ? 2 : 1)) continue;
    WallCapture c;
    c.face = f;
    c.navier = navier;
    c.slip_length = fb.slip_length;
    c.magic = fb.bounce_back_magic;
    for (int e = 0; e < 3; ++e) c.wall_velocity[e] = fb.wall_velocity[e];
    lattice.add_wall_capture(c);
  }
}

void add_face_forces(const Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6], int axis,
                     double *rows) {
  const int n[3] = {lattice.nx(), lattice.ny(), lattice.nz()};
  bool wall[6];
  for (int f = 0; f < 6; ++f) wall[f] = is_global_face[f] && faces.face[f].type != FaceType::kPeriodic;
  const int off = lattice.offset(axis);
  for (int f = 0; f < 6; ++f) {
    if (!wall[f]) continue;
    const int d = f / 2, hi = f % 2;
    const int inward = hi ? -1 : 1;
    int dirs[kQ], ndirs = 0;
    for (int i = 1; i < kQ; ++i)
      if (cvec(i, d) == inward) dirs[ndirs++] = i;
    const int t1 = std::min((d + 1) % 3, (d + 2) % 3), t2 = std::max((d + 1) % 3, (d + 2) % 3);
    int x[3];
    x[d] = hi ? n[d] - 1 : 0;
    for (int b = 0; b < n[t2]; ++b) {
      x[t2] = b;
      for (int a = 0; a < n[t1]; ++a) {
        x[t1] = a;
        const std::size_t c = lattice.cell(x[0], x[1], x[2]);
        if (lattice.node_type(c) != kFluid) continue;
        double F[3] = {0.0, 0.0, 0.0};
        for (int k = 0; k < ndirs; ++k) {
          const int i = dirs[k];
          int face_mask = 0;
          for (int e = 0; e < 3; ++e) {
            const int xu = x[e] - cvec(i, e);
            if (xu < 0 && wall[2 * e]) face_mask |= 1 << (2 * e);
            if (xu >= n[e] && wall[2 * e + 1]) face_mask |= 1 << (2 * e + 1);
          }
          if ((face_mask & -face_mask) != (1 << f)) continue;  // owned by a lower face
          const double sum = lattice.post(kOpposite[i], c) + lattice.pull(i, c);
          F[0] -= kCx[i] * sum;
          F[1] -= kCy[i] * sum;
          F[2] -= kCz[i] * sum;
        }
        double *r = rows + 3 * static_cast<std::size_t>(off + x[axis]);
        for (int e = 0; e < 3; ++e) r[e] += F[e];
      }
    }
  }
}

namespace {

// Along dimension d: ranges of the layer at index `layer`, the other
// dimensions spanning [lo, hi] as given.
void layer_box(const int n[3], int d, int layer, bool pad_lower_dims, bool pad_higher_dims, int lo[3], int hi[3]) {
  for (int e = 0; e < 3; ++e) {
    const bool pad = e < d ? pad_lower_dims : pad_higher_dims;
    lo[e] = e == d ? layer : (pad ? -1 : 0);
    hi[e] = e == d ? layer : (pad ? n[e] : n[e] - 1);
  }
}

template <class Fn>
void for_box(const int lo[3], const int hi[3], Fn &&fn) {
  for (int z = lo[2]; z <= hi[2]; ++z)
    for (int y = lo[1]; y <= hi[1]; ++y)
      for (int x = lo[0]; x <= hi[0]; ++x) fn(x, y, z);
}

}  // namespace

namespace {

// Forward over the periodic dimensions (x, then y, then z), the layers
// spanning the ghost cells of the dimensions already done, so edges and
// corners are reached by composition: fn(ghost cell, image cell).
template <class Fn>
void for_each_forward_image(const Lattice &lattice, const bool periodic[3], Fn &&fn) {
  const int n[3] = {lattice.nx(), lattice.ny(), lattice.nz()};
  for (int d = 0; d < 3; ++d) {
    if (!periodic[d]) continue;
    for (int side = 0; side < 2; ++side) {
      int lo[3], hi[3];
      layer_box(n, d, side ? n[d] : -1, true, false, lo, hi);
      const int shift = side ? -n[d] : n[d];
      for_box(lo, hi, [&](int x, int y, int z) {
        int im[3] = {x, y, z};
        im[d] += shift;
        fn(lattice.cell(x, y, z), lattice.cell(im[0], im[1], im[2]));
      });
    }
  }
}

}  // namespace

void copy_periodic_ghosts(Lattice &lattice, const bool periodic[3], bool ghost_posts) {
  const int n[3] = {lattice.nx(), lattice.ny(), lattice.nz()};
  const int *cv[3] = {kCx, kCy, kCz};
  const std::size_t N = lattice.cell_count();
  if (lattice.phase() == 1) {
    // Post values are local (A[opp j][x]): copy all 19 slots of every image cell.
    for_each_forward_image(lattice, periodic, [&](std::size_t g, std::size_t o) {
      for (int i = 0; i < kQ; ++i) lattice.copy_raw(static_cast<std::size_t>(i) * N + g, static_cast<std::size_t>(i) * N + o);
    });
    return;
  }
  // Phase 0: what the odd sweep streamed out of the block into a ghost cell g
  // (slots A[k][g] with c_k pointing out through face d) belongs to the image
  // of g: copy it there. Reverse dimension order (z, y, x) and padded ranges,
  // so a value that left through an edge or corner hops on to its owner.
  for (int d = 2; d >= 0; --d) {
    if (!periodic[d]) continue;
    for (int side = 0; side < 2; ++side) {
      int lo[3], hi[3];
      layer_box(n, d, side ? n[d] : -1, true, true, lo, hi);
      const int shift = side ? -n[d] : n[d];
      const int out = side ? 1 : -1;
      for_box(lo, hi, [&](int x, int y, int z) {
        int im[3] = {x, y, z};
        im[d] += shift;
        const std::size_t g = lattice.cell(x, y, z), o = lattice.cell(im[0], im[1], im[2]);
        for (int k = 0; k < kQ; ++k)
          if (cv[d][k] == out) lattice.copy_raw(static_cast<std::size_t>(k) * N + o, static_cast<std::size_t>(k) * N + g);
      });
    }
  }
  if (!ghost_posts) return;
  // and the 19 post values of every ghost cell into the ghost-post store
  for_each_forward_image(lattice, periodic, [&](std::size_t g, std::size_t o) {
    double *to = lattice.ghost_post_slot(g);
    if (lattice.in_ghost_layer(o)) {
      const double *from = lattice.ghost_post_slot(o);
      for (int j = 0; j < kQ; ++j) to[j] = from[j];
    } else {
      for (int j = 0; j < kQ; ++j) to[j] = lattice.post(j, o);
    }
  });
  lattice.set_ghost_posts_valid(true);
}

void mark_wall_ghosts(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6]) {
  const int n[3] = {lattice.nx(), lattice.ny(), lattice.nz()};
  for (int f = 0; f < 6; ++f) {
    if (!is_global_face[f] || faces.face[f].type == FaceType::kPeriodic) continue;
    const int d = f / 2;
    // inner loop along the lower tangential axis (memory order, see above)
    const int t1 = std::min((d + 1) % 3, (d + 2) % 3), t2 = std::max((d + 1) % 3, (d + 2) % 3);
    int x[3];
    x[d] = (f % 2) ? n[d] : -1;
    for (int b = -1; b <= n[t2]; ++b) {
      x[t2] = b;
      for (int a = -1; a <= n[t1]; ++a) {
        x[t1] = a;
        lattice.node_type(lattice.cell(x[0], x[1], x[2])) = kWall;
      }
    }
  }
}

}  // namespace lbm
