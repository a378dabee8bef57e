#include "lbm_decomposition.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace lbm {

namespace {

// First global node whose centre box_lo + (k+1/2) dx is >= bound (up to a
// tolerance of tol node spacings), clamped to [0, n].
int first_node_at_or_above(double bound, double box_lo, double dx, int n, double tol) {
  const double t = (bound - box_lo) / dx - 0.5;  // bound in node-centre coordinates
  double k = std::ceil(t - tol);
  if (!(k > 0.0)) k = 0.0;  // also catches NaN
  if (k > static_cast<double>(n)) k = static_cast<double>(n);
  return static_cast<int>(k);
}

// Throw the same message on every rank if any rank reports an error.
void collective_check(const std::string &local_error, MPI_Comm comm) {
  int bad = local_error.empty() ? 0 : 1;
  int any_bad = 0;
  MPI_Allreduce(&bad, &any_bad, 1, MPI_INT, MPI_MAX, comm);
  if (!any_bad) return;
  // Lowest failing rank's message goes to everyone.
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  int first = bad ? rank : 1 << 30;
  int first_bad = 0;
  MPI_Allreduce(&first, &first_bad, 1, MPI_INT, MPI_MIN, comm);
  int len = static_cast<int>(local_error.size());
  MPI_Bcast(&len, 1, MPI_INT, first_bad, comm);
  std::string msg(static_cast<std::size_t>(len), ' ');
  if (rank == first_bad) msg = local_error;
  MPI_Bcast(msg.data(), len, MPI_CHAR, first_bad, comm);
  throw std::runtime_error(msg);
}

}  // namespace

BlockDecomposition decompose_block(const int global_nodes[3], const double box_lo[3], double dx,
                                   const double sub_lo[3], const double sub_hi[3], const int proc_grid[3],
                                   const int my_loc[3], const bool periodic[3], MPI_Comm world,
                                   const int (*procneigh)[2]) {
  BlockDecomposition b;
  b.comm = world;
  MPI_Comm_rank(world, &b.rank);
  MPI_Comm_size(world, &b.nranks);

  std::ostringstream err;
  const std::string where = "lbm decomposition (rank " + std::to_string(b.rank) + "): ";
  long long grid_size = 1;
  for (int d = 0; d < 3; ++d) {
    b.global_nodes[d] = global_nodes[d];
    b.proc_grid[d] = proc_grid[d];
    b.my_loc[d] = my_loc[d];
    b.periodic[d] = periodic[d];
    grid_size *= proc_grid[d];
    if (global_nodes[d] < 1) err << where << "global_nodes[" << d << "] = " << global_nodes[d] << " < 1. ";
    if (proc_grid[d] < 1 || my_loc[d] < 0 || my_loc[d] >= proc_grid[d])
      err << where << "bad processor grid location " << my_loc[d] << " of " << proc_grid[d] << " in dim " << d
          << ". ";
  }
  if (!(dx > 0.0) || !std::isfinite(dx)) err << where << "lattice spacing dx = " << dx << " must be > 0. ";
  if (grid_size != b.nranks)
    err << where << "processor grid " << proc_grid[0] << "x" << proc_grid[1] << "x" << proc_grid[2]
        << " does not match " << b.nranks << " ranks. ";

  if (err.str().empty()) {
    for (int d = 0; d < 3; ++d) {
      const int n = global_nodes[d];
      const double tol = 1e-9 * std::max(1, n);
      const int lo = my_loc[d] == 0 ? 0 : first_node_at_or_above(sub_lo[d], box_lo[d], dx, n, tol);
      const int hi =
          my_loc[d] == proc_grid[d] - 1 ? n : first_node_at_or_above(sub_hi[d], box_lo[d], dx, n, tol);
      b.offset[d] = lo;
      b.local_nodes[d] = hi - lo;
      if (hi <= lo) {
        static const char *axis = "xyz";
        err << where << "the sub-domain [" << sub_lo[d] << ", " << sub_hi[d] << ") holds no lattice node along "
            << axis[d] << " (dx = " << dx << ", " << n << " nodes on " << proc_grid[d]
            << " ranks); use fewer processors along " << axis[d] << " (processors command) or a finer lattice. ";
      }
      b.is_global_face[2 * d] = my_loc[d] == 0;
      b.is_global_face[2 * d + 1] = my_loc[d] == proc_grid[d] - 1;
    }
  }
  collective_check(err.str(), world);

  // Gather everyone's block: loc[3], offset[3], local_nodes[3].
  int mine[9];
  for (int d = 0; d < 3; ++d) {
    mine[d] = b.my_loc[d];
    mine[3 + d] = b.offset[d];
    mine[6 + d] = b.local_nodes[d];
  }
  std::vector<int> all(static_cast<std::size_t>(9) * b.nranks);
  MPI_Allgather(mine, 9, MPI_INT, all.data(), 9, MPI_INT, world);
  b.all_loc.resize(3 * static_cast<std::size_t>(b.nranks));
  b.all_offset.resize(b.all_loc.size());
  b.all_local_nodes.resize(b.all_loc.size());
  for (int r = 0; r < b.nranks; ++r)
    for (int d = 0; d < 3; ++d) {
      b.all_loc[3 * r + d] = all[9 * r + d];
      b.all_offset[3 * r + d] = all[9 * r + 3 + d];
      b.all_local_nodes[3 * r + d] = all[9 * r + 6 + d];
    }

  // grid2proc and consistency: each grid cell taken once; along every grid
  // line, the blocks tile [0, N) in order; ranks in a grid slab agree on the
  // extent of that slab.
  const int P1 = proc_grid[1], P2 = proc_grid[2];
  std::vector<int> grid2proc(static_cast<std::size_t>(b.nranks), -1);
  auto gidx = [&](int i, int j, int k) { return (static_cast<std::size_t>(i) * P1 + j) * P2 + k; };
  for (int r = 0; r < b.nranks && err.str().empty(); ++r) {
    const int *l = &b.all_loc[3 * r];
    int &slot = grid2proc[gidx(l[0], l[1], l[2])];
    if (slot >= 0)
      err << "lbm decomposition: ranks " << slot << " and " << r << " claim the same grid location (" << l[0]
          << "," << l[1] << "," << l[2] << "). ";
    else
      slot = r;
  }
  if (err.str().empty()) {
    for (int d = 0; d < 3 && err.str().empty(); ++d) {
      const int P = proc_grid[d];
      // start of slab p along d from rank at (p along d, 0 elsewhere)
      std::vector<int> start(P + 1, 0), count(P, 0);
      for (int p = 0; p < P; ++p) {
        int loc[3] = {0, 0, 0};
        loc[d] = p;
        const int r = grid2proc[gidx(loc[0], loc[1], loc[2])];
        start[p] = b.all_offset[3 * r + d];
        count[p] = b.all_local_nodes[3 * r + d];
      }
      for (int p = 0; p < P; ++p)
        if ((p == 0 && start[0] != 0) || (p > 0 && start[p] != start[p - 1] + count[p - 1]) ||
            (p == P - 1 && start[p] + count[p] != global_nodes[d]))
          err << "lbm decomposition: lattice blocks do not tile the " << global_nodes[d]
              << " nodes along dim " << d << " (slab " << p << " starts at " << start[p] << "). ";
      for (int r = 0; r < b.nranks; ++r) {
        const int p = b.all_loc[3 * r + d];
        if (b.all_offset[3 * r + d] != start[p] || b.all_local_nodes[3 * r + d] != count[p]) {
          err << "lbm decomposition: rank " << r << " disagrees with its grid slab along dim " << d
              << " (sub-domain bounds not aligned across ranks). ";
          break;
        }
      }
    }
  }

  // Neighbours from the map.
  if (err.str().empty()) {
    for (int d = 0; d < 3; ++d)
      for (int side = 0; side < 2; ++side) {
        int loc[3] = {my_loc[0], my_loc[1], my_loc[2]};
        loc[d] += side == 0 ? -1 : 1;
        bool outside = loc[d] < 0 || loc[d] >= proc_grid[d];
        if (outside && !periodic[d]) {
          b.neighbour_rank[d][side] = MPI_PROC_NULL;
          continue;
        }
        loc[d] = (loc[d] + proc_grid[d]) % proc_grid[d];
        b.neighbour_rank[d][side] = grid2proc[gidx(loc[0], loc[1], loc[2])];
        if (procneigh && procneigh[d][side] != b.neighbour_rank[d][side])
          err << where << "LIGGGHTS procneigh[" << d << "][" << side << "] = " << procneigh[d][side]
              << " but the gathered processor grid says " << b.neighbour_rank[d][side] << ". ";
      }
  }
  collective_check(err.str(), world);
  return b;
}

BlockDecomposition decompose_uniform(const int global_nodes[3], const int proc_grid[3], const bool periodic[3],
                                     MPI_Comm world) {
  int rank = 0, size = 1;
  MPI_Comm_rank(world, &rank);
  MPI_Comm_size(world, &size);
  if (static_cast<long long>(proc_grid[0]) * proc_grid[1] * proc_grid[2] != size) {
    // Same on every rank: no collective needed.
    std::ostringstream e;
    e << "lbm decomposition: processor grid " << proc_grid[0] << "x" << proc_grid[1] << "x" << proc_grid[2]
      << " does not match " << size << " ranks";
    throw std::runtime_error(e.str());
  }
  int loc[3];
  loc[2] = rank % proc_grid[2];
  loc[1] = (rank / proc_grid[2]) % proc_grid[1];
  loc[0] = rank / (proc_grid[2] * proc_grid[1]);
  // Box [0, N) in lattice units, dx = 1, bounds as LIGGGHTS computes them
  // for a uniform split: boxlo + prd * (loc / P).
  const double box_lo[3] = {0.0, 0.0, 0.0};
  double sub_lo[3], sub_hi[3];
  for (int d = 0; d < 3; ++d) {
    const double prd = global_nodes[d];
    sub_lo[d] = box_lo[d] + prd * (static_cast<double>(loc[d]) / proc_grid[d]);
    sub_hi[d] = box_lo[d] + prd * (static_cast<double>(loc[d] + 1) / proc_grid[d]);
  }
  return decompose_block(global_nodes, box_lo, 1.0, sub_lo, sub_hi, proc_grid, loc, periodic, world);
}

}  // namespace lbm
