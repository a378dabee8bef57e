// Storage of one rank's block of the D3Q19 lattice: populations, node types,
// indexing. Shared by the collision/streaming kernel, the box-face boundaries,
// the MPI halo exchange, the particle coupling and the I/O; none of them owns
// the data layout but this file.
//
// Layout (structure of arrays, "pull" A-B scheme):
//   * the block owns nx*ny*nz nodes; one ghost layer surrounds it, so padded
//     extents are (nx+2)*(ny+2)*(nz+2); x runs fastest;
//   * cell index c = ((z+1)*(ny+2) + (y+1))*(nx+2) + (x+1) for local node
//     coordinates x in [-1, nx], y in [-1, ny], z in [-1, nz];
//   * populations f[i*cell_count + c] for direction i (contiguous per
//     direction, so the kernel's loads and stores are unit-stride in x);
//   * `src` holds POST-COLLISION populations of the previous step. A step is:
//       1. halo exchange / periodic copy fills ghost cells of src;
//       2. box-face walls and particle links write, for every link from a
//          fluid node x across a boundary in direction i, the value that x will
//          pull into src[i][x - c_i] (a slot no fluid node owns, so writes never
//          conflict);
//       3. the fused kernel pulls f_i(x) = src[i][x - c_i], collides, writes
//          dst[i][x] for fluid nodes only; then src and dst are swapped.
//
// Physical placement: lattice node (x, y, z) of the global lattice sits at the
// cell centre  box_lo + (index + 0.5) * dx, so a box of length L holds L/dx
// nodes and walls placed at the box faces are exactly half-way between the
// last node and the ghost layer (half-way bounce-back).
#pragma once

#include <cstddef>
#include <cstdint>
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

class Lattice {
 public:
  Lattice() = default;
  // nx, ny, nz: owned nodes of this block; offset: global index of owned node
  // (0,0,0). Initialises all populations to rest equilibrium at density rho0
  // and all owned nodes to kFluid, ghosts to kGhost.
  Lattice(int nx, int ny, int nz, const int offset[3], double rho0 = 1.0);

  int nx() const { return nx_; }
  int ny() const { return ny_; }
  int nz() const { return nz_; }
  int offset(int d) const { return offset_[d]; }
  std::size_t cell_count() const { return cell_count_; }  // padded cells
  std::size_t stride_y() const { return static_cast<std::size_t>(nx_ + 2); }
  std::size_t stride_z() const { return static_cast<std::size_t>(nx_ + 2) * (ny_ + 2); }

  // Cell index of local node (x, y, z), ghost layer included (-1..n).
  std::size_t cell(int x, int y, int z) const {
    return (static_cast<std::size_t>(z + 1) * (ny_ + 2) + static_cast<std::size_t>(y + 1)) * (nx_ + 2) +
           static_cast<std::size_t>(x + 1);
  }
  // Signed offset in cells of the neighbour in direction i: cell(x+c_i) - cell(x).
  std::ptrdiff_t neighbour_offset(int i) const { return neighbour_offset_[i]; }

  double *src() { return src_.data(); }
  const double *src() const { return src_.data(); }
  double *dst() { return dst_.data(); }
  const double *dst() const { return dst_.data(); }
  double &src(int i, std::size_t c) { return src_[static_cast<std::size_t>(i) * cell_count_ + c]; }
  double src(int i, std::size_t c) const { return src_[static_cast<std::size_t>(i) * cell_count_ + c]; }
  void swap_buffers() { src_.swap(dst_); }

  std::uint8_t *node_type() { return node_type_.data(); }
  const std::uint8_t *node_type() const { return node_type_.data(); }
  std::uint8_t &node_type(std::size_t c) { return node_type_[c]; }
  std::uint8_t node_type(std::size_t c) const { return node_type_[c]; }

  // Density and velocity of cell c from the post-collision populations in src.
  // Guo et al. (2002): the collision uses u = (sum_i f_i c_i + F/2)/rho with the
  // PRE-collision f; the collision adds exactly F to the momentum, so in terms
  // of the POST-collision populations held in src this is
  //   u = (sum_i f*_i c_i - F/2) / rho,
  // which is what moments() returns (the velocity of the last collision).
  // force may be nullptr (no body force).
  void moments(std::size_t c, const double force[3], double &rho, double u[3]) const;

  // Set cell c to the equilibrium at (rho, u) in src (used for initial
  // conditions and for refilling uncovered nodes).
  void set_equilibrium(std::size_t c, double rho, const double u[3]);

 private:
  int nx_ = 0, ny_ = 0, nz_ = 0;
  int offset_[3] = {0, 0, 0};
  std::size_t cell_count_ = 0;
  std::ptrdiff_t neighbour_offset_[kQ] = {};
  std::vector<double, HugePageAllocator<double>> src_;  // post-collision populations, previous step
  std::vector<double, HugePageAllocator<double>> dst_;  // populations being written this step
  std::vector<std::uint8_t, HugePageAllocator<std::uint8_t>> node_type_;  // NodeType per cell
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
