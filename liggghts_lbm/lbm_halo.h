// MPI halo exchange for the D3Q19 lattice: fills the one-cell ghost layer of
// a rank's Lattice block from the neighbouring blocks (and periodic images),
// the parallel generalisation of copy_periodic_ghosts (lbm_boundary.h).
//
// What travels depends on the lattice's phase (lbm_lattice.h, in-place AA
// streaming):
//   phase 1 (post values local, A[opp j][x]): forward, dimension by dimension
//     (x, then y, then z). The pass along d sends the owned boundary layers 0
//     and n_d-1 to the lower/upper neighbour and receives the ghost layers -1
//     and n_d; the layers span the ghost cells of the dimensions already done
//     (< d) and the owned range of the others (> d), so edge and corner
//     ghosts arrive in two/three hops and are exact images;
//   phase 0 (post values streamed, A[j][x + c_j]): reverse. The odd sweep
//     wrote, from owned nodes next to a face, into the ghost layer the values
//     that belong to the neighbour's nodes; each pass (z, then y, then x, whole
//     padded layers) sends them back and stores them in the neighbour's owned
//     layer.
//   * periodic dimension with proc_grid[d] == 1: local copy, no MPI;
//   * neighbour MPI_PROC_NULL (non-periodic global face): the ghost layer is
//     left untouched (box-face walls fill it after the exchange);
//   * otherwise MPI_Irecv/MPI_Isend on persistent packed buffers, sized once
//     at construction: no allocation per step.
// Copies are exact, so a run on any processor grid is bitwise identical to a
// serial run (tested in tests/cpp/mpi_test_halo.cpp).
//
// Which populations (HaloMode):
//   kAll    (default): every ghost cell's 19 post-collision values can be read
//           afterwards (Lattice::post_any, Lattice::moments): in phase 1 all
//           19 slots of every ghost cell, in phase 0 the reverse pass plus a
//           forward copy of the 19 post values of the owned boundary layers
//           into the lattice's ghost-post store. Needed by the Navier-slip fit
//           on a block one node thick along the wall normal and by the
//           particle coupling's refill (density and moments of ghost
//           neighbours).
//   kInward: only what the sweep reads: phase 1 the 5 slots per face that the
//           sweep reads across it, phase 0 the reverse pass; ~4x less traffic.
//
// The exchange uses a duplicate of the decomposition's communicator (its own
// tag space), so it never matches messages of LIGGGHTS's own communication.
// All exchanges are collective over that communicator.
#pragma once

#include <mpi.h>

#include <cstdint>
#include <vector>

#include "lbm_decomposition.h"
#include "lbm_lattice.h"

namespace lbm {

enum class HaloMode { kAll, kInward };

class HaloExchange {
 public:
  // The lattice this exchange will be used with must have the decomposition's
  // local_nodes as (nx, ny, nz); checked (throws std::invalid_argument) at
  // each call.
  explicit HaloExchange(const BlockDecomposition &decomp, HaloMode mode = HaloMode::kAll);
  ~HaloExchange();
  HaloExchange(const HaloExchange &) = delete;
  HaloExchange &operator=(const HaloExchange &) = delete;

  // Step 1 of lbm_lattice.h for the lattice's current phase (see above).
  void exchange(Lattice &lattice);

  // Fill the ghost cells of the node-type array. Ghost cells receive the
  // image's NodeType, except that an image kFluid becomes kGhost (the
  // lattice's convention for ghost copies of fluid nodes); kSolid/kWall
  // images are copied as they are. Call after setting node types (e.g. after
  // particle mapping), before the boundaries are applied.
  void exchange_node_types(Lattice &lattice);

  // Generic field in the lattice's padded cell layout: ncomp components,
  // component k of cell c at field[k * lattice.cell_count() + c]
  // (1 <= ncomp <= 19). All components of every ghost cell are exchanged.
  void exchange_field(const Lattice &lattice, double *field, int ncomp);
  void exchange_field(const Lattice &lattice, std::uint8_t *field, int ncomp);

  HaloMode mode() const { return mode_; }
  const BlockDecomposition &decomposition() const { return decomp_; }

 private:
  template <typename T>
  void run(T *data, std::size_t comp_stride, int ncomp, bool inward, bool fluid_to_ghost);
  template <typename T>
  void run_reverse(T *data, std::size_t stride);
  void exchange_ghost_posts(Lattice &lattice);
  void check(const Lattice &lattice) const;

  BlockDecomposition decomp_;
  HaloMode mode_;
  MPI_Comm comm_ = MPI_COMM_NULL;  // duplicate of decomp_.comm
  int n_[3];                       // owned nodes
  // Per dimension: population lists for the lower/upper ghost layers.
  int out_lo_[3][5];  // directions with c_d = -1 (leave through the lower face)
  int out_hi_[3][5];  // directions with c_d = +1 (leave through the upper face)
  int all_[19];
  // Persistent buffers per dimension and side, in bytes (sized for 19 doubles
  // per layer cell of the largest layer).
  std::vector<unsigned char> send_[3][2], recv_[3][2];
  std::vector<double> post_send_[2], post_recv_[2], post_buf_;  // ghost posts (phase 0, kAll)
};

}  // namespace lbm
