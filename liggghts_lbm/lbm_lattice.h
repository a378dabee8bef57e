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
  void set_post(int j, std::size_t c, double f) { set_raw(post_index(j, c), f - kWeight[j]); }
  void set_pull(int i, std::size_t c, double f) { set_raw(pull_index(i, c), f - kWeight[i]); }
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
};

// Output helper (not for the hot loop): rho and u (as moments()) of every owned
// node, x fastest, arrays of nx*ny*nz; non-fluid nodes get rho = 0, u = 0.
// Any output pointer may be nullptr; force may be nullptr.
void compute_macroscopic(const Lattice &lattice, const double force[3], double *rho, double *ux, double *uy,
                         double *uz);

// Second-order equilibrium f_i^eq(rho, u) (Qian et al. 1992).
inline double equilibrium(int i, double rho, const double u[3]) {
  const double cu = kCx[i] * u[0] + kCy[i] * u[1] + kCz[i] * u[2];
  const double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
  return kWeight[i] * rho * (1.0 + 3.0 * cu + 4.5 * cu * cu - 1.5 * uu);
}

}  // namespace lbm
