// MPI tests of the block decomposition and the halo exchange; run by ctest
// under mpirun with 1, 2 and 4 ranks (tests/cpp/CMakeLists.txt, MPI block).
//
//  * Decomposition: ownership by node centre, uneven splits, round-off in the
//    sub-domain bounds, neighbour map, zero-node error.
//  * Halo: a global lattice filled with a deterministic function of global
//    node index and direction; after exchange() every ghost cell equals its
//    (periodic) image, for every processor grid that fits the rank count
//    (1x1x1; 2x1x1, 1x2x1, 1x1x2; 4x1x1, 1x4x1, 1x1x4, 2x2x1, 2x1x2, 1x2x2),
//    all periodicity patterns, both halo modes, node types and fields.
//  * Fluid: 200 steps of
//    a randomly perturbed box with TRT (+LES, body force) gathered to rank 0
//    are bitwise identical to a serial run computed on rank 0.
#include <gtest/gtest.h>
#include <mpi.h>

#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "lbm_decomposition.h"
#include "lbm_halo.h"
#include "lbm_lattice.h"
#include "lbm_restart.h"
#include "lbm_solver.h"
#include <memory>
#include "lbm_collision.h"
#include "lbm_boundary.h"

using namespace lbm;

namespace {

int world_rank() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}
int world_size() {
  int s = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &s);
  return s;
}
long long global_sum(long long v) {
  long long s = 0;
  MPI_Allreduce(&v, &s, 1, MPI_LONG_LONG, MPI_SUM, MPI_COMM_WORLD);
  return s;
}

// All processor grids with as many ranks as MPI_COMM_WORLD.
std::vector<std::vector<int>> grids_for_world() {
  const int n = world_size();
  std::vector<std::vector<int>> grids;
  for (int a = 1; a <= n; ++a)
    for (int b = 1; b <= n; ++b)
      for (int c = 1; c <= n; ++c)
        if (a * b * c == n) grids.push_back({a, b, c});
  return grids;
}

std::string grid_name(const std::vector<int> &g) {
  return std::to_string(g[0]) + "x" + std::to_string(g[1]) + "x" + std::to_string(g[2]);
}

// Deterministic, distinct value per global node and direction (exact in double).
double value_at(const int N[3], int gx, int gy, int gz, int i) {
  return ((static_cast<double>(gz) * N[1] + gy) * N[0] + gx) * 32.0 + i + 0.25;
}

constexpr double kUntouched = -12345.0;

// Fill the slots A[i][c] (raw, phase 1: post values local) of owned nodes
// with value_at, of ghosts with kUntouched.
void fill(Lattice &lat, const BlockDecomposition &b) {
  lat.set_phase(1);
  const int N[3] = {b.global_nodes[0], b.global_nodes[1], b.global_nodes[2]};
  for (int i = 0; i < kQ; ++i)
    for (int z = -1; z <= lat.nz(); ++z)
      for (int y = -1; y <= lat.ny(); ++y)
        for (int x = -1; x <= lat.nx(); ++x) {
          const bool owned = x >= 0 && x < lat.nx() && y >= 0 && y < lat.ny() && z >= 0 && z < lat.nz();
          lat.set_raw(static_cast<std::size_t>(i) * lat.cell_count() + lat.cell(x, y, z),
                      owned ? value_at(N, x + b.offset[0], y + b.offset[1], z + b.offset[2], i) : kUntouched);
        }
}

// Image of ghost coordinate g (global index, may be -1 or N) along d; -1 if
// none (non-periodic outside).
int image(int g, int n, bool periodic) {
  if (g >= 0 && g < n) return g;
  if (!periodic) return -1;
  return (g + n) % n;
}

// Count wrong ghost slots after a phase-1 exchange: in kAll mode every slot
// must equal the image's (or stay kUntouched where there is no image); in
// kInward mode only the slots the phase-1 sweep reads, A[k][g] with g - c_k
// owned.
long long check_ghosts(const Lattice &lat, const BlockDecomposition &b, HaloMode mode) {
  const int N[3] = {b.global_nodes[0], b.global_nodes[1], b.global_nodes[2]};
  const int n[3] = {lat.nx(), lat.ny(), lat.nz()};
  long long bad = 0;
  for (int z = -1; z <= n[2]; ++z)
    for (int y = -1; y <= n[1]; ++y)
      for (int x = -1; x <= n[0]; ++x) {
        const int l[3] = {x, y, z};
        bool owned = true;
        for (int d = 0; d < 3; ++d) owned = owned && l[d] >= 0 && l[d] < n[d];
        if (owned) continue;
        int g[3];
        bool has_image = true;
        for (int d = 0; d < 3; ++d) {
          g[d] = image(l[d] + b.offset[d], N[d], b.periodic[d]);
          has_image = has_image && g[d] >= 0;
        }
        for (int i = 0; i < kQ; ++i) {
          if (mode == HaloMode::kInward) {
            // read by owned node l - c_i?
            const int c[3] = {kCx[i], kCy[i], kCz[i]};
            bool pulled = true;
            for (int d = 0; d < 3; ++d) pulled = pulled && l[d] - c[d] >= 0 && l[d] - c[d] < n[d];
            if (!pulled) continue;
          }
          const double got = lat.raw(static_cast<std::size_t>(i) * lat.cell_count() + lat.cell(x, y, z));
          const double want = has_image ? value_at(N, g[0], g[1], g[2], i) : kUntouched;
          if (got != want) {
            if (bad < 5)
              ADD_FAILURE() << "rank " << b.rank << " ghost (" << x << "," << y << "," << z << ") dir " << i
                            << ": got " << got << " want " << want;
            ++bad;
          }
        }
      }
  return bad;
}

}  // namespace

// ---------------------------------------------------------------------------
// Decomposition

TEST(Decomposition, UniformTilesAndNeighbours) {
  const int N[3] = {7, 6, 5};
  const bool per[3] = {true, false, true};
  for (const auto &g : grids_for_world()) {
    SCOPED_TRACE(grid_name(g));
    const BlockDecomposition b = decompose_uniform(N, g.data(), per, MPI_COMM_WORLD);
    long long nodes = global_sum(b.local_node_count());
    EXPECT_EQ(nodes, 7LL * 6 * 5);
    ASSERT_EQ(b.all_offset.size(), 3u * world_size());
    for (int d = 0; d < 3; ++d) {
      EXPECT_GE(b.local_nodes[d], 1);
      EXPECT_EQ(b.is_global_face[2 * d], b.my_loc[d] == 0);
      EXPECT_EQ(b.is_global_face[2 * d + 1], b.my_loc[d] == g[d] - 1);
      for (int side = 0; side < 2; ++side) {
        const int nb = b.neighbour_rank[d][side];
        const bool at_face = b.is_global_face[2 * d + side];
        if (at_face && !per[d]) {
          EXPECT_EQ(nb, MPI_PROC_NULL);
          continue;
        }
        ASSERT_GE(nb, 0);
        // neighbour's block is adjacent (with wrap)
        const int *noff = &b.all_offset[3 * nb];
        const int *nn = &b.all_local_nodes[3 * nb];
        if (side == 1) {
          EXPECT_EQ(noff[d], (b.offset[d] + b.local_nodes[d]) % N[d]);
        } else {
          EXPECT_EQ((noff[d] + nn[d]) % N[d], b.offset[d]);
        }
        for (int e = 0; e < 3; ++e) {
          if (e != d) {
            EXPECT_EQ(noff[e], b.offset[e]);
          }
        }
      }
    }
    // LIGGGHTS's cart mapping: rank = (lx * Py + ly) * Pz + lz
    EXPECT_EQ((b.my_loc[0] * g[1] + b.my_loc[1]) * g[2] + b.my_loc[2], b.rank);
  }
}

TEST(Decomposition, NodeCentreOwnershipWithRoundOff) {
  // SI box as LIGGGHTS has it: box_lo = -0.013, dx = 1e-4, N nodes; bounds at
  // box_lo + L * frac computed in floating point. A bound that falls exactly on
  // a node centre (N odd) must give that node to the upper rank, on every
  // rank consistently.
  const int size = world_size();
  const int N[3] = {size == 1 ? 9 : 4 * size + 1, 3, 2};
  const int grid[3] = {size, 1, 1};
  const int loc[3] = {world_rank(), 0, 0};
  const double box_lo[3] = {-0.013, 0.002, 1.0 / 3.0};
  const double dx = 1e-4;
  double lo[3], hi[3];
  for (int d = 0; d < 3; ++d) {
    const double L = N[d] * dx;
    lo[d] = box_lo[d] + L * (d == 0 ? static_cast<double>(loc[0]) / size : 0.0);
    hi[d] = box_lo[d] + L * (d == 0 ? static_cast<double>(loc[0] + 1) / size : 1.0);
  }
  const bool per[3] = {false, false, false};
  const BlockDecomposition b = decompose_block(N, box_lo, dx, lo, hi, grid, loc, per, MPI_COMM_WORLD);
  // expected: node k owned iff centre/dx in [lo, hi) in exact arithmetic,
  // i.e. k + 0.5 >= N * r / size  <=> 2k + 1 >= 2 N r / size
  auto first = [&](int r) {
    if (r == 0) return 0;
    if (r == size) return N[0];
    int k = 0;
    while (static_cast<long long>(2 * k + 1) * size < 2LL * N[0] * r) ++k;
    return k;
  };
  EXPECT_EQ(b.offset[0], first(world_rank()));
  EXPECT_EQ(b.local_nodes[0], first(world_rank() + 1) - first(world_rank()));
  EXPECT_EQ(b.local_nodes[1], 3);
  EXPECT_EQ(b.local_nodes[2], 2);
  EXPECT_EQ(global_sum(b.local_nodes[0]), static_cast<long long>(N[0]));
  // checks against LIGGGHTS's procneigh (cart map: periodic wrap) pass
  int procneigh[3][2];
  for (int d = 0; d < 3; ++d) {
    procneigh[d][0] = d == 0 ? (world_rank() - 1 + size) % size : world_rank();
    procneigh[d][1] = d == 0 ? (world_rank() + 1) % size : world_rank();
  }
  EXPECT_NO_THROW(decompose_block(N, box_lo, dx, lo, hi, grid, loc, per, MPI_COMM_WORLD, procneigh));
}

TEST(Decomposition, ZeroNodesThrowsOnAllRanks) {
  const int size = world_size();
  if (size < 2) GTEST_SKIP() << "needs >= 2 ranks";
  const int N[3] = {size - 1, 4, 4};  // fewer nodes than ranks along x
  const int grid[3] = {size, 1, 1};
  const bool per[3] = {true, true, true};
  bool threw = false;
  std::string msg;
  try {
    decompose_uniform(N, grid, per, MPI_COMM_WORLD);
  } catch (const std::runtime_error &e) {
    threw = true;
    msg = e.what();
  }
  EXPECT_TRUE(threw);
  EXPECT_NE(msg.find("holds no lattice node along x"), std::string::npos) << msg;
}

TEST(Decomposition, WrongGridSizeThrows) {
  const int N[3] = {8, 8, 8};
  const int grid[3] = {world_size() + 1, 1, 1};
  const bool per[3] = {true, true, true};
  EXPECT_THROW(decompose_uniform(N, grid, per, MPI_COMM_WORLD), std::runtime_error);
}

// ---------------------------------------------------------------------------
// Halo exchange

TEST(Halo, GhostsEqualPeriodicImages) {
  const int N[3] = {7, 6, 5};
  const bool patterns[4][3] = {{true, true, true}, {true, false, false}, {false, true, false}, {false, false, true}};
  for (const auto &g : grids_for_world())
    for (const auto &per : patterns)
      for (HaloMode mode : {HaloMode::kAll, HaloMode::kInward}) {
        SCOPED_TRACE(grid_name(g) + " periodic " + std::to_string(per[0]) + std::to_string(per[1]) +
                     std::to_string(per[2]) + (mode == HaloMode::kAll ? " all" : " inward"));
        const BlockDecomposition b = decompose_uniform(N, g.data(), per, MPI_COMM_WORLD);
        Lattice lat(b.local_nodes[0], b.local_nodes[1], b.local_nodes[2], b.offset);
        HaloExchange halo(b, mode);
        fill(lat, b);
        halo.exchange(lat);
        EXPECT_EQ(global_sum(check_ghosts(lat, b, mode)), 0);
        // idempotent: a second exchange changes nothing
        halo.exchange(lat);
        EXPECT_EQ(global_sum(check_ghosts(lat, b, mode)), 0);
      }
}

TEST(Halo, UnevenLoadBalancedSplit) {
  // LIGGGHTS load balancing (balance/fix balance) moves the cuts: sub-domain
  // bounds at box_lo + L * split[i] with uneven split fractions.
  const int size = world_size();
  const int N[3] = {11, 3 * size + 2, 4};
  const double box_lo[3] = {0.1, -0.2, 0.3}, dx = 0.01;
  for (int dim = 0; dim < 3; ++dim) {
    if (dim == 2 && size > 1) continue;  // 4 nodes cannot hold uneven pieces on 4 ranks
    SCOPED_TRACE("split along " + std::to_string(dim));
    int grid[3] = {1, 1, 1}, loc[3] = {0, 0, 0};
    grid[dim] = size;
    loc[dim] = world_rank();
    // split fractions: cumulative of weights 1, 2, 1, 3, ...
    std::vector<double> split(size + 1, 0.0);
    for (int r = 0; r < size; ++r) split[r + 1] = split[r] + (r % 2 ? 2.0 : 1.0);
    for (int r = 0; r <= size; ++r) split[r] /= split[size];
    double lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      const double L = N[d] * dx;
      lo[d] = box_lo[d] + L * (d == dim ? split[loc[d]] : 0.0);
      hi[d] = box_lo[d] + L * (d == dim ? split[loc[d] + 1] : 1.0);
    }
    const bool per[3] = {true, true, true};
    const BlockDecomposition b = decompose_block(N, box_lo, dx, lo, hi, grid, loc, per, MPI_COMM_WORLD);
    Lattice lat(b.local_nodes[0], b.local_nodes[1], b.local_nodes[2], b.offset);
    HaloExchange halo(b);
    fill(lat, b);
    halo.exchange(lat);
    EXPECT_EQ(global_sum(check_ghosts(lat, b, HaloMode::kAll)), 0);
  }
}

TEST(Halo, NodeTypesAndFields) {
  const int N[3] = {6, 5, 4};
  const bool per[3] = {true, true, false};
  for (const auto &g : grids_for_world()) {
    SCOPED_TRACE(grid_name(g));
    const BlockDecomposition b = decompose_uniform(N, g.data(), per, MPI_COMM_WORLD);
    Lattice lat(b.local_nodes[0], b.local_nodes[1], b.local_nodes[2], b.offset);
    HaloExchange halo(b);
    // solid where (gx + gy + gz) % 3 == 0, fluid elsewhere; ghosts marked kWall
    auto type_of = [&](int gx, int gy, int gz) -> std::uint8_t {
      return static_cast<std::uint8_t>((gx + gy + gz) % 3 == 0 ? kSolid : kFluid);
    };
    const int n[3] = {lat.nx(), lat.ny(), lat.nz()};
    const std::size_t cc = lat.cell_count();
    std::vector<double> field(3 * cc, kUntouched);
    for (int z = -1; z <= n[2]; ++z)
      for (int y = -1; y <= n[1]; ++y)
        for (int x = -1; x <= n[0]; ++x) {
          const bool owned = x >= 0 && x < n[0] && y >= 0 && y < n[1] && z >= 0 && z < n[2];
          const std::size_t c = lat.cell(x, y, z);
          lat.node_type(c) =
              owned ? type_of(x + b.offset[0], y + b.offset[1], z + b.offset[2]) : static_cast<std::uint8_t>(kWall);
          if (owned)
            for (int k = 0; k < 3; ++k)
              field[k * cc + c] = value_at(N, x + b.offset[0], y + b.offset[1], z + b.offset[2], k);
        }
    halo.exchange_node_types(lat);
    halo.exchange_field(lat, field.data(), 3);
    long long bad = 0;
    for (int z = -1; z <= n[2]; ++z)
      for (int y = -1; y <= n[1]; ++y)
        for (int x = -1; x <= n[0]; ++x) {
          const int l[3] = {x, y, z};
          bool owned = true, has_image = true;
          int gi[3];
          for (int d = 0; d < 3; ++d) {
            owned = owned && l[d] >= 0 && l[d] < n[d];
            gi[d] = image(l[d] + b.offset[d], N[d], per[d]);
            has_image = has_image && gi[d] >= 0;
          }
          if (owned) continue;
          const std::size_t c = lat.cell(x, y, z);
          std::uint8_t want = kWall;
          if (has_image) want = static_cast<std::uint8_t>(type_of(gi[0], gi[1], gi[2]) == kFluid ? kGhost : kSolid);
          bad += lat.node_type(c) != want;
          for (int k = 0; k < 3; ++k)
            bad += field[k * cc + c] != (has_image ? value_at(N, gi[0], gi[1], gi[2], k) : kUntouched);
        }
    EXPECT_EQ(global_sum(bad), 0);
  }
}

TEST(Halo, LatticeMismatchThrows) {
  const int N[3] = {4 * world_size(), 4, 4};
  const int grid[3] = {world_size(), 1, 1};
  const bool per[3] = {true, true, true};
  const BlockDecomposition b = decompose_uniform(N, grid, per, MPI_COMM_WORLD);
  HaloExchange halo(b);
  Lattice wrong(b.local_nodes[0] + 1, b.local_nodes[1], b.local_nodes[2], b.offset);
  EXPECT_THROW(halo.exchange(wrong), std::invalid_argument);
}

// ---------------------------------------------------------------------------
// Full fluid run: parallel == serial, bitwise

namespace {

double hash01(unsigned long long k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  k *= 0xc4ceb9fe1a85ec53ULL;
  k ^= k >> 33;
  return static_cast<double>(k >> 11) * (1.0 / 9007199254740992.0);
}

struct FluidCase {
  int N[3];
  bool periodic[3];
  bool walls;  // no-slip z lo, free-slip z hi (only with the core boundaries)
  CollisionParams params;
  HaloMode parallel_halo = HaloMode::kAll;  // halo mode of the parallel runs (serial: kAll)
  Precision precision = Precision::kDouble;
  // the parallel runs register the kernel's wall captures of the Navier-slip
  // and moving y / z faces with FluidSolver's add_wall_captures (with the fused
  // walls, WallCapture::fuse_interior); the serial run never does (the walls' own reads)
  bool parallel_captures = false;
  bool z_navier_moving = false;  // Navier-slip bottom and a moving lid instead of no-slip / free-slip
};

// Random perturbation of rest state (function of the global index only) plus
// a Taylor-Green-like shear; then `steps` steps of halo + walls + kernel.
void run_fluid(Lattice &lat, const BlockDecomposition &b, const FluidCase &fc, int steps, HaloMode mode,
               bool captures = false) {
  const double pi = 3.14159265358979323846;
  for (int z = 0; z < lat.nz(); ++z)
    for (int y = 0; y < lat.ny(); ++y)
      for (int x = 0; x < lat.nx(); ++x) {
        const int gx = x + b.offset[0], gy = y + b.offset[1], gz = z + b.offset[2];
        const unsigned long long key = (static_cast<unsigned long long>(gz) * fc.N[1] + gy) * fc.N[0] + gx;
        const double u[3] = {0.03 * std::sin(2 * pi * (gx + 0.5) / fc.N[0]) * std::cos(2 * pi * (gy + 0.5) / fc.N[1]) +
                                 0.01 * (hash01(3 * key) - 0.5),
                             -0.03 * std::cos(2 * pi * (gx + 0.5) / fc.N[0]) * std::sin(2 * pi * (gy + 0.5) / fc.N[1]) +
                                 0.01 * (hash01(3 * key + 1) - 0.5),
                             0.01 * (hash01(3 * key + 2) - 0.5)};
        lat.set_equilibrium(lat.cell(x, y, z), 1.0 + 0.02 * (hash01(7 * key + 5) - 0.5), u);
      }
  HaloExchange halo(b, mode);
  BoxBoundaries faces;
  for (int d = 0; d < 3; ++d)
    for (int s = 0; s < 2; ++s) faces.face[2 * d + s].type = fc.periodic[d] ? FaceType::kPeriodic : FaceType::kNoSlip;
  if (!fc.periodic[2]) faces.face[5].type = FaceType::kFreeSlip;
  if (!fc.periodic[1]) {
    faces.face[2].type = FaceType::kNavierSlip;
    faces.face[2].slip_length = 0.7;
    faces.face[3].type = FaceType::kNavierSlip;
    faces.face[3].slip_length = 1.3;
  }
  if (fc.z_navier_moving && !fc.periodic[2]) {
    faces.face[4].type = FaceType::kNavierSlip;
    faces.face[4].slip_length = 0.9;
    faces.face[5].type = FaceType::kMoving;
    faces.face[5].wall_velocity[0] = 0.02;
    faces.face[5].wall_velocity[1] = 0.01;
  }
  if (captures && fc.walls) add_wall_captures(lat, faces, b.is_global_face);
  mark_wall_ghosts(lat, faces, b.is_global_face);
  halo.exchange_node_types(lat);
  for (int s = 0; s < steps; ++s) {
    halo.exchange(lat);
    if (fc.walls) apply_face_boundaries(lat, faces, b.is_global_face, fc.params.force);
    stream_collide(lat, fc.params, nullptr);
  }
}

// Gather owned src populations to rank 0 in global order (i, gz, gy, gx).
std::vector<double> gather(const Lattice &lat, const BlockDecomposition &b) {
  const std::size_t nloc = static_cast<std::size_t>(b.local_node_count());
  std::vector<double> mine(nloc * kQ);
  std::size_t p = 0;
  for (int i = 0; i < kQ; ++i)
    for (int z = 0; z < lat.nz(); ++z)
      for (int y = 0; y < lat.ny(); ++y)
        for (int x = 0; x < lat.nx(); ++x) mine[p++] = lat.post(i, lat.cell(x, y, z));
  std::vector<int> counts(b.nranks), displs(b.nranks);
  for (int r = 0; r < b.nranks; ++r) {
    counts[r] = kQ * b.all_local_nodes[3 * r] * b.all_local_nodes[3 * r + 1] * b.all_local_nodes[3 * r + 2];
    displs[r] = r == 0 ? 0 : displs[r - 1] + counts[r - 1];
  }
  std::vector<double> all(b.rank == 0 ? static_cast<std::size_t>(displs.back() + counts.back()) : 0);
  MPI_Gatherv(mine.data(), static_cast<int>(mine.size()), MPI_DOUBLE, all.data(), counts.data(), displs.data(),
              MPI_DOUBLE, 0, b.comm);
  std::vector<double> global;
  if (b.rank != 0) return global;
  const int *N = b.global_nodes;
  global.resize(static_cast<std::size_t>(b.global_node_count()) * kQ);
  for (int r = 0; r < b.nranks; ++r) {
    const int *o = &b.all_offset[3 * r];
    const int *n = &b.all_local_nodes[3 * r];
    std::size_t q = displs[r];
    for (int i = 0; i < kQ; ++i)
      for (int z = 0; z < n[2]; ++z)
        for (int y = 0; y < n[1]; ++y)
          for (int x = 0; x < n[0]; ++x)
            global[((static_cast<std::size_t>(i) * N[2] + o[2] + z) * N[1] + o[1] + y) * N[0] + o[0] + x] =
                all[q++];
  }
  return global;
}

void compare_with_serial(const FluidCase &fc, int steps) {
  std::vector<double> serial;
  if (world_rank() == 0) {
    const int one[3] = {1, 1, 1};
    const BlockDecomposition b1 = decompose_uniform(fc.N, one, fc.periodic, MPI_COMM_SELF);
    Lattice lat(fc.N[0], fc.N[1], fc.N[2], b1.offset, 1.0, fc.precision);
    run_fluid(lat, b1, fc, steps, HaloMode::kAll);
    serial = gather(lat, b1);
  }
  for (const auto &g : grids_for_world()) {
    SCOPED_TRACE(grid_name(g));
    const BlockDecomposition b = decompose_uniform(fc.N, g.data(), fc.periodic, MPI_COMM_WORLD);
    Lattice lat(b.local_nodes[0], b.local_nodes[1], b.local_nodes[2], b.offset, 1.0, fc.precision);
    run_fluid(lat, b, fc, steps, fc.parallel_halo, fc.parallel_captures);
    const std::vector<double> par = gather(lat, b);
    long long diff = 0;
    if (b.rank == 0) {
      for (std::size_t k = 0; k < par.size(); ++k) {
        if (std::memcmp(&par[k], &serial[k], sizeof(double)) != 0) {
          if (diff < 3) ADD_FAILURE() << "population " << k << ": parallel " << par[k] << " serial " << serial[k];
          ++diff;
        }
      }
      EXPECT_TRUE(std::isfinite(par[0]));
    }
    EXPECT_EQ(global_sum(diff), 0) << "populations differing from the serial run";
  }
}

}  // namespace

TEST(HaloFluid, PeriodicBoxTRTBitwiseEqualsSerial) {
  FluidCase fc{{12, 10, 8}, {true, true, true}, false, {}};
  fc.params.tau = 0.56;
  fc.params.force[0] = 1e-6;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, PeriodicBoxTRTLesBitwiseEqualsSerial) {
  FluidCase fc{{12, 10, 8}, {true, true, true}, false, {}};
  fc.params.tau = 0.51;
  fc.params.smagorinsky_cs = 0.17;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, PeriodicBoxBGKBitwiseEqualsSerial) {
  FluidCase fc{{9, 7, 6}, {true, true, true}, false, {}};
  fc.params.model = CollisionModel::kBGK;
  fc.params.tau = 0.7;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, FlumeWallsBitwiseEqualsSerial) {
  // periodic x, Navier-slip y walls, no-slip bottom, free-slip top, body force
  FluidCase fc{{12, 8, 6}, {true, false, false}, true, {}};
  fc.params.tau = 0.55;
  fc.params.force[0] = 2e-6;
  fc.params.smagorinsky_cs = 0.1;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, FlumeOneNodePerRankAlongWallNormalBitwiseEqualsSerial) {
  // ny = 4: on the 1x4x1 grid (4 ranks) every block is one node thick along
  // the Navier-slip wall normal, so the wall's quadratic fit takes its second
  // node from the halo-filled ghost layer (kAll halo); it must still equal the
  // serial run bit for bit (it used to fall back to the linear fit).
  FluidCase fc{{8, 4, 5}, {true, false, false}, true, {}};
  fc.params.tau = 0.55;
  fc.params.force[0] = 2e-6;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, FlumeWallsSinglePrecisionBitwiseEqualsSerial) {
  FluidCase fc{{12, 8, 6}, {true, false, false}, true, {}};
  fc.params.tau = 0.55;
  fc.params.force[0] = 2e-6;
  fc.params.smagorinsky_cs = 0.1;
  fc.params.bulk_tau = 1.0;
  fc.precision = Precision::kSingle;
  compare_with_serial(fc, 201);  // odd: ends in phase 1
}

TEST(HaloFluid, FlumeWallsInwardHaloBitwiseEqualsSerial) {
  // The 5-population halo (HaloMode::kInward) supplies everything the kernel
  // and the box-face walls read: same populations as the full halo, bit for bit.
  FluidCase fc{{12, 8, 6}, {true, false, false}, true, {}};
  fc.params.tau = 0.55;
  fc.params.force[0] = 2e-6;
  fc.parallel_halo = HaloMode::kInward;
  compare_with_serial(fc, 200);
}

TEST(HaloFluid, FlumeWallsFusedIntoTheKernelBitwiseEqualSerialWalls) {
  // The kernel's wall captures and fused walls (WallCapture: the face rows'
  // links written by the sweep, away from the block ends the halo writes) on
  // every processor grid against the serial run's plain walls: Navier y
  // walls, with the full halo also a Navier bottom and a moving lid (the
  // 5-population halo cannot serve a Navier fit on a block one node thick
  // along z, which FluidSolver then avoids); double after an even number of
  // steps, single after an odd one.
  struct Run {
    Precision prec;
    HaloMode mode;
    bool z_faces;
    int steps;
  };
  for (const Run &r : {Run{Precision::kDouble, HaloMode::kAll, true, 120},
                       Run{Precision::kSingle, HaloMode::kAll, true, 121},
                       Run{Precision::kSingle, HaloMode::kInward, false, 121}}) {
    SCOPED_TRACE(std::string(r.prec == Precision::kSingle ? "single" : "double") +
                 (r.mode == HaloMode::kAll ? " kAll" : " kInward"));
    FluidCase fc{{12, 8, 6}, {true, false, false}, true, {}};
    fc.params.tau = 0.55;
    fc.params.force[0] = 2e-6;
    fc.params.force[2] = -1e-6;
    fc.params.smagorinsky_cs = 0.1;
    fc.precision = r.prec;
    fc.parallel_halo = r.mode;
    fc.parallel_captures = true;
    fc.z_navier_moving = r.z_faces;
    compare_with_serial(fc, r.steps);
  }
}

TEST(HaloFluid, PeriodicBoxInwardHaloBitwiseEqualsSerial) {
  FluidCase fc{{12, 10, 8}, {true, true, true}, false, {}};
  fc.params.tau = 0.56;
  fc.params.smagorinsky_cs = 0.17;
  fc.parallel_halo = HaloMode::kInward;
  compare_with_serial(fc, 200);
}

// ---------------------------------------------------------------------------

// On ranks > 0: print only failed assertions, prefixed with the rank.
class RankFailurePrinter : public ::testing::EmptyTestEventListener {
  void OnTestPartResult(const ::testing::TestPartResult &r) override {
    if (r.failed())
      std::printf("[rank %d] %s:%d: Failure\n%s\n", world_rank(), r.file_name() ? r.file_name() : "?",
                  r.line_number(), r.summary());
  }
};

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  if (world_rank() != 0) {
    auto &listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
    listeners.Append(new RankFailurePrinter);
  }
  int result = RUN_ALL_TESTS();
  int worst = 0;
  MPI_Allreduce(&result, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (world_rank() == 0 && worst != result) std::printf("[  FAILED  ] on another rank\n");
  MPI_Finalize();
  return worst;
}

namespace {
std::unique_ptr<FluidSolver> flume_solver(Precision prec) {
  const int N[3] = {10, 7, 6};
  const bool per[3] = {true, false, false};
  int grid[3] = {1, 1, 1};
  grid[0] = world_size() >= 2 ? 2 : 1;
  grid[2] = world_size() >= 4 ? 2 : 1;
  const BlockDecomposition b = decompose_uniform(N, grid, per, MPI_COMM_WORLD);
  SolverParams sp;
  for (int d = 0; d < 3; ++d) sp.box_hi[d] = N[d];
  sp.collision.tau = 0.56;
  sp.collision.smagorinsky_cs = 0.1;
  sp.faces.face[2].type = sp.faces.face[3].type = FaceType::kNavierSlip;
  sp.faces.face[2].slip_length = sp.faces.face[3].slip_length = 1.5;
  sp.faces.face[4].type = FaceType::kNoSlip;
  sp.faces.face[5].type = FaceType::kFreeSlip;
  sp.body_acceleration_si[0] = 3e-6;
  sp.init_velocity_si[1] = 1e-3;
  sp.precision = prec;
  sp.check_every = 0;
  return std::make_unique<FluidSolver>(b, sp);
}
}  // namespace

TEST(FluidRestart, ContinuesBitwiseFromEvenAndOddStepsAndReadsVersion1) {
  // N steps, restart blob, M steps == N + M steps, bit for bit, whichever the
  // phase of the in-place streaming at the restart (N even or odd), in both
  // precisions; a version-1 blob (the two-grid solver: unshifted
  // populations) is read and converted.
  for (Precision prec : {Precision::kDouble, Precision::kSingle})
    for (int n1 : {20, 21}) {
      SCOPED_TRACE(std::string(prec == Precision::kSingle ? "single" : "double") + " N=" + std::to_string(n1));
      auto full = flume_solver(prec);
      for (int s = 0; s < n1 + 17; ++s) full->step();
      auto a = flume_solver(prec);
      for (int s = 0; s < n1; ++s) a->step();
      std::vector<char> blob = pack_fluid_restart(*a);
      long long size = static_cast<long long>(blob.size());
      MPI_Bcast(&size, 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD);
      blob.resize(static_cast<std::size_t>(size));
      MPI_Bcast(blob.data(), static_cast<int>(size), MPI_CHAR, 0, MPI_COMM_WORLD);
      RestartHeader h;
      std::vector<double> pops;
      unpack_fluid_restart(blob.data(), blob.size(), h, pops);
      EXPECT_EQ(h.version, 2);
      auto b = flume_solver(prec);
      apply_fluid_restart(*b, h, pops);
      EXPECT_EQ(b->steps_done(), n1);
      for (int s = 0; s < 17; ++s) b->step();
      const std::vector<double> pf = full->gather_populations(0, true), pb = b->gather_populations(0, true);
      if (world_rank() == 0) {
        ASSERT_EQ(pf.size(), pb.size());
        EXPECT_EQ(std::memcmp(pf.data(), pb.data(), pf.size() * sizeof(double)), 0);
      }
      // version 1: unshifted populations
      std::vector<double> v1(pops.size());
      for (std::size_t k = 0; k < pops.size(); ++k) v1[k] = pops[k] + kWeight[k % kQ];
      h.version = 1;
      auto c = flume_solver(prec);
      apply_fluid_restart(*c, h, v1);
      const std::vector<double> pc = c->gather_populations(0, false), pa = a->gather_populations(0, false);
      if (world_rank() == 0) {
        double emax = 0;
        for (std::size_t k = 0; k < pc.size(); ++k) emax = std::fmax(emax, std::fabs(pc[k] - pa[k]));
        EXPECT_LT(emax, prec == Precision::kSingle ? 1e-8 : 1e-16);
      }
    }
}
