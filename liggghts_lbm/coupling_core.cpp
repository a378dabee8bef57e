// Resolved particle coupling: flagging, refill, Bouzidi links, momentum
// exchange. See coupling_core.h for the algorithm and docs/coupling.md for the
// derivations.
#include "coupling_core.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <type_traits>
#include <utility>

#include "lbm_d3q19.h"
#include "lbm_prefetch.h"

#if defined(__AVX__)
#include <immintrin.h>
#endif

namespace lbm {
namespace coupling {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

inline bool owned(const int n[3], int x, int y, int z) {
  return x >= 0 && y >= 0 && z >= 0 && x < n[0] && y < n[1] && z < n[2];
}

// First entry of the segment p + t d (t in [0,1]) into the union of n
// spheres in SoA form: per sphere the same formula as ray_sphere_entry (0 if p
// is inside, +inf if the segment does not enter within [0,1]), then the
// minimum. Returns it (+inf: no sphere entered) and in *which the index of the
// first sphere attaining it (-1: none). n must be a multiple of kEntryLanes
// (the caller pads with spheres that are never entered); ct is scratch (n).
#if defined(__AVX__)
// Explicit vectors: GCC does not if-convert (hence vectorise) the scalar form
// below without -fno-trapping-math, and the scalar form's branches are
// unpredictable. Four lanes: a solid cell has ~5 candidate spheres.
constexpr int kEntryLanes = 4;
double first_entry(int n, const double *__restrict cx, const double *__restrict cy, const double *__restrict cz,
                   const double *__restrict r2, const double p[3], const double d[3], double *__restrict ct,
                   int *which) {
  const __m256d p0 = _mm256_set1_pd(p[0]), p1 = _mm256_set1_pd(p[1]), p2 = _mm256_set1_pd(p[2]);
  const __m256d d0 = _mm256_set1_pd(d[0]), d1 = _mm256_set1_pd(d[1]), d2 = _mm256_set1_pd(d[2]);
  const __m256d a2 = _mm256_set1_pd(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), inf = _mm256_set1_pd(INFINITY);
  __m256d tmin = inf;
  for (int m = 0; m < n; m += kEntryLanes) {
    const __m256d m0 = p0 - _mm256_load_pd(cx + m), m1 = p1 - _mm256_load_pd(cy + m),
                  m2 = p2 - _mm256_load_pd(cz + m);
    const __m256d cc = m0 * m0 + m1 * m1 + m2 * m2 - _mm256_load_pd(r2 + m);
    const __m256d bb = m0 * d0 + m1 * d1 + m2 * d2;
    const __m256d disc = bb * bb - a2 * cc;
    const __m256d den = -bb + _mm256_sqrt_pd(_mm256_max_pd(disc, zero));
    const __m256d t = cc / _mm256_blendv_pd(one, den, _mm256_cmp_pd(den, zero, _CMP_GT_OQ));
    const __m256d enters = _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(bb, zero, _CMP_LT_OQ),
                                                       _mm256_cmp_pd(disc, zero, _CMP_GE_OQ)),
                                         _mm256_cmp_pd(t, one, _CMP_LE_OQ));
    const __m256d v = _mm256_blendv_pd(_mm256_blendv_pd(inf, t, enters), zero, _mm256_cmp_pd(cc, zero, _CMP_LE_OQ));
    _mm256_store_pd(ct + m, v);
    tmin = _mm256_min_pd(tmin, v);
  }
  // horizontal minimum, then the first lane that attains it (the values are
  // never NaN)
  __m256d h = _mm256_min_pd(tmin, _mm256_permute2f128_pd(tmin, tmin, 1));
  h = _mm256_min_pd(h, _mm256_permute_pd(h, 5));
  const double best = _mm256_cvtsd_f64(h);
  // (branch-free: which chunk holds the minimum is unpredictable)
  std::uint64_t bits = 0;
  for (int m = 0; m < n; m += kEntryLanes)
    bits |= static_cast<std::uint64_t>(_mm256_movemask_pd(_mm256_cmp_pd(_mm256_load_pd(ct + m), h, _CMP_EQ_OQ)))
            << m;
  *which = best == INFINITY ? -1 : __builtin_ctzll(bits | (std::uint64_t{1} << 63));
  return best;
}
#else
constexpr int kEntryLanes = 1;
double first_entry(int n, const double *__restrict cx, const double *__restrict cy, const double *__restrict cz,
                   const double *__restrict r2, const double p[3], const double d[3], double *__restrict ct,
                   int *which) {
  const double p0 = p[0], p1 = p[1], p2 = p[2], d0 = d[0], d1 = d[1], d2 = d[2];
  const double a2 = d0 * d0 + d1 * d1 + d2 * d2;
  for (int m = 0; m < n; ++m) {
    const double m0 = p0 - cx[m], m1 = p1 - cy[m], m2 = p2 - cz[m];
    const double cc = m0 * m0 + m1 * m1 + m2 * m2 - r2[m];
    const double bb = m0 * d0 + m1 * d1 + m2 * d2;
    const double disc = bb * bb - a2 * cc;
    const double den = -bb + std::sqrt(disc > 0.0 ? disc : 0.0);
    const double t = cc / (den > 0.0 ? den : 1.0);
    const bool enters = (bb < 0.0) & (disc >= 0.0) & (t <= 1.0);
    ct[m] = cc <= 0.0 ? 0.0 : (enters ? t : INFINITY);
  }
  double best = INFINITY;
  *which = -1;
  for (int m = 0; m < n; ++m)
    if (ct[m] < best) {
      best = ct[m];
      *which = m;
    }
  return best;
}
#endif

}  // namespace

void ParticleCoupling::set_particles(const std::vector<Sphere> &spheres, const std::vector<Body> &bodies) {
  spheres_ = spheres;
  bodies_ = bodies;
  moved_ext_.clear();
  has_moved_ext_ = false;
}

void ParticleCoupling::set_moved_bodies(std::vector<char> moved) {
  moved_ext_ = std::move(moved);
  has_moved_ext_ = true;
}

namespace {
// The cache test of one sphere against its view sphere: the same id and
// radius, and the centre within the tolerance (tol2 = its square; minimum
// image in periodic dimensions).
bool sphere_beyond(const Sphere &a, const Sphere &v, double tol2, const bool periodic[3], const double length[3]) {
  double d2 = 0.0;
  for (int d = 0; d < 3; ++d) {
    double dd = a.centre[d] - v.centre[d];
    // minimum image; below half a box length the rounding gives 0 (a division saved per sphere)
    if (periodic[d] && !(std::fabs(dd) < 0.5 * length[d])) dd -= length[d] * std::round(dd / length[d]);
    d2 += dd * dd;
  }
  return a.id != v.id || a.radius != v.radius || d2 > tol2;
}
}  // namespace

std::size_t ParticleCoupling::view_size(int b) const {
  if (b < 0 || b >= static_cast<int>(cache_.size()) || !cache_[b].built) return 0;
  return cache_[b].view.size();
}

bool ParticleCoupling::sphere_moved(const Sphere &s, const bool periodic[3], const double length[3]) const {
  const double tol = options_.cache_tolerance;
  if (!(tol > 0.0) || s.body < 0 || s.body >= static_cast<int>(cache_.size()) || !cache_[s.body].built) return true;
  const std::vector<Sphere> &view = cache_[s.body].view;  // by id
  if (view.empty()) return true;
  // a body's spheres have consecutive ids (LIGGGHTS inserts them together): try that slot first
  const long long k = static_cast<long long>(s.id) - view.front().id;
  if (k >= 0 && k < static_cast<long long>(view.size()) && view[static_cast<std::size_t>(k)].id == s.id)
    return sphere_beyond(s, view[static_cast<std::size_t>(k)], tol * tol, periodic, length);
  const auto it = std::lower_bound(view.begin(), view.end(), s.id,
                                   [](const Sphere &v, int id) { return v.id < id; });
  if (it == view.end() || it->id != s.id) return true;
  return sphere_beyond(s, *it, tol * tol, periodic, length);
}

namespace {
// Box [lo, hi] (global node index space) of a set of spheres; empty when none.
void sphere_box(const Sphere *s, std::size_t n, double box[6]) {
  for (int d = 0; d < 3; ++d) {
    box[d] = INFINITY;
    box[3 + d] = -INFINITY;
  }
  for (std::size_t k = 0; k < n; ++k)
    for (int d = 0; d < 3; ++d) {
      box[d] = std::min(box[d], s[k].centre[d] - s[k].radius);
      box[3 + d] = std::max(box[3 + d], s[k].centre[d] + s[k].radius);
    }
}
// Do box a grown by `grow` and box b meet (periodic dimensions: any image of b)?
bool boxes_meet(const double a[6], const double b[6], double grow, const bool periodic[3], const double length[3]) {
  for (int d = 0; d < 3; ++d) {
    if (!(a[d] <= a[3 + d]) || !(b[d] <= b[3 + d])) return false;  // an empty box meets nothing
    const double lo = a[d] - grow, hi = a[3 + d] + grow;
    bool meet = false;
    const int kmax = periodic[d] ? 1 : 0;
    for (int k = -kmax; k <= kmax && !meet; ++k) {
      const double sh = k * length[d];
      meet = b[d] + sh <= hi && b[3 + d] + sh >= lo;
    }
    if (!meet) return false;
  }
  return true;
}
}  // namespace

void ParticleCoupling::select_bodies(const FluidContext &ctx) {
  const int nb = static_cast<int>(bodies_.size());
  if (static_cast<int>(cache_.size()) < nb) cache_.resize(nb);
  const int nc = static_cast<int>(cache_.size());  // bodies that left keep their entry until released
  double length[3];
  ctx.global_length(length);

  // the current spheres of each body (visible ones, in the order of spheres_)
  std::vector<int> first(nc + 1, 0);
  auto visible = [&](const Sphere &sp) { return sp.radius > 0.0 && sp.body >= 0 && sp.body < nb; };
  for (const Sphere &sp : spheres_)
    if (visible(sp)) ++first[sp.body + 1];
  for (int b = 0; b < nc; ++b) first[b + 1] += first[b];
  std::vector<int> order(first[nc]);
  {
    std::vector<int> fill(first.begin(), first.end() - 1);
    for (int k = 0; k < static_cast<int>(spheres_.size()); ++k)
      if (visible(spheres_[k])) order[fill[spheres_[k].body]++] = k;
  }

  const double tol = options_.cache_tolerance;
  std::vector<Sphere> cur;
  std::vector<double> old_box;  // 6 per moved body that was built
  std::vector<int> moved_list;
  stats_.bodies_moved = 0;
  for (int b = 0; b < nc; ++b) {
    BodyCache &bc = cache_[b];
    bc.dirty = false;
    const int n = first[b + 1] - first[b];
    bool moved;
    if (has_moved_ext_) {
      // a body past the caller's index space has no spheres (as n = 0 below)
      moved = !bc.built || (b < static_cast<int>(moved_ext_.size()) ? moved_ext_[b] != 0 : !bc.view.empty());
    } else {
      moved = !(tol > 0.0) || !bc.built || n != static_cast<int>(bc.view.size());
      if (!moved) {
        // sphere by sphere against the view (both by id)
        cur.clear();
        for (int k = first[b]; k < first[b + 1]; ++k) cur.push_back(spheres_[order[k]]);
        std::stable_sort(cur.begin(), cur.end(), [](const Sphere &a, const Sphere &c) { return a.id < c.id; });
        for (int k = 0; k < n && !moved; ++k) moved = sphere_beyond(cur[k], bc.view[k], tol * tol, ctx.periodic, length);
      }
    }
    {
      // LIGGGHTS wraps a body's xcm into the box (its spheres follow, at the
      // minimum image next to it): move the view to the current image, so that
      // a rebuild from the view measures its lever arms from the current xcm
      // (a body the fluid does not see has nothing to move). The image jump is
      // the xcm's since the build: it moved less than the tolerance.
      if (!moved && !bc.view.empty() && b < static_cast<int>(bodies_.size())) {
        double shift[3] = {0.0, 0.0, 0.0};
        bool any = false;
        for (int d = 0; d < 3; ++d)
          if (ctx.periodic[d]) {
            shift[d] = length[d] * std::round((bodies_[b].xcm[d] - bc.xcm_built[d]) / length[d]);
            any = any || shift[d] != 0.0;
          }
        if (any) {
          for (Sphere &v : bc.view)
            for (int d = 0; d < 3; ++d) v.centre[d] += shift[d];
          for (int d = 0; d < 3; ++d) {
            bc.box[d] += shift[d];
            bc.box[3 + d] += shift[d];
            bc.xcm_built[d] += shift[d];  // the cached lever arms stay those of the view
          }
        }
      }
    }
    bc.moved = moved;
    if (!moved) continue;
    ++stats_.bodies_moved;
    bc.dirty = true;
    moved_list.push_back(b);
    old_box.insert(old_box.end(), bc.box, bc.box + 6);
    bc.built = false;
    bc.view.clear();
    for (int k = first[b]; k < first[b + 1]; ++k) bc.view.push_back(spheres_[order[k]]);
    std::stable_sort(bc.view.begin(), bc.view.end(), [](const Sphere &a, const Sphere &c) { return a.id < c.id; });
    sphere_box(bc.view.data(), bc.view.size(), bc.box);
  }
  moved_boxes_.clear();
  for (std::size_t m = 0; m < moved_list.size(); ++m) {
    moved_boxes_.insert(moved_boxes_.end(), old_box.begin() + 6 * m, old_box.begin() + 6 * (m + 1));
    moved_boxes_.insert(moved_boxes_.end(), cache_[moved_list[m]].box, cache_[moved_list[m]].box + 6);
  }
  // Neighbours of moved bodies: a link of body B reads the types and flags of
  // nodes up to two nodes from B's solid nodes; the nodes a moved body M
  // changes lie in M's old and new boxes.
  if (tol > 0.0 && !moved_list.empty()) {
    for (int b = 0; b < nc; ++b) {
      BodyCache &bc = cache_[b];
      if (bc.dirty || bc.view.empty()) continue;
      for (std::size_t m = 0; m < moved_list.size() && !bc.dirty; ++m) {
        const BodyCache &mc = cache_[moved_list[m]];
        bc.dirty = boxes_meet(bc.box, mc.box, 2.0 + 1e-9, ctx.periodic, length) ||
                   boxes_meet(bc.box, &old_box[6 * m], 2.0 + 1e-9, ctx.periodic, length);
      }
    }
  }
  // the spheres to flag: moved bodies as they are now (in the order of
  // spheres_, as the uncached algorithm), the other rebuilt ones at their view
  dirty_.clear();
  view_.clear();
  for (const Sphere &sp : spheres_)
    if (visible(sp) && cache_[sp.body].moved) view_.push_back(sp);
  for (int b = 0; b < nc; ++b) {
    if (!cache_[b].dirty) continue;
    dirty_.push_back(b);
    if (!cache_[b].moved) view_.insert(view_.end(), cache_[b].view.begin(), cache_[b].view.end());
  }
  stats_.bodies_rebuilt = static_cast<long long>(dirty_.size());
}

void ParticleCoupling::build_instances(const FluidContext &ctx) {
  const Lattice &lat = ctx.lattice;
  const int off[3] = {lat.offset(0), lat.offset(1), lat.offset(2)};
  double length[3];
  ctx.global_length(length);

  inst_.clear();
  std::vector<Instance> tmp;
  tmp.reserve(view_.size());
  for (const Sphere &s : view_) {
    if (!(s.radius > 0.0) || s.body < 0 || s.body >= static_cast<int>(bodies_.size())) continue;
    // Per dimension, the image shifts whose interval [c - R, c + R] meets the
    // padded block [off - 1, off + n].
    double shifts[3][3];
    int ns[3];
    for (int d = 0; d < 3; ++d) {
      ns[d] = 0;
      const double lo = off[d] - 1.0, hi = off[d] + n_[d];
      const int kmax = ctx.periodic[d] ? 1 : 0;
      for (int k = -kmax; k <= kmax; ++k) {
        const double sh = static_cast<double>(k) * length[d];
        const double c = s.centre[d] + sh;
        if (c + s.radius >= lo && c - s.radius <= hi) shifts[d][ns[d]++] = sh;
      }
    }
    for (int a = 0; a < ns[0]; ++a)
      for (int b = 0; b < ns[1]; ++b)
        for (int e = 0; e < ns[2]; ++e) {
          Instance in;
          const double sh[3] = {shifts[0][a], shifts[1][b], shifts[2][e]};
          for (int d = 0; d < 3; ++d) {
            in.centre[d] = s.centre[d] + sh[d] - off[d];
            in.shift[d] = sh[d];
          }
          in.radius = s.radius;
          in.r2 = s.radius * s.radius;
          in.body = s.body;
          tmp.push_back(in);
        }
  }
  // Counting sort by body so that each body's spheres form one range.
  const int nb = static_cast<int>(cache_.size());
  body_first_.assign(nb + 1, 0);
  for (const Instance &in : tmp) ++body_first_[in.body + 1];
  for (int b = 0; b < nb; ++b) body_first_[b + 1] += body_first_[b];
  body_last_.assign(body_first_.begin(), body_first_.begin() + nb);
  inst_.resize(tmp.size());
  for (const Instance &in : tmp) inst_[body_last_[in.body]++] = in;
  const std::size_t ni = inst_.size();
  inst_x_.resize(ni);
  inst_y_.resize(ni);
  inst_z_.resize(ni);
  inst_reach2_.resize(ni);
  for (std::size_t k = 0; k < ni; ++k) {
    inst_x_[k] = inst_[k].centre[0];
    inst_y_[k] = inst_[k].centre[1];
    inst_z_[k] = inst_[k].centre[2];
    const double reach = inst_[k].radius + std::sqrt(2.0) + 1e-9;
    inst_reach2_[k] = reach * reach;
  }
}

void ParticleCoupling::flag(FluidContext &ctx) {
  Lattice &lat = ctx.lattice;
  const std::size_t sy = lat.stride_y(), sz = lat.stride_z();
  const std::uint8_t *type = lat.node_type();

  // Release the cells of the rebuilt bodies (owner_prev_ keeps them: the
  // previous step's flags, for the cover/uncover decisions below).
  for (const int b : dirty_) {
    BodyCache &bc = cache_[b];
    std::swap(bc.cells, bc.cells_prev);
    bc.cells.clear();
    bc.owned_cells = 0;
    for (const SolidCell &c : bc.cells_prev) owner_[c.c] = -1;
  }
  covered_.clear();

  // Bounding box of each rebuilt body's spheres (local coordinates, clipped
  // to the padded block; empty: lo > hi).
  const int nb = static_cast<int>(cache_.size());
  body_box_.resize(6 * static_cast<std::size_t>(nb));
  for (const int b : dirty_) {
    int *box = &body_box_[6 * static_cast<std::size_t>(b)];
    for (int d = 0; d < 3; ++d) {
      box[d] = n_[d] + 1;
      box[3 + d] = -2;
    }
    for (int k = body_first_[b]; k < body_last_[b]; ++k)
      for (int d = 0; d < 3; ++d) {  // the sweep's bounds of instance k, see below
        const int lo = std::max(-1, static_cast<int>(std::ceil(inst_[k].centre[d] - inst_[k].radius)));
        const int hi = std::min(n_[d], static_cast<int>(std::floor(inst_[k].centre[d] + inst_[k].radius)));
        box[d] = std::min(box[d], lo);
        box[3 + d] = std::max(box[3 + d], hi);
      }
  }
  // The flag arrays are cold (the fluid kernel streamed the lattice through
  // the caches since the last step) and the rows are short: fetch the next
  // body's rows while this body's spheres are swept.
  auto prefetch_body = [&](int b) {
    const int *box = &body_box_[6 * static_cast<std::size_t>(b)];
    for (int z = box[2]; z <= box[5]; ++z)
      for (int y = box[1]; y <= box[4]; ++y) {
        const std::size_t row = static_cast<std::size_t>(z + 1) * sz + static_cast<std::size_t>(y + 1) * sy + 1;
        for (const int x : {box[0], box[3]}) {
          const std::size_t c = row + static_cast<std::ptrdiff_t>(x);
          prefetch_read(type + c);
          prefetch_read(owner_.data() + c);
          prefetch_read(owner_prev_.data() + c);
          prefetch_write(owner_inst_.data() + c);
        }
      }
  };

  if (!dirty_.empty()) prefetch_body(dirty_[0]);
  for (std::size_t db = 0; db < dirty_.size(); ++db) {
    const int b = dirty_[db];
    if (body_first_[b] == body_last_[b]) continue;
    if (db + 1 < dirty_.size()) prefetch_body(dirty_[db + 1]);
    BodyCache &bc = cache_[b];
    for (int k = body_first_[b]; k < body_last_[b]; ++k) {
      const Instance &in = inst_[k];
      int lo[3], hi[3];
      for (int d = 0; d < 3; ++d) {
        lo[d] = std::max(-1, static_cast<int>(std::ceil(in.centre[d] - in.radius)));
        hi[d] = std::min(n_[d], static_cast<int>(std::floor(in.centre[d] + in.radius)));
      }
      for (int z = lo[2]; z <= hi[2]; ++z) {
        const double dz = z - in.centre[2];
        for (int y = lo[1]; y <= hi[1]; ++y) {
          const double dy = y - in.centre[1];
          const double rem = in.r2 - dz * dz - dy * dy;
          if (rem <= 0.0) continue;
          const double h = std::sqrt(rem);
          const int x0 = std::max(lo[0], static_cast<int>(std::ceil(in.centre[0] - h)));
          const int x1 = std::min(hi[0], static_cast<int>(std::floor(in.centre[0] + h)));
          const bool yz_owned = y >= 0 && y < n_[1] && z >= 0 && z < n_[2];
          const std::size_t row = static_cast<std::size_t>(z + 1) * sz + static_cast<std::size_t>(y + 1) * sy + 1;
          for (int x = x0; x <= x1; ++x) {
            const double dx = x - in.centre[0];
            if (dx * dx + dy * dy + dz * dz >= in.r2) continue;
            const std::size_t c = row + static_cast<std::ptrdiff_t>(x);
            if (owner_[c] >= 0) continue;  // already claimed (first body wins; cached bodies keep theirs)
            const std::uint8_t t = type[c];
            const bool own = yz_owned && x >= 0 && x < n_[0];
            if (own) {
              if (!(t == kFluid || owner_prev_[c] >= 0)) continue;  // static solid of the fluid fix
            } else if (t == kWall) {
              continue;
            }
            owner_[c] = in.body;
            owner_inst_[c] = k;
            bc.cells.push_back({c, x, y, z, in.body});
            bc.owned_cells += own;
            // covered (fluid -> solid) owned nodes for refill(), in flag order
            if (own && owner_prev_[c] < 0) covered_.push_back(bc.cells.back());
          }
        }
      }
    }
  }
}

void ParticleCoupling::add_force_torque(int b, const double f[3], const double r[3]) {
  double *F = &force_[3 * b];
  double *T = &torque_[3 * b];
  F[0] += f[0];
  F[1] += f[1];
  F[2] += f[2];
  T[0] += r[1] * f[2] - r[2] * f[1];
  T[1] += r[2] * f[0] - r[0] * f[2];
  T[2] += r[0] * f[1] - r[1] * f[0];
}

void ParticleCoupling::refill(FluidContext &ctx) {
  Lattice &lat = ctx.lattice;
  const double *force = ctx.body_force;
  double length[3];
  ctx.global_length(length);

  // Covered nodes: fluid -> solid (owned, listed by flag()). Their
  // populations are cold and scattered: prefetch a few nodes ahead.
  constexpr std::size_t kAhead = 4;
  for (std::size_t n = 0; n < covered_.size(); ++n) {
    if (n + kAhead < covered_.size())
      for (int i = 0; i < kQ; ++i) prefetch_read(lat.slot_address(lat.post_index(i, covered_[n + kAhead].c)));
    const SolidCell &s = covered_[n];
    double m = 0.0, j[3] = {0.0, 0.0, 0.0};
    for (int i = 0; i < kQ; ++i) {
      const double f = lat.post(i, s.c);
      m += f;
      j[0] += kCx[i] * f;
      j[1] += kCy[i] * f;
      j[2] += kCz[i] * f;
    }
    stats_.mass_destroyed += m;
    ++stats_.covered;
    lat.node_type(s.c) = kSolid;
    if (options_.conversion_force) {
      // the momentum the node would have streamed (post-collision sum) goes to the body
      const int b = s.body;
      const Instance &in = inst_[owner_inst_[s.c]];
      const Body &bd = bodies_[b];
      double r[3];
      for (int d = 0; d < 3; ++d) {
        r[d] = (d == 0 ? s.x : d == 1 ? s.y : s.z) + lat.offset(d) - in.shift[d] - bd.xcm[d];
      }
      add_force_torque(b, j, r);
    }
  }

  // Uncovered nodes: solid -> fluid; refill OWNED cells only. Ghost copies of
  // uncovered nodes keep the halo's values here; FluidSolver's second halo
  // exchange (after update_geometry) then gives them the owner's refill, so
  // every rank count sees the same values.
  auto valid_fluid = [&](std::size_t c) {
    if (owner_[c] >= 0 || owner_prev_[c] >= 0) return false;
    const std::uint8_t t = lat.node_type(c);
    return t == kFluid || t == kGhost;
  };
  uncovered_.clear();
  for (const int db : dirty_)
    for (const SolidCell &s : cache_[db].cells_prev)
      if (owner_[s.c] < 0 && owned(n_, s.x, s.y, s.z)) uncovered_.push_back(s);
  for (const SolidCell &s : uncovered_) {
    const int b = owner_prev_[s.c];
    lat.node_type(s.c) = kFluid;

    // Local solid velocity at the node (minimum image w.r.t. the body's xcm).
    double g[3] = {s.x + static_cast<double>(lat.offset(0)), s.y + static_cast<double>(lat.offset(1)),
                   s.z + static_cast<double>(lat.offset(2))};
    double uw[3] = {0, 0, 0};
    double nrm[3] = {0, 0, 0};
    if (b >= 0 && b < static_cast<int>(bodies_.size())) {
      const Body &bd = bodies_[b];
      for (int d = 0; d < 3; ++d) {
        if (ctx.periodic[d] && length[d] > 0.0) {
          const double L = length[d];
          g[d] -= L * std::round((g[d] - bd.xcm[d]) / L);
        }
        nrm[d] = g[d] - bd.xcm[d];
      }
      rigid_velocity(bd, g, uw);
    }
    // Neighbour-averaged density; best-aligned fluid neighbour for the neq part.
    double rho_sum = 0.0;
    int count = 0;
    int best = -1;
    double best_dot = -INFINITY;
    for (int i = 1; i < kQ; ++i) {
      const int x = s.x + kCx[i], y = s.y + kCy[i], z = s.z + kCz[i];
      if (x < -1 || y < -1 || z < -1 || x > n_[0] || y > n_[1] || z > n_[2]) continue;
      const std::size_t c = s.c + lat.neighbour_offset(i);
      if (!valid_fluid(c)) continue;
      double r = 0.0;
      for (int j = 0; j < kQ; ++j) r += lat.post_any(j, c);
      rho_sum += r;
      ++count;
      const double dot = (kCx[i] * nrm[0] + kCy[i] * nrm[1] + kCz[i] * nrm[2]) /
                         std::sqrt(static_cast<double>(kCx[i] * kCx[i] + kCy[i] * kCy[i] + kCz[i] * kCz[i]));
      if (dot > best_dot) {
        best_dot = dot;
        best = i;
      }
    }
    const double rho = count > 0 ? rho_sum / count : options_.rho_wall;
    double fnew[kQ];
    for (int j = 0; j < kQ; ++j) fnew[j] = equilibrium(j, rho, uw);
    if (options_.refill == RefillMode::kEquilibriumPlusNonEq && best > 0) {
      const std::size_t c = s.c + lat.neighbour_offset(best);
      double rn, un[3];
      lat.moments(c, force, rn, un);
      for (int j = 0; j < kQ; ++j) fnew[j] += lat.post_any(j, c) - equilibrium(j, rn, un);
    }
    double m = 0.0, jm[3] = {0.0, 0.0, 0.0};
    for (int j = 0; j < kQ; ++j) {
      // set_post() without clearing the wall captures: update_geometry marks
      // the rows its changes reach (mark_changed_wall_rows)
      lat.set_raw(lat.post_index(j, s.c), fnew[j] - kWeight[j]);
      m += fnew[j];
      jm[0] -= kCx[j] * fnew[j];
      jm[1] -= kCy[j] * fnew[j];
      jm[2] -= kCz[j] * fnew[j];
    }
    stats_.mass_created += m;
    ++stats_.uncovered;
    if (options_.conversion_force && b >= 0 && b < static_cast<int>(bodies_.size())) {
      // the momentum given to the new fluid node is taken from the body
      add_force_torque(b, jm, nrm);
    }
  }
}

void ParticleCoupling::links(FluidContext &ctx) {
  Lattice &lat = ctx.lattice;
  std::ptrdiff_t nbr[kQ];
  for (int i = 0; i < kQ; ++i) nbr[i] = lat.neighbour_offset(i);
  // The node types around the solid cells are cold (see flag()): fetch the
  // next rebuilt body's rows (its box grown by one node) while this body is linked.
  const std::uint8_t *type = lat.node_type();
  const std::size_t sy = lat.stride_y(), sz = lat.stride_z();
  auto prefetch_types = [&](int b) {
    const int *box = &body_box_[6 * static_cast<std::size_t>(b)];
    const int x0 = std::max(-1, box[0] - 1), x1 = std::min(n_[0], box[3] + 1);
    for (int z = std::max(-1, box[2] - 1); z <= std::min(n_[2], box[5] + 1); ++z)
      for (int y = std::max(-1, box[1] - 1); y <= std::min(n_[1], box[4] + 1); ++y) {
        const std::size_t row = static_cast<std::size_t>(z + 1) * sz + static_cast<std::size_t>(y + 1) * sy + 1;
        prefetch_read(type + row + static_cast<std::ptrdiff_t>(x0));
        prefetch_read(type + row + static_cast<std::ptrdiff_t>(x1));
      }
  };
  // The link search reads node types and owners only, never populations, so
  // every rebuilt body is linked before the population pass.
  const auto tg0 = Clock::now();
  for (std::size_t k = 0; k < dirty_.size(); ++k) {
    if (k + 1 < dirty_.size()) prefetch_types(dirty_[k + 1]);
    const int b = dirty_[k];
    link_geometry(ctx, b, nbr);
    cache_[b].built = true;
  }
  timing_.link_geometry += seconds_since(tg0);
  long long nlinks = 0;
  for (const BodyCache &bc : cache_) nlinks += static_cast<long long>(bc.links.size());
  link_populations(ctx, nbr);
  stats_.links += nlinks;
}

// Orders a body's links by direction (stable: within a direction they keep
// the order of the search), so that the population pass runs over runs of
// one direction, whose slot offsets and lattice constants are fixed.
void ParticleCoupling::order_links_by_direction(BodyCache &bc) {
  std::uint32_t *start = bc.dir_start;
  std::fill(start, start + kQ + 1, 0u);
  for (const LinkCache &r : bc.links) ++start[r.i + 1];
  for (int i = 0; i < kQ; ++i) start[i + 1] += start[i];
  std::uint32_t fill[kQ];
  std::copy(start, start + kQ, fill);
  std::vector<LinkCache> sorted(bc.links.size());
  for (const LinkCache &r : bc.links) sorted[fill[r.i]++] = r;
  bc.links.swap(sorted);
}

// Links of body b (rebuilt this step): every link from an owned fluid node to
// one of b's solid cells, with its exact q and lever arm.
void ParticleCoupling::link_geometry(FluidContext &ctx, int b, const std::ptrdiff_t nbr[]) {
  Lattice &lat = ctx.lattice;
  const int off[3] = {lat.offset(0), lat.offset(1), lat.offset(2)};
  const bool interp = options_.interpolated;
  const std::uint8_t *type = lat.node_type();
  BodyCache &bc = cache_[b];
  bc.links.clear();
  const Body &bd = bodies_[b];
  std::copy(bd.xcm, bd.xcm + 3, bc.xcm_built);

  // Candidate spheres of the current solid cell, SoA for the branch-free ray
  // loop, padded to a multiple of kEntryLanes with spheres that are never
  // entered (centre at 1e30: t >= ~1e30 > 1) so that it has no remainder.
  constexpr int kMaxCand = 64;
  static_assert(kMaxCand % kEntryLanes == 0, "padding must fit");
  int cand[kMaxCand];
  alignas(64) double ccx[kMaxCand], ccy[kMaxCand], ccz[kMaxCand], crr[kMaxCand], ct[kMaxCand];
  const int first = body_first_[b], last = body_last_[b];
  for (const SolidCell &s : bc.cells) {
    // Link directions: fluid node s.c + c_i (owned, kFluid) pulls direction i
    // from the solid node s.c. Owned particle-solid cells are kSolid after
    // refill(), so the type alone decides.
    int dirs[kQ];
    int nd = 0;
    const bool inner = s.x >= 1 && s.y >= 1 && s.z >= 1 && s.x < n_[0] - 1 && s.y < n_[1] - 1 && s.z < n_[2] - 1;
    for (int i = 1; i < kQ; ++i) {
      if (!inner && !owned(n_, s.x + kCx[i], s.y + kCy[i], s.z + kCz[i])) continue;
      dirs[nd] = i;
      nd += type[s.c + nbr[i]] == kFluid;
    }
    if (nd == 0) continue;

    int ncand = 0;
    {
      const double sx = s.x, sy = s.y, sz = s.z;
      if (last - first <= kMaxCand) {
        // branch-free compaction (the test is unpredictable)
        for (int k = first; k < last; ++k) {
          const double dx = sx - inst_x_[k], dy = sy - inst_y_[k], dz = sz - inst_z_[k];
          ccx[ncand] = inst_x_[k];
          ccy[ncand] = inst_y_[k];
          ccz[ncand] = inst_z_[k];
          crr[ncand] = inst_[k].r2;
          cand[ncand] = k;
          ncand += dx * dx + dy * dy + dz * dz < inst_reach2_[k];
        }
      } else {
        for (int k = first; k < last; ++k) {
          const double dx = sx - inst_x_[k], dy = sy - inst_y_[k], dz = sz - inst_z_[k];
          if (dx * dx + dy * dy + dz * dz < inst_reach2_[k]) {
            if (ncand == kMaxCand) {  // pathological overlap count: test them all
              ncand = -1;
              break;
            }
            ccx[ncand] = inst_x_[k];
            ccy[ncand] = inst_y_[k];
            ccz[ncand] = inst_z_[k];
            crr[ncand] = inst_[k].r2;
            cand[ncand++] = k;
          }
        }
      }
    }
    int npad = ncand;
    for (; npad > 0 && npad % kEntryLanes != 0; ++npad) {
      ccx[npad] = ccy[npad] = ccz[npad] = 1e30;
      crr[npad] = 0.0;
    }

    for (int j = 0; j < nd; ++j) {
      const int i = dirs[j];
      const int ib = kOpposite[i];
      const std::size_t cf = s.c + nbr[i];
      const double p[3] = {static_cast<double>(s.x + kCx[i]), static_cast<double>(s.y + kCy[i]),
                           static_cast<double>(s.z + kCz[i])};
      const double d[3] = {static_cast<double>(kCx[ib]), static_cast<double>(kCy[ib]), static_cast<double>(kCz[ib])};
      int hit = -1;
      double q = INFINITY;
      if (ncand >= 0) {
        int m = -1;
        q = first_entry(npad, ccx, ccy, ccz, crr, p, d, ct, &m);
        if (m >= 0) hit = cand[m];
      } else {
        q = ray_union_entry(p, d, inst_.data(), first, last, &hit, 1.0);
      }
      if (hit < 0) {  // round-off at a grazing link: the node's own sphere, mid-link
        hit = owner_inst_[s.c];
        q = 0.5;
      }
      if (!interp) q = 0.5;
      const Instance &in = inst_[hit];
      bc.links.emplace_back();
      LinkCache &rec = bc.links.back();
      rec.cf = cf;
      rec.q = q;
      for (int k = 0; k < 3; ++k) {
        const double xb = p[k] + q * d[k] + off[k] - in.shift[k];  // wall point, body frame
        rec.r[k] = xb - bd.xcm[k];
      }
      rec.i = i;
      rec.second = 0;
      if (q < 0.5) {
        // kFluid: owned fluid (owned particle-solid cells are kSolid); ghost
        // cells keep kGhost, so their particle flag decides
        const std::size_t cff = cf + nbr[i];
        const std::uint8_t t2 = type[cff];
        rec.second = t2 == kFluid || (t2 == kGhost && owner_[cff] < 0);
      }
    }
  }
  order_links_by_direction(bc);
}

namespace {

// The population pass of one body's links on the raw array (storage T, phase
// P of lbm_lattice.h): Lattice::post / set_pull / add_raw with the phase and
// precision resolved at compile time; the same operations, hence the same
// bits.
template <class T, int P>
struct LinkSlots {
  T *a;
  std::size_t n;                // cells per direction
  const std::ptrdiff_t *nbr;    // neighbour offsets
  // slot of cell c = the offset + c
  std::ptrdiff_t post_offset(int j) const {
    return P == 0 ? static_cast<std::ptrdiff_t>(j * n) + nbr[j] : static_cast<std::ptrdiff_t>(kOpposite[j] * n);
  }
  std::ptrdiff_t pull_offset(int i) const {
    return P == 0 ? static_cast<std::ptrdiff_t>(i * n) : static_cast<std::ptrdiff_t>(kOpposite[i] * n) - nbr[i];
  }
  std::size_t post(int j, std::size_t c) const { return static_cast<std::size_t>(post_offset(j) + static_cast<std::ptrdiff_t>(c)); }
  std::size_t pull(int i, std::size_t c) const { return static_cast<std::size_t>(pull_offset(i) + static_cast<std::ptrdiff_t>(c)); }
};

struct LinkPassParams {
  double rw;
  bool gi, mass_fix;
  bool mass_sum;  // mass_fix summed over the fluid instead of each node's rest population
};

// The population pass over runs of links of one body and one direction
// (ParticleCoupling::links()): along a run the slot offsets and the lattice
// constants are fixed, so a link costs its record, three populations and the
// arithmetic. Each body's force and torque sum its links in their stored
// order.
template <class T, int P, class Chunk>
long long link_pass(const LinkSlots<T, P> &sl, const std::vector<Chunk> &chunks,
                    const LinkCache *const *body_links, const Body *bodies, const LinkPassParams &pp, double *force,
                    double *torque, double &excess) {
  long long fallbacks = 0;
  const bool local_fix = pp.mass_fix && !pp.mass_sum;
  double excess_sum = 0.0;
  // The populations of a link are scattered: fetch them kAhead links ahead
  // (without: 2.1x slower; 6, 12 and 24 ahead within 10 %).
  constexpr std::uint32_t kAhead = 12;
  auto prefetch = [&](const LinkCache &r) {
    const int i = r.i, ib = kOpposite[i];
    prefetch_read(sl.a + sl.post(ib, r.cf));
    prefetch_write(sl.a + sl.pull(i, r.cf));
    prefetch_read(sl.a + (r.q < 0.5 ? sl.post(ib, r.cf + sl.nbr[i]) : sl.post(i, r.cf)));
    if (local_fix) prefetch_write(sl.a + sl.pull(0, r.cf));
  };
  const std::size_t nch = chunks.size();
  if (nch) {
    const Chunk &c0 = chunks[0];
    for (std::uint32_t l = c0.begin; l < std::min(c0.end, c0.begin + kAhead); ++l) prefetch(body_links[c0.body][l]);
  }
  T *const a = sl.a;
  for (std::size_t c = 0; c < nch; ++c) {
    const Chunk &ch = chunks[c];
    const int b = ch.body, i = ch.i, ib = kOpposite[i];
    const LinkCache *links = body_links[b];
    const Body &bd = bodies[b];
    const double cx = kCx[i], cy = kCy[i], cz = kCz[i];
    const double wi = kWeight[i], wib = kWeight[ib];
    const double mw_per_cu = 6.0 * kWeight[i] * pp.rw;
    const double rest_ref = 2.0 * kWeight[i] * pp.rw;
    // slots as offsets from cf (LinkSlots::post / pull with i fixed)
    const std::ptrdiff_t post_ib = sl.post_offset(ib), post_ib2 = post_ib + sl.nbr[i];
    const std::ptrdiff_t post_i = sl.post_offset(i), pull_i = sl.pull_offset(i), pull_0 = sl.pull_offset(0);
    const Chunk *next = c + 1 < nch ? &chunks[c + 1] : nullptr;
    double F[3] = {force[3 * b], force[3 * b + 1], force[3 * b + 2]};
    double Tq[3] = {torque[3 * b], torque[3 * b + 1], torque[3 * b + 2]};
    for (std::uint32_t l = ch.begin; l < ch.end; ++l) {
      if (l + kAhead < ch.end) {
        const LinkCache &rp = links[l + kAhead];
        const std::ptrdiff_t cp = static_cast<std::ptrdiff_t>(rp.cf);
        prefetch_read(a + post_ib + cp);
        prefetch_write(a + pull_i + cp);
        prefetch_read(a + (rp.q < 0.5 ? post_ib2 : post_i) + cp);
        if (local_fix) prefetch_write(a + pull_0 + cp);
      } else if (next) {
        const std::uint32_t k = next->begin + (l + kAhead - ch.end);
        if (k < next->end) prefetch(body_links[next->body][k]);
      }
      const LinkCache &r = links[l];
      const std::ptrdiff_t cf = static_cast<std::ptrdiff_t>(r.cf);
      const double r0 = r.r[0], r1 = r.r[1], r2 = r.r[2];
      double uw[3];
      rigid_velocity_at_arm(bd, r.r, uw);
      const double cu = cx * uw[0] + cy * uw[1] + cz * uw[2];
      const double mw = mw_per_cu * cu;
      const double q = r.q;
      const double fout = static_cast<double>(a[post_ib + cf]) + wib;
      double val;
      if (q < 0.5) {
        if (r.second) {
          // post slot of ib at a ghost cff: cff + c_ib = cf, in the block in both phases
          val = 2.0 * q * fout + (1.0 - 2.0 * q) * (static_cast<double>(a[post_ib2 + cf]) + wib) + mw;
        } else {
          val = fout + mw;
          ++fallbacks;
        }
      } else {
        const double inv = 0.5 / q;
        val = inv * fout + (1.0 - inv) * (static_cast<double>(a[post_i + cf]) + wi) + inv * mw;
      }
      a[pull_i + cf] = static_cast<T>(val - wi);
      // the rest population of the fluid node (read only by that node's own pull) absorbs the excess mass
      if (local_fix) {
        T &rest = a[pull_0 + cf];
        rest = static_cast<T>(static_cast<double>(rest) + -(val - fout - mw));
      } else if (pp.mass_sum) {
        excess_sum += val - fout - mw;
      }
      // Momentum exchange: F = (c_ib - u_w) fout - (c_i - u_w) val, c_ib = -c_i,
      // with the reference state w_i rho0 taken out of both populations: this
      // removes the constant pressure rho0 cs^2, which sums to zero over a closed
      // surface but pushes a body into a wall or a neighbour it touches (there
      // part of its surface has no fluid links); the Galilean term is unchanged.
      const double sum = fout + val - rest_ref;
      double fl[3] = {-cx * sum, -cy * sum, -cz * sum};
      if (pp.gi) {
        const double dif = fout - val;
        fl[0] -= uw[0] * dif;
        fl[1] -= uw[1] * dif;
        fl[2] -= uw[2] * dif;
      }
      F[0] += fl[0];
      F[1] += fl[1];
      F[2] += fl[2];
      Tq[0] += r1 * fl[2] - r2 * fl[1];
      Tq[1] += r2 * fl[0] - r0 * fl[2];
      Tq[2] += r0 * fl[1] - r1 * fl[0];
    }
    for (int d = 0; d < 3; ++d) {
      force[3 * b + d] = F[d];
      torque[3 * b + d] = Tq[d];
    }
  }
  excess = excess_sum;
  return fallbacks;
}

}  // namespace

// Bouzidi values into the pull slots and momentum exchange of every link, with
// the bodies' current velocities: bodies in index order, each over its runs
// of one direction.
void ParticleCoupling::link_populations(FluidContext &ctx, const std::ptrdiff_t nbr[]) {
  Lattice &lat = ctx.lattice;
  const LinkPassParams pp{options_.rho_wall, options_.galilean_correction,
                          options_.mass_conserving && options_.interpolated, mass_removed_globally()};
  const int nb = static_cast<int>(std::min(cache_.size(), bodies_.size()));
  chunks_.clear();
  std::vector<const LinkCache *> body_links(static_cast<std::size_t>(nb), nullptr);
  for (int b = 0; b < nb; ++b) {
    const BodyCache &bc = cache_[b];
    body_links[b] = bc.links.data();
    if (bc.links.empty()) continue;
    for (int i = 1; i < kQ; ++i)
      if (bc.dir_start[i + 1] > bc.dir_start[i]) chunks_.push_back(LinkChunk{b, i, bc.dir_start[i], bc.dir_start[i + 1]});
  }
  const std::size_t n = lat.cell_count();
  const int phase = lat.phase();
  const long long fallbacks = lat.with_data([&](auto *a) {
    using S = std::remove_pointer_t<decltype(a)>;
    if (phase == 0)
      return link_pass(LinkSlots<S, 0>{a, n, nbr}, chunks_, body_links.data(), bodies_.data(), pp, force_.data(),
                       torque_.data(), link_excess_);
    return link_pass(LinkSlots<S, 1>{a, n, nbr}, chunks_, body_links.data(), bodies_.data(), pp, force_.data(),
                     torque_.data(), link_excess_);
  });
  stats_.fallbacks += fallbacks;
}

long long ParticleCoupling::fluid_nodes(const Lattice &lat) const {
  long long nf = 0;
  const std::uint8_t *type = lat.node_type();
  const std::size_t n = lat.cell_count();
  for (std::size_t c = 0; c < n; ++c) nf += type[c] == kFluid;
  return nf;
}

void ParticleCoupling::remove_mass_uniformly(Lattice &lat, double per_node) const {
  if (per_node == 0.0) return;
  // the rest population's pull slot is the cell's own slot in both phases
  // (lbm_lattice.h); a pull-slot write, so the wall captures stay valid
  const std::uint8_t *type = lat.node_type();
  const std::size_t n = lat.cell_count();
  const std::size_t rest = lat.pull_index(0, 0);
  lat.with_data([&](auto *a) {
    using S = std::remove_pointer_t<decltype(a)>;
    for (std::size_t c = 0; c < n; ++c)
      if (type[c] == kFluid) a[rest + c] = static_cast<S>(static_cast<double>(a[rest + c]) - per_node);
  });
}

void ParticleCoupling::size_for(const Lattice &lat) {
  n_[0] = lat.nx();
  n_[1] = lat.ny();
  n_[2] = lat.nz();
  if (cells_ != lat.cell_count()) {
    cells_ = lat.cell_count();
    owner_.assign(cells_, -1);
    owner_prev_.assign(cells_, -1);
    owner_inst_.assign(cells_, -1);
    cache_.clear();
  }
}

std::vector<ParticleCoupling::CachedBody> ParticleCoupling::cached_bodies() const {
  std::vector<CachedBody> out(cache_.size());
  for (std::size_t b = 0; b < cache_.size(); ++b) {
    out[b].built = cache_[b].built;
    std::copy(cache_[b].xcm_built, cache_[b].xcm_built + 3, out[b].xcm);
  }
  return out;
}

std::vector<Sphere> ParticleCoupling::flagged_spheres() const {
  std::vector<Sphere> out;
  for (const BodyCache &bc : cache_) out.insert(out.end(), bc.view.begin(), bc.view.end());
  return out;
}

void ParticleCoupling::restore_previous_step(const std::vector<Sphere> &spheres, const std::vector<Body> &bodies,
                                             FluidContext &ctx, const std::vector<CachedBody> &cached) {
  // flag with the previous step's particles (the current ones are kept aside),
  // turn the owned ones into kSolid as refill() would have, account nothing;
  // no body is left built, so the next step rebuilds them all from these flags
  ctx.lattice.invalidate_wall_captures();  // node types anywhere
  std::vector<Sphere> current_spheres = std::move(spheres_);
  std::vector<Body> current_bodies = std::move(bodies_);
  spheres_ = spheres;
  bodies_ = bodies;
  size_for(ctx.lattice);
  const double tol = options_.cache_tolerance;
  options_.cache_tolerance = 0.0;
  select_bodies(ctx);
  options_.cache_tolerance = tol;
  build_instances(ctx);
  flag(ctx);
  for (const int b : dirty_) {
    BodyCache &bc = cache_[b];
    for (const SolidCell &s : bc.cells_prev) owner_prev_[s.c] = owner_[s.c];
    for (const SolidCell &s : bc.cells) {
      if (owned(n_, s.x, s.y, s.z)) ctx.lattice.node_type(s.c) = kSolid;
      owner_prev_[s.c] = owner_[s.c];
    }
    bc.cells_prev.clear();
    bc.built = false;
  }
  // The cached links, as they were built: the node types around a cached
  // body have not changed since (the neighbour rule of select_bodies), its
  // view is the spheres just flagged, only the xcm of the build is needed.
  std::ptrdiff_t nbr[kQ];
  for (int i = 0; i < kQ; ++i) nbr[i] = ctx.lattice.neighbour_offset(i);
  const CouplingStats stats = stats_;
  for (std::size_t b = 0; b < cached.size() && b < cache_.size() && b < bodies_.size(); ++b) {
    if (!cached[b].built) continue;
    std::copy(cached[b].xcm, cached[b].xcm + 3, bodies_[b].xcm);
    link_geometry(ctx, static_cast<int>(b), nbr);
    cache_[b].built = true;
  }
  stats_ = stats;
  covered_.clear();
  spheres_ = std::move(current_spheres);
  bodies_ = std::move(current_bodies);
}

bool ParticleCoupling::prepare_geometry(FluidContext &ctx) {
  size_for(ctx.lattice);
  const auto t0 = Clock::now();
  select_bodies(ctx);
  timing_.cache += seconds_since(t0);
  selected_ = true;
  return !dirty_.empty();
}

namespace {
// The layers first..last (0 = the ghost layer, 1 = the boundary layer, 2 =
// the one inside it, ...) of face f (2d + s) of this rank's block, padded by
// the ghost layer in the other dimensions, as a box [lo[3], hi[3]] in the
// global node index space.
void face_slab(const Lattice &lat, int f, int first, int last, double box[6]) {
  const int n[3] = {lat.nx(), lat.ny(), lat.nz()};
  for (int e = 0; e < 3; ++e) {
    box[e] = lat.offset(e) - 1.0;
    box[3 + e] = lat.offset(e) + n[e] + 0.0;
  }
  const int d = f / 2;
  if (f % 2 == 0) {
    box[d] = lat.offset(d) - 1.0 + first;
    box[3 + d] = lat.offset(d) - 1.0 + last;
  } else {
    box[d] = lat.offset(d) + n[d] + 0.0 - last;
    box[3 + d] = lat.offset(d) + n[d] + 0.0 - first;
  }
}
}  // namespace

// Every node a moved body covers, uncovers or refills (and every node its
// rebuilt neighbours claim from it) lies in its old or new box; a refill
// reads the nodes next to the refilled one. Such a node in the boundary layer
// of a copied face changes the neighbour's ghost copy; one next to it reads
// the ghost layer. Two nodes of margin cover both.
bool ParticleCoupling::changes_reach_halo(const FluidContext &ctx) const {
  const Lattice &lat = ctx.lattice;
  double length[3];
  ctx.global_length(length);
  for (int f = 0; f < 6; ++f) {
    if (!ctx.ghost_copy[f]) continue;
    double layer[6];  // the face's ghost and boundary layers
    face_slab(lat, f, 0, 1, layer);
    for (std::size_t k = 0; k < moved_boxes_.size(); k += 6)
      if (boxes_meet(&moved_boxes_[k], layer, 2.0 + 1e-9, ctx.periodic, length)) return true;
  }
  return false;
}

void ParticleCoupling::mark_changed_wall_rows(FluidContext &ctx) const {
  Lattice &lat = ctx.lattice;
  const int n[3] = {lat.nx(), lat.ny(), lat.nz()};
  const int off[3] = {lat.offset(0), lat.offset(1), lat.offset(2)};
  double length[3];
  ctx.global_length(length);
  constexpr double kMargin = 2.0;
  for (const WallCapture &c : lat.wall_captures()) {
    const int d = c.face / 2, e = d == 1 ? 2 : 1;  // normal, row index b's dimension
    double layers[6];  // the capture's two layers: the boundary layer and the one inside it
    face_slab(lat, c.face, 1, 2, layers);
    for (std::size_t k = 0; k < moved_boxes_.size(); k += 6) {
      const double *box = &moved_boxes_[k];
      if (!boxes_meet(box, layers, kMargin + 1e-9, ctx.periodic, length)) continue;
      // the rows of the box's range along b, at every periodic image
      const int kmax = ctx.periodic[e] ? 1 : 0;
      for (int im = -kmax; im <= kmax; ++im) {
        const double lo = box[e] + im * length[e] - kMargin - off[e], hi = box[3 + e] + im * length[e] + kMargin - off[e];
        if (hi < 0.0 || lo > n[e] - 1.0) continue;
        lat.invalidate_wall_capture_rows(c.face, static_cast<int>(std::floor(lo)), static_cast<int>(std::ceil(hi)));
      }
    }
  }
}

void ParticleCoupling::update_geometry(FluidContext &ctx) {
  Lattice &lat = ctx.lattice;
  size_for(lat);
  stats_.links = stats_.fallbacks = stats_.covered = stats_.uncovered = 0;
  stats_.mass_created = stats_.mass_destroyed = 0.0;

  auto t0 = Clock::now();
  if (!selected_) select_bodies(ctx);
  selected_ = false;
  timing_.cache += seconds_since(t0);
  const std::size_t nb = cache_.size();
  force_.assign(3 * nb, 0.0);
  torque_.assign(3 * nb, 0.0);
  t0 = Clock::now();
  build_instances(ctx);
  flag(ctx);
  timing_.flag += seconds_since(t0);
  t0 = Clock::now();
  refill(ctx);
  // owner_prev_ = owner_ again (they differ only at the cells of rebuilt bodies)
  for (const int b : dirty_) {
    for (const SolidCell &s : cache_[b].cells_prev) owner_prev_[s.c] = owner_[s.c];
    for (const SolidCell &s : cache_[b].cells) owner_prev_[s.c] = owner_[s.c];
  }
  if (!dirty_.empty()) mark_changed_wall_rows(ctx);
  timing_.refill += seconds_since(t0);
  geometry_done_ = true;
}

void ParticleCoupling::before_collide(FluidContext &ctx) {
  if (!geometry_done_) update_geometry(ctx);  // caller without a phase 1 (no second halo)
  geometry_done_ = false;
  const auto t0 = Clock::now();
  links(ctx);
  if (mass_removed_globally()) {
    // the mass the links added this step, taken off every fluid node of the box alike
    double v[2] = {link_excess_, static_cast<double>(fluid_nodes(ctx.lattice))};
    if (sum_over_ranks_) sum_over_ranks_(v, 2);
    if (v[1] > 0.0) {
      if (ctx.sweep_follows)
        ctx.rest_removal += v[0] / v[1];  // the sweep takes it off as it reads the rest populations
      else
        remove_mass_uniformly(ctx.lattice, v[0] / v[1]);
    }
  }
  timing_.links += seconds_since(t0);
  ++timing_.steps;

  long long ns = 0;
  for (const BodyCache &bc : cache_) ns += bc.owned_cells;
  stats_.solid_nodes = ns;
  stats_.total_links += stats_.links;
  stats_.total_fallbacks += stats_.fallbacks;
  stats_.total_mass_change += stats_.mass_created - stats_.mass_destroyed;
}

}  // namespace coupling
}  // namespace lbm
