// Storage of one rank's D3Q19 block: construction, per-cell moments and
// equilibrium initialisation, the ghost-post store and the output helper
// compute_macroscopic(). See lbm_lattice.h for the layout and the phases.
#include "lbm_lattice.h"

#include <stdexcept>
#include <utility>

namespace lbm {

Lattice::Lattice(int nx, int ny, int nz, const int offset[3], double rho0, Precision precision)
    : nx_(nx), ny_(ny), nz_(nz), precision_(precision) {
  if (nx < 1 || ny < 1 || nz < 1) throw std::invalid_argument("lbm::Lattice: block extents must be >= 1");
  for (int d = 0; d < 3; ++d) offset_[d] = offset ? offset[d] : 0;
  cell_count_ = static_cast<std::size_t>(nx + 2) * static_cast<std::size_t>(ny + 2) * static_cast<std::size_t>(nz + 2);
  const std::ptrdiff_t sy = static_cast<std::ptrdiff_t>(stride_y());
  const std::ptrdiff_t sz = static_cast<std::ptrdiff_t>(stride_z());
  for (int i = 0; i < kQ; ++i) neighbour_offset_[i] = kCx[i] + kCy[i] * sy + kCz[i] * sz;

  // Every slot (ghosts included) starts at rest equilibrium, so every slot is
  // finite even where the kernel never writes (non-fluid nodes). Stored
  // values are f - w_i (lbm_lattice.h): w_i (rho0 - 1).
  const std::size_t n = static_cast<std::size_t>(kQ) * cell_count_;
  if (single())
    f32_.resize(n);
  else
    f64_.resize(n);
  for (int i = 0; i < kQ; ++i) {
    const double g = kWeight[i] * (rho0 - 1.0);
    const std::size_t b = static_cast<std::size_t>(i) * cell_count_;
    for (std::size_t c = 0; c < cell_count_; ++c) set_raw(b + c, g);
  }
  node_type_.assign(cell_count_, static_cast<std::uint8_t>(kGhost));
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) node_type_[cell(x, y, z)] = kFluid;
  // ghost-post slabs: face 2d+s spans the padded extents of the other two dims
  const std::size_t p[3] = {static_cast<std::size_t>(nx + 2), static_cast<std::size_t>(ny + 2),
                            static_cast<std::size_t>(nz + 2)};
  std::size_t base = 0;
  for (int f = 0; f < 6; ++f) {
    slab_base_[f] = base;
    const int d = f / 2;
    base += p[(d + 1) % 3] * p[(d + 2) % 3];
  }
}

std::size_t Lattice::ghost_slab_offset(const int x[3]) const {
  const int n[3] = {nx_, ny_, nz_};
  int d = -1, side = 0;
  for (int e = 2; e >= 0 && d < 0; --e) {
    if (x[e] < 0) d = e, side = 0;
    else if (x[e] >= n[e]) d = e, side = 1;
  }
  if (d < 0) throw std::logic_error("lbm::Lattice: ghost post of an owned cell");
  const int a = (d + 1) % 3, b = (d + 2) % 3;
  const std::size_t pa = static_cast<std::size_t>(n[a] + 2);
  return slab_base_[2 * d + side] + static_cast<std::size_t>(x[b] + 1) * pa + static_cast<std::size_t>(x[a] + 1);
}

double *Lattice::ghost_post_slot(const int x[3]) {
  if (ghost_posts_.empty()) ghost_posts_.assign((slab_base_[5] + slab_base_[5] - slab_base_[4]) * kQ, 0.0);
  return ghost_posts_.data() + ghost_slab_offset(x) * kQ;
}

double *Lattice::ghost_post_slot(std::size_t c) {
  int x[3];
  coords(c, x);
  return ghost_post_slot(x);
}

const double *Lattice::ghost_post(std::size_t c) const {
  if (!ghost_posts_valid_ || ghost_posts_.empty())
    throw std::logic_error(
        "lbm::Lattice: post-collision values of a ghost cell read in phase 0 without a full halo exchange "
        "(HaloMode::kAll) since the last sweep");
  int x[3];
  coords(c, x);
  return ghost_posts_.data() + ghost_slab_offset(x) * kQ;
}

void Lattice::moments(std::size_t c, const double force[3], double &rho, double u[3]) const {
  double f[kQ];
  if (phase_ == 0 && node_type_[c] == kGhost) {
    const double *g = ghost_post(c);
    for (int i = 0; i < kQ; ++i) f[i] = g[i];
  } else {
    for (int i = 0; i < kQ; ++i) f[i] = post(i, c);
  }
  double r = 0.0, jx = 0.0, jy = 0.0, jz = 0.0;
  for (int i = 0; i < kQ; ++i) {
    r += f[i];
    jx += kCx[i] * f[i];
    jy += kCy[i] * f[i];
    jz += kCz[i] * f[i];
  }
  // Post-collision populations: with Guo forcing the collision adds exactly F
  // to the momentum (sum_i c_i f_i* = j + F), so the velocity the collision
  // used, u = (j + F/2)/rho with j the PRE-collision momentum, is
  // (sum_i c_i f_i* - F/2)/rho.
  if (force) {
    jx -= 0.5 * force[0];
    jy -= 0.5 * force[1];
    jz -= 0.5 * force[2];
  }
  rho = r;
  const double inv = 1.0 / r;
  u[0] = jx * inv;
  u[1] = jy * inv;
  u[2] = jz * inv;
}

void Lattice::set_equilibrium(std::size_t c, double rho, const double u[3]) {
  if (in_ghost_layer(c)) return;
  for (int i = 0; i < kQ; ++i) set_post(i, c, equilibrium(i, rho, u));
}

void Lattice::add_wall_capture(const WallCapture &c) {
  if (c.face < 2 || c.face > 5) throw std::invalid_argument("lbm::Lattice: wall captures are for y and z faces");
  const int d = c.face / 2;
  if ((d == 1 ? ny_ : nz_) < (c.navier ? 2 : 1))
    throw std::invalid_argument("lbm::Lattice: a wall capture needs the block's second layer along the normal");
  WallCapture w = c;
  const std::size_t n = static_cast<std::size_t>(nx_) * static_cast<std::size_t>(d == 1 ? nz_ : ny_);
  w.rho.assign(n, 1.0);
  w.uw_x.assign(c.navier ? n : 0, 0.0);
  w.uw_t.assign(c.navier ? n : 0, 0.0);
  w.row_stale.assign(static_cast<std::size_t>(d == 1 ? nz_ : ny_), 0);
  for (WallCapture &old : wall_captures_)
    if (old.face == c.face) {
      old = std::move(w);
      wall_capture_valid_ = false;
      return;
    }
  wall_captures_.push_back(std::move(w));
  wall_capture_valid_ = false;
}

void compute_macroscopic(const Lattice &lattice, const double force[3], double *rho, double *ux, double *uy,
                         double *uz) {
  const int nx = lattice.nx(), ny = lattice.ny(), nz = lattice.nz();
  std::size_t k = 0;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x, ++k) {
        const std::size_t c = lattice.cell(x, y, z);
        double r = 0.0, u[3] = {0.0, 0.0, 0.0};
        if (lattice.node_type(c) == kFluid) lattice.moments(c, force, r, u);
        if (rho) rho[k] = r;
        if (ux) ux[k] = u[0];
        if (uy) uy[k] = u[1];
        if (uz) uz[k] = u[2];
      }
}

}  // namespace lbm
