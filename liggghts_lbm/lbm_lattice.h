// Storage of one rank's block of the D3Q19 lattice: populations, node types,
// indexing. Shared by the collision/streaming kernel, the box-face boundaries,
// the MPI halo exchange, the particle coupling and the I/O; none of them owns
// the data layout but this file.
//
// Layout: structure of arrays, ONE population array, in-place "AA" streaming
// (Bailey et al. 2009; as in lbmpy's advanced_streaming and, in its esoteric
// variant, FluidX3D):
//   * the block owns nx*ny*nz nodes; one ghost layer surrounds it, so padded
//     extents are (nx+2)*(ny+2)*(nz+2); x runs fastest;
//   * cell index c = ((z+1)*(ny+2) + (y+1))*(nx+2) + (x+1) for local node
//     coordinates x in [-1, nx], y in [-1, ny], z in [-1, nz];
//   * slot A[i][c] = data[i*cell_count + c] (contiguous per direction, so the
//     kernel's loads and stores are unit-stride in x);
//   * stored values are shifted by the rest equilibrium, A = f - w_i rho0 with
//     rho0 = 1 (Lehmann et al. 2022, FluidX3D "DDF shifting"), so that single
//     precision storage keeps the digits of the density and velocity
//     deviations; post()/set_post() add/subtract the shift.
//
// Phases. Between two steps the lattice is in one of two phases, which say
// where the post-collision population f*_j(x) of the last step lives and
// where the next collision at x reads its pre-collision f_i(x):
//                         post slot of f*_j(x)      pull slot of f_i(x)
//   phase 0 (even steps):  A[j][x + c_j]             A[i][x]
//   phase 1 (odd steps):   A[opp(j)][x]              A[opp(i)][x - c_i]
// In both, pull_index(i, x) == post_index(i, x - c_i): streaming is implicit.
// A phase-0 sweep reads A[i][x] and writes A[opp(i)][x] (purely local); a
// phase-1 sweep reads A[opp(i)][x - c_i] and writes A[i][x + c_i] (the same
// slots). Each sweep flips the phase. A step is:
//   1. halo exchange / periodic copy (lbm_halo.h): phase 1 copies owned
//      boundary layers into the neighbours' ghost layers; phase 0 sends what
//      the odd sweep wrote into the ghost layer back to the owning neighbour;
//   2. box-face walls and particle links write, for every link from a fluid
//      node x across a boundary in direction i, the value x will read into
//      pull_index(i, x) (a slot no fluid node streams into, so writes never
//      conflict);
//   3. the fused kernel collides every fluid node in place and flips the phase.
//
// Ghost cells in phase 0: post_index(j, g) of a ghost cell g lies outside the
// padded block for outward c_j, so a ghost cell's 19 post-collision values
// are not in A. The full halo (HaloMode::kAll) copies them into a side store
// (ghost posts, 19 doubles per ghost cell); post_any() and moments() read it.
//
// Physical placement: lattice node (x, y, z) of the global lattice sits at the
// cell centre  box_lo + (index + 0.5) * dx, so a box of length L holds L/dx
// nodes and walls placed at the box faces are exactly half-way between the
// last node and the ghost layer (half-way bounce-back).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "lbm_d3q19.h"
#include "lbm_memory.h"

namespace lbm {

// What a lattice node is. Only kFluid nodes are collided and streamed.
enum NodeType : std::uint8_t {
  kFluid = 0,   // ordinary fluid node
  kSolid = 1,   // inside a particle (covered by a moving solid)
  kWall = 2,    // outside the fluid domain behind a box-face wall
  kGhost = 3,   // ghost-layer copy of a neighbour's (or periodic image's) fluid node
};

// Storage precision of the populations (arithmetic is always double).
enum class Precision { kDouble, kSingle };

// Density and wall velocity of the first fluid layer next to a Navier-slip or
// moving box face whose rows run along x (a y or z face), taken by the kernel
// (lbm_collision.cpp) right after it has swept the face's second layer, while
// those rows are still in cache, and used by the walls of the next step
// (lbm_boundary.cpp) instead of re-reading 2 x 19 population rows per face
// node. The values are those the walls would compute (the same moments of
// the same post values, the same Navier rule), bit for bit.
struct WallCapture {
  int face = 2;                // 2..5: y lo, y hi, z lo, z hi
  bool navier = false;         // Navier slip (wall velocity fitted) or moving wall (rho only)
  double slip_length = 0.0;    // Navier: lattice units
  double magic = 3.0 / 16.0;   // Navier: bounce-back magic parameter (FaceBoundary)
  // per node of the face, index b * nx + x with b the face's other tangential
  // coordinate (z for a y face, y for a z face)
  std::vector<double> rho;     // density of layer 1
  std::vector<double> uw_x;    // Navier: wall velocity along x
  std::vector<double> uw_t;    // Navier: wall velocity along the other tangential axis
  double wall_velocity[3] = {0.0, 0.0, 0.0};  // moving wall: its velocity (FaceBoundary)
  // Fused walls: the kernel also writes, right after the capture, the face's
  // links (the walls' rule, ladd_bounce_row in lbm_boundary.h) of the nodes
  // x = 1..nx-2 of rows b = 1..n_b-2, whose slots no halo pass touches; the
  // walls then do only the ends of a valid row (and every stale row). Saves
  // the walls' second pass over those rows (docs/performance.md).
  bool fuse_interior = true;
  // per row b: 1 when a node of its layers changed since the sweep (the walls
  // then compute that row themselves); the sweep clears them
  std::vector<unsigned char> row_stale;
  bool row_valid(int b) const { return row_stale.empty() || row_stale[static_cast<std::size_t>(b)] == 0; }
};

class Lattice {
 public:
  Lattice() = default;
  // nx, ny, nz: owned nodes of this block; offset: global index of owned node
  // (0,0,0). Initialises all populations to rest equilibrium at density rho0
  // and all owned nodes to kFluid, ghosts to kGhost; phase 0.
  Lattice(int nx, int ny, int nz, const int offset[3], double rho0 = 1.0, Precision precision = Precision::kDouble);

  int nx() const { return nx_; }
  int ny() const { return ny_; }
  int nz() const { return nz_; }
  int offset(int d) const { return offset_[d]; }
  std::size_t cell_count() const { return cell_count_; }  // padded cells
  std::size_t stride_y() const { return static_cast<std::size_t>(nx_ + 2); }
  std::size_t stride_z() const { return static_cast<std::size_t>(nx_ + 2) * (ny_ + 2); }
  Precision precision() const { return precision_; }
  bool single() const { return precision_ == Precision::kSingle; }

  // Cell index of local node (x, y, z), ghost layer included (-1..n).
  std::size_t cell(int x, int y, int z) const {
    return (static_cast<std::size_t>(z + 1) * (ny_ + 2) + static_cast<std::size_t>(y + 1)) * (nx_ + 2) +
           static_cast<std::size_t>(x + 1);
  }
  // Local coordinates of cell c (inverse of cell()).
  void coords(std::size_t c, int xyz[3]) const {
    const std::size_t sx = nx_ + 2, sy = ny_ + 2;
    xyz[0] = static_cast<int>(c % sx) - 1;
    xyz[1] = static_cast<int>((c / sx) % sy) - 1;
    xyz[2] = static_cast<int>(c / (sx * sy)) - 1;
  }
  bool in_ghost_layer(const int x[3]) const {
    return x[0] < 0 || x[1] < 0 || x[2] < 0 || x[0] >= nx_ || x[1] >= ny_ || x[2] >= nz_;
  }
  bool in_ghost_layer(std::size_t c) const {
    int x[3];
    coords(c, x);
    return in_ghost_layer(x);
  }
  // Signed offset in cells of the neighbour in direction i: cell(x+c_i) - cell(x).
  std::ptrdiff_t neighbour_offset(int i) const { return neighbour_offset_[i]; }

  // ---- phases (see the file comment)
  int phase() const { return phase_; }
  void flip_phase() {
    phase_ ^= 1;
    ghost_posts_valid_ = false;
  }
  void set_phase(int p) {
    phase_ = p & 1;
    ghost_posts_valid_ = false;
    wall_capture_valid_ = false;
  }
  // Index into the population array of f*_j(c), the post-collision value of
  // the last step. Valid for owned cells in both phases and for ghost cells
  // in phase 1 (there use post_any()).
  std::size_t post_index(int j, std::size_t c) const {
    return phase_ == 0 ? static_cast<std::size_t>(j) * cell_count_ + c + neighbour_offset_[j]
                       : static_cast<std::size_t>(kOpposite[j]) * cell_count_ + c;
  }
  // Index of the slot the next collision at c reads f_i(c) from.
  std::size_t pull_index(int i, std::size_t c) const {
    return phase_ == 0 ? static_cast<std::size_t>(i) * cell_count_ + c
                       : static_cast<std::size_t>(kOpposite[i]) * cell_count_ + c - neighbour_offset_[i];
  }

  // ---- stored (shifted) values, any precision
  double raw(std::size_t k) const { return single() ? static_cast<double>(f32_[k]) : f64_[k]; }
  void set_raw(std::size_t k, double v) {
    if (single())
      f32_[k] = static_cast<float>(v);
    else
      f64_[k] = v;
  }
  // Copy a stored value (bit-exact, no shift round trip: bounce-back between
  // directions of equal weight).
  void copy_raw(std::size_t to, std::size_t from) {
    if (single())
      f32_[to] = f32_[from];
    else
      f64_[to] = f64_[from];
  }
  void add_raw(std::size_t k, double v) { set_raw(k, raw(k) + v); }
  // Typed pointer to the population array: f(double *) or f(float *).
  template <class F>
  decltype(auto) with_data(F &&f) {
    if (single()) return f(f32_.data());
    return f(f64_.data());
  }
  template <class F>
  decltype(auto) with_data(F &&f) const {
    if (single()) return f(static_cast<const float *>(f32_.data()));
    return f(static_cast<const double *>(f64_.data()));
  }
  // Address of slot k (prefetching).
  const void *slot_address(std::size_t k) const {
    return single() ? static_cast<const void *>(f32_.data() + k) : static_cast<const void *>(f64_.data() + k);
  }
  std::size_t population_bytes() const { return (single() ? sizeof(float) : sizeof(double)) * kQ * cell_count_; }

  // ---- unshifted population values
  double post(int j, std::size_t c) const { return raw(post_index(j, c)) + kWeight[j]; }
  void set_post(int j, std::size_t c, double f) {
    set_raw(post_index(j, c), f - kWeight[j]);
    wall_capture_valid_ = false;
  }
  void set_pull(int i, std::size_t c, double f) { set_raw(pull_index(i, c), f - kWeight[i]); }
  // what the sweep will read as direction i at c (between the walls and the sweep: what they wrote)
  double pull(int i, std::size_t c) const { return raw(pull_index(i, c)) + kWeight[i]; }
  // post() of any cell, ghost cells in phase 0 from the ghost-post store
  // (filled by the full halo exchange; throws std::logic_error if it is not
  // current).
  double post_any(int j, std::size_t c) const {
    if (phase_ == 1 || node_type_[c] != kGhost) return post(j, c);
    return ghost_post(c)[j];
  }

  std::uint8_t *node_type() { return node_type_.data(); }
  const std::uint8_t *node_type() const { return node_type_.data(); }
  std::uint8_t &node_type(std::size_t c) { return node_type_[c]; }
  std::uint8_t node_type(std::size_t c) const { return node_type_[c]; }

  // Density and velocity of cell c from its post-collision populations
  // (post_any). Guo et al. (2002): the collision uses u = (sum_i f_i c_i + F/2)/rho
  // with the PRE-collision f; the collision adds exactly F to the momentum, so
  // in terms of the POST-collision populations this is
  //   u = (sum_i f*_i c_i - F/2) / rho,
  // which is what moments() returns (the velocity of the last collision).
  // force may be nullptr (no body force).
  void moments(std::size_t c, const double force[3], double &rho, double u[3]) const;

  // Set the post-collision populations of cell c to the equilibrium at
  // (rho, u) (initial conditions, refilling uncovered nodes). Ghost cells are
  // left alone (the halo fills them from their owners).
  void set_equilibrium(std::size_t c, double rho, const double u[3]);

  // ---- ghost posts (phase 0, see the file comment)
  // Store of the 19 post values of every ghost cell: 6 slabs, one per block
  // face, each spanning the padded extents of the other two dimensions; a
  // ghost cell lives in the slab of the highest dimension in which it is a
  // ghost (the dimension whose halo pass delivered it last).
  double *ghost_post_slot(std::size_t c);
  double *ghost_post_slot(const int x[3]);  // the same, by local coordinates
  const double *ghost_post(std::size_t c) const;
  void set_ghost_posts_valid(bool v) { ghost_posts_valid_ = v; }

  // ---- wall captures (WallCapture): registered once by the solver; filled
  // by every sweep, which then marks them valid. Valid means: the post values
  // and node types are those of the last sweep. set_post(), set_equilibrium()
  // and set_phase() clear it; code that changes post values or node types
  // otherwise (raw writes through with_data() or node_type(), restart data)
  // must call invalidate_wall_captures(). Writes to pull slots (walls, links,
  // halo) leave it valid.
  void add_wall_capture(const WallCapture &c);
  std::vector<WallCapture> &wall_captures() { return wall_captures_; }
  const WallCapture *wall_capture(int face) const {
    if (!wall_capture_valid_) return nullptr;
    for (const WallCapture &c : wall_captures_)
      if (c.face == face) return &c;
    return nullptr;
  }
  void set_wall_captures_valid() {
    wall_capture_valid_ = !wall_captures_.empty();
    for (WallCapture &c : wall_captures_) std::fill(c.row_stale.begin(), c.row_stale.end(), 0);
  }
  void invalidate_wall_captures() { wall_capture_valid_ = false; }
  // Rows [b_lo, b_hi] of face `face`'s capture (b: z for a y face, y for a z
  // face; clamped to the block) changed: the walls recompute those rows only.
  void invalidate_wall_capture_rows(int face, int b_lo, int b_hi) {
    for (WallCapture &c : wall_captures_) {
      if (c.face != face) continue;
      const int nb = static_cast<int>(c.row_stale.size());
      for (int b = std::max(b_lo, 0); b <= std::min(b_hi, nb - 1); ++b) c.row_stale[static_cast<std::size_t>(b)] = 1;
    }
  }

 private:
  std::size_t ghost_slab_offset(const int x[3]) const;

  int nx_ = 0, ny_ = 0, nz_ = 0;
  int offset_[3] = {0, 0, 0};
  std::size_t cell_count_ = 0;
  std::ptrdiff_t neighbour_offset_[kQ] = {};
  Precision precision_ = Precision::kDouble;
  int phase_ = 0;
  std::vector<double, HugePageAllocator<double>> f64_;  // populations (double storage)
  std::vector<float, HugePageAllocator<float>> f32_;    // populations (single storage)
  std::vector<std::uint8_t, HugePageAllocator<std::uint8_t>> node_type_;  // NodeType per cell
  std::vector<double> ghost_posts_;                      // allocated on first use
  std::size_t slab_base_[6] = {};
  bool ghost_posts_valid_ = false;
  std::vector<WallCapture> wall_captures_;
  bool wall_capture_valid_ = false;
};

// Output helper (not for the hot loop): rho and u (as moments()) of every owned
// node, x fastest, arrays of nx*ny*nz; non-fluid nodes get rho = 0, u = 0.
// Any output pointer may be nullptr; force may be nullptr.
void compute_macroscopic(const Lattice &lattice, const double force[3], double *rho, double *ux, double *uy,
                         double *uz);

// Density and velocity u = (sum c_i f*_i - F/2)/rho of the m consecutive nodes
// of a row from their post-collision values, A + post[i] + base being node 0's
// post slot of direction i (typed array, T = float or double; force may be
// nullptr). The additions run in the order of Lattice::moments() (i = 0..18)
// with the terms c_i = 0 left out (adding c_i f_i = +-0 changes no sum; the
// products by +-1 are exact), so the values are those of Lattice::moments()
// bit for bit. One loop over the nodes with the 19 rows as restrict pointers,
// which the compiler vectorises along x with the four sums in registers.
template <class T>
inline void row_velocity(const T *A, const std::ptrdiff_t *post, std::ptrdiff_t base, int m, const double *force,
                         double *__restrict rho, double *__restrict ux, double *__restrict uy,
                         double *__restrict uz) {
  const T *__restrict p0 = A + (post[0] + base), *__restrict p1 = A + (post[1] + base);
  const T *__restrict p2 = A + (post[2] + base), *__restrict p3 = A + (post[3] + base);
  const T *__restrict p4 = A + (post[4] + base), *__restrict p5 = A + (post[5] + base);
  const T *__restrict p6 = A + (post[6] + base), *__restrict p7 = A + (post[7] + base);
  const T *__restrict p8 = A + (post[8] + base), *__restrict p9 = A + (post[9] + base);
  const T *__restrict p10 = A + (post[10] + base), *__restrict p11 = A + (post[11] + base);
  const T *__restrict p12 = A + (post[12] + base), *__restrict p13 = A + (post[13] + base);
  const T *__restrict p14 = A + (post[14] + base), *__restrict p15 = A + (post[15] + base);
  const T *__restrict p16 = A + (post[16] + base), *__restrict p17 = A + (post[17] + base);
  const T *__restrict p18 = A + (post[18] + base);
  const double fx = force ? 0.5 * force[0] : 0.0, fy = force ? 0.5 * force[1] : 0.0;
  const double fz = force ? 0.5 * force[2] : 0.0;
  static_assert(kCx[1] == 1 && kCx[2] == -1 && kCy[3] == 1 && kCy[4] == -1 && kCz[5] == 1 && kCz[6] == -1 &&
                    kCx[7] == 1 && kCy[7] == 1 && kCx[8] == -1 && kCy[8] == -1 && kCx[9] == 1 && kCz[9] == 1 &&
                    kCx[10] == -1 && kCz[10] == -1 && kCx[11] == 1 && kCz[11] == -1 && kCx[12] == -1 &&
                    kCz[12] == 1 && kCy[13] == 1 && kCz[13] == 1 && kCy[14] == -1 && kCz[14] == -1 &&
                    kCx[15] == 1 && kCy[15] == -1 && kCx[16] == -1 && kCy[16] == 1 && kCy[17] == 1 &&
                    kCz[17] == -1 && kCy[18] == -1 && kCz[18] == 1,
                "the sums below spell out the D3Q19 velocities of lbm_d3q19.h");
#pragma GCC ivdep
  for (int x = 0; x < m; ++x) {
    const double f0 = double(p0[x]) + kWeight[0], f1 = double(p1[x]) + kWeight[1];
    const double f2 = double(p2[x]) + kWeight[2], f3 = double(p3[x]) + kWeight[3];
    const double f4 = double(p4[x]) + kWeight[4], f5 = double(p5[x]) + kWeight[5];
    const double f6 = double(p6[x]) + kWeight[6], f7 = double(p7[x]) + kWeight[7];
    const double f8 = double(p8[x]) + kWeight[8], f9 = double(p9[x]) + kWeight[9];
    const double f10 = double(p10[x]) + kWeight[10], f11 = double(p11[x]) + kWeight[11];
    const double f12 = double(p12[x]) + kWeight[12], f13 = double(p13[x]) + kWeight[13];
    const double f14 = double(p14[x]) + kWeight[14], f15 = double(p15[x]) + kWeight[15];
    const double f16 = double(p16[x]) + kWeight[16], f17 = double(p17[x]) + kWeight[17];
    const double f18 = double(p18[x]) + kWeight[18];
    double r = f0;
    r += f1, r += f2, r += f3, r += f4, r += f5, r += f6, r += f7, r += f8, r += f9;
    r += f10, r += f11, r += f12, r += f13, r += f14, r += f15, r += f16, r += f17, r += f18;
    double jx = f1, jy = f3, jz = f5;
    jx -= f2, jx += f7, jx -= f8, jx += f9, jx -= f10, jx += f11, jx -= f12, jx += f15, jx -= f16;
    jy -= f4, jy += f7, jy -= f8, jy += f13, jy -= f14, jy -= f15, jy += f16, jy += f17, jy -= f18;
    jz -= f6, jz += f9, jz -= f10, jz -= f11, jz += f12, jz += f13, jz -= f14, jz -= f17, jz += f18;
    if (force) {
      jx -= fx;
      jy -= fy;
      jz -= fz;
    }
    const double inv = 1.0 / r;
    rho[x] = r;
    ux[x] = jx * inv;
    uy[x] = jy * inv;
    uz[x] = jz * inv;
  }
}

// Second-order equilibrium f_i^eq(rho, u) (Qian et al. 1992).
inline double equilibrium(int i, double rho, const double u[3]) {
  const double cu = kCx[i] * u[0] + kCy[i] * u[1] + kCz[i] * u[2];
  const double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
  return kWeight[i] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu);
}

}  // namespace lbm
