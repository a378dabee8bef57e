// Block decomposition of the global D3Q19 lattice over MPI ranks, following
// LIGGGHTS's own processor grid (comm->procgrid, comm->myloc) and sub-domain
// bounds (domain->sublo/subhi), so that every rank's lattice block covers
// exactly the particles it owns.
//
// Ownership rule: global node k of dimension d sits at the cell centre
//   x_k = box_lo[d] + (k + 1/2) dx
// (see lbm_lattice.h) and belongs to the rank whose half-open sub-domain
// [sub_lo[d], sub_hi[d]) contains x_k. The comparison is done in lattice units
// with a tolerance of 1e-9 node spacings (relative to the box length in nodes),
// so a centre that falls on a sub-domain bound up to round-off goes to the
// upper rank, consistently on both sides: LIGGGHTS computes sub_hi of one rank
// and sub_lo of the next from the same split fraction, hence bitwise equal.
// The first/last rank along a dimension always start at node 0 / end at node
// N-1 (the box bounds are never trusted to round-off).
//
// decompose_block is COLLECTIVE over `world` (one MPI_Allgather): every rank
// learns every rank's grid location, offset and extent, checks that the blocks
// tile the global lattice, and builds the neighbour map. All ranks throw the
// same std::runtime_error if anything is wrong (a rank owning zero nodes in a
// dimension, inconsistent grids, overlapping or missing nodes), so no rank is
// left waiting in a later collective.
#pragma once

#include <mpi.h>

#include <string>
#include <vector>

namespace lbm {

struct BlockDecomposition {
  int global_nodes[3] = {0, 0, 0};  // nodes of the whole lattice per dimension
  int local_nodes[3] = {0, 0, 0};   // nodes owned by this rank (nx, ny, nz of its Lattice)
  int offset[3] = {0, 0, 0};        // global index of this rank's owned node (0,0,0)
  int proc_grid[3] = {1, 1, 1};     // ranks per dimension (LIGGGHTS comm->procgrid)
  int my_loc[3] = {0, 0, 0};        // this rank's position in the grid (comm->myloc)
  bool periodic[3] = {false, false, false};
  // Rank of the neighbouring block below (0) / above (1) along each dimension;
  // the periodic image across the box for periodic dimensions (possibly this
  // rank itself when proc_grid[d] == 1), MPI_PROC_NULL on a non-periodic
  // global face.
  int neighbour_rank[3][2] = {{MPI_PROC_NULL, MPI_PROC_NULL},
                              {MPI_PROC_NULL, MPI_PROC_NULL},
                              {MPI_PROC_NULL, MPI_PROC_NULL}};
  // Face f = 2*d + side (0 = x lo, 1 = x hi, ..., 5 = z hi) of this block lies
  // on the global box face. Purely geometric: true on a periodic dimension
  // too (the face types, kPeriodic there, decide what happens at it). This is
  // the array apply_face_boundaries/mark_wall_ghosts expect.
  bool is_global_face[6] = {false, false, false, false, false, false};
  MPI_Comm comm = MPI_COMM_NULL;    // the communicator given (not duplicated, not owned)
  int rank = 0;                     // this rank in comm
  int nranks = 1;                   // size of comm

  // Every rank's block, indexed by rank in comm: all_offset[3*r + d],
  // all_local_nodes[3*r + d], all_loc[3*r + d]. Used by the VTK index file and
  // by gathers.
  std::vector<int> all_offset;
  std::vector<int> all_local_nodes;
  std::vector<int> all_loc;

  long long local_node_count() const {
    return static_cast<long long>(local_nodes[0]) * local_nodes[1] * local_nodes[2];
  }
  long long global_node_count() const {
    return static_cast<long long>(global_nodes[0]) * global_nodes[1] * global_nodes[2];
  }
};

// Build this rank's block. Arguments are LIGGGHTS's, in SI units:
//   global_nodes: lattice nodes per dimension (box length / dx, rounded);
//   box_lo, dx:   domain->boxlo and the lattice spacing;
//   sub_lo/hi:    domain->sublo / domain->subhi of this rank;
//   proc_grid, my_loc: comm->procgrid, comm->myloc;
//   periodic:     domain->periodicity (as bools);
//   world:        LIGGGHTS's world communicator;
//   procneigh:    optional comm->procneigh; if given, it is checked against the
//                 map built from the gathered grid locations (for interior and
//                 periodic neighbours) and a mismatch throws.
// Collective over world; throws std::runtime_error on all ranks on error.
BlockDecomposition decompose_block(const int global_nodes[3], const double box_lo[3], double dx,
                                   const double sub_lo[3], const double sub_hi[3], const int proc_grid[3],
                                   const int my_loc[3], const bool periodic[3], MPI_Comm world,
                                   const int (*procneigh)[2] = nullptr);

// Convenience for tests and stand-alone drivers: an even split of the global
// lattice over proc_grid (LIGGGHTS's uniform split, sub-domain bounds
// box_lo + L * loc / P), with my_loc derived from the rank in world as
// LIGGGHTS's default (MPI_Cart_create, reorder off) mapping does: the last
// dimension runs fastest, rank = (lx * Py + ly) * Pz + lz.
// Collective; throws if proc_grid does not match the size of world.
BlockDecomposition decompose_uniform(const int global_nodes[3], const int proc_grid[3], const bool periodic[3],
                                     MPI_Comm world);

}  // namespace lbm
