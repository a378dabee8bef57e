// Benchmark driver for the D3Q19 core: the full time step as FluidSolver runs
// it (halo exchange, box-face walls, in-place AA kernel) on the lattices of
// interest, in double and single precision storage, plus STREAM-like
// bandwidth measurements giving the bandwidth-limit MLUPS. A measurement, not
// a test: prints figures.
//
//   mpirun -np R bench_lbm_kernel [--cases periodic,flume,flume_deck,flume_parts,blocked,stream] [--repeats 5]
//                                 [--seconds 0.6] [--size 128]
//                                 [--variants trt,trt_les,bgk,trt_les_bulk]
//                                 [--precision double,single]
//
// Cases
//   periodic: N^3 fully periodic box (N = --size, default 128); no body force
//             (the set-up lbmpy is compared on).
//   flume:    240 x 300 x 22, periodic x, Navier-slip y walls (b = 2),
//             no-slip bottom, free-slip top, body force along x.
//   flume_deck: 240 x 21 x 300, the paper flume decks' lattice (periodic x,
//             Navier-slip y walls b = 0.5 on the 240 x 300 faces, no-slip
//             bottom, free-slip top, body force along x).
//   flume_parts: the flume_deck lattice all periodic without force, all
//             periodic with the force, and with no-slip instead of Navier
//             side walls (what each of the deck's terms costs).
//   blocked:  the periodic box with its lower 90 % of z layers non-fluid
//             (kWall; the kernel skips them): MLUPS of the fluid nodes.
//   Variants (each on its own FluidSolver, all interleaved, see run_lbm):
//   trt, trt_les (Smagorinsky C = 0.1), bgk, bgk_les, *_bulk: with the
//   Dellar (2001) bulk relaxation bulk_tau = 1; each in every --precision.
//   stream:   bandwidth of (a) STREAM copy and triad on large arrays,
//             (b) "copy19": dst[i][c] = src[i][c - off_i] for the 19
//             directions, in chunks of 128 cells (the two-grid pattern), and
//             (c) "inplace19" / "inplace19_f32": 19 arrays read and written
//             back in place (the AA pattern: 2 x 19 x 8 resp. 4 bytes per
//             node, no write-allocate), array by array in chunks of 128
//             cells, and "inplace19_nodes" / "inplace19_nodes_f32": the same
//             node by node (19 streams at once, as a fused kernel). All
//             ranks run concurrently; bandwidth is the sum.
// Timing: a few warm-up steps, then --repeats repeats of as many steps (an
// even number: whole AA pairs) as fit in --seconds; MLUPS of a repeat =
// nodes * steps / (slowest rank's time); the median over repeats is printed.
//
// Output: a human-readable table and one machine-readable line per result:
//   BENCH {"kind": "lbm", "case": ..., "variant": ..., "precision": ..., "ranks": ..., ...}
//   BENCH {"kind": "stream", "test": ..., "ranks": ..., "GBps": ..., "bytes_per_node": ...}
// (parsed by benchmarks/bench_fluid.py).
#include <mpi.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <time.h>

#if defined(__AVX512F__) || defined(__AVX__)
#include <immintrin.h>
#endif

#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_decomposition.h"
#include "lbm_halo.h"
#include "lbm_lattice.h"
#include "lbm_solver.h"
#include <memory>

using namespace lbm;

namespace {

int g_rank = 0, g_size = 1;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// CPU time of this process (insensitive to time slices lost to other
// processes on a shared machine; MPI busy-waiting counts).
double cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double max_over_ranks(double t) {
  double m = 0;
  MPI_Allreduce(&t, &m, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
  return m;
}

// LIGGGHTS/LAMMPS style processor grid: minimise the sub-domain surface.
void choose_grid(const int N[3], int nprocs, int grid[3]) {
  double best = 1e300;
  for (int px = 1; px <= nprocs; ++px)
    for (int py = 1; py <= nprocs / px; ++py) {
      if (nprocs % (px * py)) continue;
      const int pz = nprocs / (px * py);
      if (px * py * pz != nprocs) continue;
      const double a = double(N[0]) / px, b = double(N[1]) / py, c = double(N[2]) / pz;
      const double surf = a * b + a * c + b * c;
      if (surf < best - 1e-9) {
        best = surf;
        grid[0] = px, grid[1] = py, grid[2] = pz;
      }
    }
}

struct CaseSpec {
  std::string name;
  int N[3];
  bool periodic[3];
  BoxBoundaries faces;
  double force[3];
  double blocked = 0.0;  // fraction of the z layers (from the bottom) that hold no fluid (kWall)
};

struct Variant {
  std::string name;
  CollisionModel model;
  double les_cs;
  double bulk_tau = 0.0;  // Dellar (2001) bulk relaxation, 0 = off
  Precision precision = Precision::kDouble;
};

const char *precision_name(Precision p) { return p == Precision::kSingle ? "single" : "double"; }

struct LbmResult {
  double mlups_median = 0, mlups_min = 0, mlups_max = 0;
  double mlups_cpu = 0;  // median of nodes * steps / (slowest rank's CPU time)
  double kernel_share = 0, halo_share = 0, walls_share = 0;
  int steps = 0, repeats = 0;
};

// All variants of one case, each on its own FluidSolver (the shipped step:
// halo exchange, box-face walls, in-place kernel), interleaved: repeat r runs
// every variant once (in rotating order) before repeat r+1, so a change of
// the machine's load hits all variants alike and the ratios between variants
// are meaningful even on a shared machine. The flow is a smooth decaying
// shear.
std::vector<LbmResult> run_lbm(const CaseSpec &cs, const std::vector<Variant> &vs, int repeats, double seconds) {
  int grid[3] = {1, 1, 1};
  choose_grid(cs.N, g_size, grid);
  const BlockDecomposition b = decompose_uniform(cs.N, grid, cs.periodic, MPI_COMM_WORLD);
  const double pi = 3.14159265358979323846;
  const std::size_t nv = vs.size();
  std::vector<std::unique_ptr<FluidSolver>> solvers;
  for (std::size_t k = 0; k < nv; ++k) {
    SolverParams sp;
    for (int d = 0; d < 3; ++d) {
      sp.box_lo[d] = 0.0;
      sp.box_hi[d] = cs.N[d];
      sp.body_acceleration_si[d] = cs.force[d];  // units dx = dt = rho = 1
    }
    sp.units = UnitConverter(1.0, 1.0, 1.0);
    sp.collision.model = vs[k].model;
    sp.collision.tau = 0.53;
    sp.collision.smagorinsky_cs = vs[k].les_cs;
    sp.collision.bulk_tau = vs[k].bulk_tau;
    sp.faces = cs.faces;
    sp.check_every = 0;
    sp.precision = vs[k].precision;
    solvers.push_back(std::make_unique<FluidSolver>(b, sp));
    Lattice &lat = solvers.back()->lattice();
    if (cs.blocked > 0.0)  // a region that cannot hold fluid, skipped by the kernel
      for (int z = 0; z < lat.nz(); ++z)
        if (z + b.offset[2] < cs.blocked * cs.N[2])
          for (int y = 0; y < lat.ny(); ++y)
            for (int x = 0; x < lat.nx(); ++x) lat.node_type(lat.cell(x, y, z)) = kWall;
    for (int z = 0; z < lat.nz(); ++z)
      for (int y = 0; y < lat.ny(); ++y)
        for (int x = 0; x < lat.nx(); ++x) {
          const double gx = x + b.offset[0] + 0.5, gy = y + b.offset[1] + 0.5, gz = z + b.offset[2] + 0.5;
          const double u[3] = {0.05 * std::sin(2 * pi * gx / cs.N[0]) * std::cos(2 * pi * gy / cs.N[1]),
                               -0.05 * std::cos(2 * pi * gx / cs.N[0]) * std::sin(2 * pi * gy / cs.N[1]),
                               0.01 * std::sin(2 * pi * gz / cs.N[2])};
          lat.set_equilibrium(lat.cell(x, y, z), 1.0, u);
        }
  }
  // warm-up and step-count estimate per variant
  std::vector<int> steps(nv);
  for (std::size_t k = 0; k < nv; ++k) {
    MPI_Barrier(MPI_COMM_WORLD);
    double t0 = MPI_Wtime();
    for (int s = 0; s < 4; ++s) solvers[k]->step();
    const double per_step = max_over_ranks((MPI_Wtime() - t0) / 4);
    steps[k] = std::max(4, static_cast<int>(seconds / std::max(per_step, 1e-6)));
    steps[k] += steps[k] % 2;  // whole even/odd pairs
    MPI_Bcast(&steps[k], 1, MPI_INT, 0, MPI_COMM_WORLD);
    solvers[k]->reset_timing();
  }

  // MLUPS of the fluid nodes (the blocked case has fewer)
  double nodes = static_cast<double>(b.global_node_count());
  if (cs.blocked > 0.0) {
    long long fluid = 0;
    const Lattice &lat = solvers.front()->lattice();
    for (int z = 0; z < lat.nz(); ++z)
      for (int y = 0; y < lat.ny(); ++y)
        for (int x = 0; x < lat.nx(); ++x) fluid += lat.node_type(lat.cell(x, y, z)) == kFluid;
    long long total = 0;
    MPI_Allreduce(&fluid, &total, 1, MPI_LONG_LONG, MPI_SUM, MPI_COMM_WORLD);
    nodes = static_cast<double>(total);
  }
  std::vector<std::vector<double>> mlups(nv), mlups_cpu(nv);
  for (int r = 0; r < repeats; ++r) {
    for (std::size_t j = 0; j < nv; ++j) {
      const std::size_t k = (j + static_cast<std::size_t>(r)) % nv;  // rotate the order
      MPI_Barrier(MPI_COMM_WORLD);
      const double a = MPI_Wtime(), ca = cpu_seconds();
      for (int s = 0; s < steps[k]; ++s) solvers[k]->step();
      const double ct = max_over_ranks(cpu_seconds() - ca);
      const double t = max_over_ranks(MPI_Wtime() - a);
      mlups[k].push_back(nodes * steps[k] / t / 1e6);
      mlups_cpu[k].push_back(nodes * steps[k] / ct / 1e6);
    }
  }
  std::vector<LbmResult> out(nv);
  for (std::size_t k = 0; k < nv; ++k) {
    LbmResult &res = out[k];
    res.mlups_cpu = median(mlups_cpu[k]);
    res.mlups_median = median(mlups[k]);
    res.mlups_min = *std::min_element(mlups[k].begin(), mlups[k].end());
    res.mlups_max = *std::max_element(mlups[k].begin(), mlups[k].end());
    const StepTiming &t = solvers[k]->timing();
    const double total = t.total();
    res.kernel_share = max_over_ranks(t.kernel / total);
    res.halo_share = max_over_ranks(t.halo / total);
    res.walls_share = max_over_ranks(t.walls / total);
    res.steps = steps[k];
    res.repeats = repeats;
  }
  return out;
}

// ---------------------------------------------------------------------------
// Bandwidth

struct AlignedBuf {
  double *p = nullptr;
  std::size_t n = 0;
  explicit AlignedBuf(std::size_t count) : n(count) {
    const std::size_t bytes = ((count * sizeof(double) + 63) / 64) * 64;
    p = static_cast<double *>(std::aligned_alloc(64, bytes));
    if (!p) std::abort();
    for (std::size_t i = 0; i < n; ++i) p[i] = 1.0 + 1e-3 * static_cast<double>(i % 97);
  }
  ~AlignedBuf() { std::free(p); }
  AlignedBuf(const AlignedBuf &) = delete;
  AlignedBuf &operator=(const AlignedBuf &) = delete;
};

// copy19 over `cells` cells in chunks of 128: 19 read streams shifted by the
// D3Q19 neighbour offsets of an (nx+2) x (ny+2) padded plane, 19 write streams.
template <bool NT>
void copy19(double *const *src, double *const *dst, const std::ptrdiff_t *off, std::size_t begin,
            std::size_t end) {
  constexpr std::size_t kChunk = 128;
  for (std::size_t c0 = begin; c0 < end; c0 += kChunk) {
    const std::size_t c1 = std::min(end, c0 + kChunk);
    for (int i = 0; i < kQ; ++i) {
      const double *__restrict s = src[i] - off[i];
      double *__restrict d = dst[i];
#if defined(__AVX512F__)
      if (NT && c1 - c0 == kChunk) {
        for (std::size_t c = c0; c < c1; c += 8) _mm512_stream_pd(d + c, _mm512_loadu_pd(s + c));
        continue;
      }
#elif defined(__AVX__)
      if (NT && c1 - c0 == kChunk) {
        for (std::size_t c = c0; c < c1; c += 4) _mm256_stream_pd(d + c, _mm256_loadu_pd(s + c));
        continue;
      }
#endif
      for (std::size_t c = c0; c < c1; ++c) d[c] = s[c];
    }
  }
#if defined(__AVX__)
  if (NT) _mm_sfence();
#endif
}

// In place: a[i][c] = a[i][c] * k + 1e-9 over 19 arrays in chunks of 128 cells.
template <class T>
void inplace19(T *const *a, std::size_t begin, std::size_t end) {
  constexpr std::size_t kChunk = 128;
  for (std::size_t c0 = begin; c0 < end; c0 += kChunk) {
    const std::size_t c1 = std::min(end, c0 + kChunk);
    for (int i = 0; i < kQ; ++i) {
      T *__restrict d = a[i];
      for (std::size_t c = c0; c < c1; ++c) d[c] = d[c] * T(0.999999) + T(1e-9);
    }
  }
}

// The same traffic node by node, as a fused kernel moves it: each node reads
// its 19 values and writes them back (one loop over the cells, the 19 arrays
// as restrict pointers, vectorised along the cells). On an AMD EPYC of family
// 26 (AVX-512, 1 core, 2026-12-23) it moved 42.8 GB/s in double against 34.1
// array by array, about what lbmpy's TRT kernel reached (44), and 29.5
// against 35.2 in single: bench_fluid.py takes the faster of the two.
template <class T>
void inplace19_nodes(T *const *a, std::size_t begin, std::size_t end) {
  T *__restrict a0 = a[0], *__restrict a1 = a[1], *__restrict a2 = a[2], *__restrict a3 = a[3];
  T *__restrict a4 = a[4], *__restrict a5 = a[5], *__restrict a6 = a[6], *__restrict a7 = a[7];
  T *__restrict a8 = a[8], *__restrict a9 = a[9], *__restrict a10 = a[10], *__restrict a11 = a[11];
  T *__restrict a12 = a[12], *__restrict a13 = a[13], *__restrict a14 = a[14], *__restrict a15 = a[15];
  T *__restrict a16 = a[16], *__restrict a17 = a[17], *__restrict a18 = a[18];
  const T k = T(0.999999), e = T(1e-9);
  for (std::size_t c = begin; c < end; ++c) {
    a0[c] = a0[c] * k + e, a1[c] = a1[c] * k + e, a2[c] = a2[c] * k + e, a3[c] = a3[c] * k + e;
    a4[c] = a4[c] * k + e, a5[c] = a5[c] * k + e, a6[c] = a6[c] * k + e, a7[c] = a7[c] * k + e;
    a8[c] = a8[c] * k + e, a9[c] = a9[c] * k + e, a10[c] = a10[c] * k + e, a11[c] = a11[c] * k + e;
    a12[c] = a12[c] * k + e, a13[c] = a13[c] * k + e, a14[c] = a14[c] * k + e, a15[c] = a15[c] * k + e;
    a16[c] = a16[c] * k + e, a17[c] = a17[c] * k + e, a18[c] = a18[c] * k + e;
  }
}

struct StreamResult {
  std::string test;
  double gbps;
  double gbps_cpu;  // from the slowest rank's CPU time
  double bytes_per_node;  // for copy19: 2*19*8
};

std::vector<StreamResult> run_stream(const int N[3], int repeats) {
  // Same per-rank block as the periodic case would have.
  int grid[3] = {1, 1, 1};
  choose_grid(N, g_size, grid);
  const bool per[3] = {true, true, true};
  const BlockDecomposition b = decompose_uniform(N, grid, per, MPI_COMM_WORLD);
  const std::size_t sx = b.local_nodes[0] + 2, sy = b.local_nodes[1] + 2, sz = b.local_nodes[2] + 2;
  const std::size_t cells = sx * sy * sz;
  std::ptrdiff_t off[kQ];
  for (int i = 0; i < kQ; ++i)
    off[i] = kCx[i] + kCy[i] * static_cast<std::ptrdiff_t>(sx) + kCz[i] * static_cast<std::ptrdiff_t>(sx * sy);
  // 19 + 19 arrays, each cells + 64 aligned, begin sweep at plane 1 so shifted reads stay in range
  std::vector<AlignedBuf *> S, D;
  for (int i = 0; i < kQ; ++i) {
    S.push_back(new AlignedBuf(cells));
    D.push_back(new AlignedBuf(cells));
  }
  double *sp[kQ], *dp[kQ];
  for (int i = 0; i < kQ; ++i) sp[i] = S[i]->p, dp[i] = D[i]->p;
  const std::size_t begin = ((sx * sy + 7) / 8) * 8, end = cells - sx * sy - 8;
  const double sweep_bytes = 2.0 * kQ * 8.0 * static_cast<double>(end - begin);

  std::vector<StreamResult> out;
  auto measure = [&](const char *name, auto &&fn, double bytes, double per_node) {
    fn();  // warm-up
    std::vector<double> bw, bwc;
    for (int r = 0; r < repeats; ++r) {
      MPI_Barrier(MPI_COMM_WORLD);
      const double a = MPI_Wtime(), ca = cpu_seconds();
      const int inner = 3;
      for (int k = 0; k < inner; ++k) fn();
      const double ct = max_over_ranks(cpu_seconds() - ca);
      const double t = max_over_ranks(MPI_Wtime() - a);
      bw.push_back(bytes * inner * g_size / t / 1e9);
      bwc.push_back(bytes * inner * g_size / ct / 1e9);
    }
    out.push_back({name, median(bw), median(bwc), per_node});
  };
  measure("copy19", [&]() { copy19<false>(sp, dp, off, begin, end); }, sweep_bytes, 2.0 * kQ * 8);
  // the in-place (AA) pattern: 19 arrays read and written back at the same
  // cells, no write-allocate traffic; double and float
  measure("inplace19", [&]() { inplace19(sp, begin, end); }, sweep_bytes, 2.0 * kQ * 8);
  // node by node the 19 rows must not share cache sets: one block with the
  // arrays cell_count apart, as the lattice stores them (separate large
  // allocations all start at the same page offset)
  AlignedBuf block(static_cast<std::size_t>(kQ) * cells);
  double *bp[kQ];
  for (int i = 0; i < kQ; ++i) bp[i] = block.p + static_cast<std::size_t>(i) * cells;
  measure("inplace19_nodes", [&]() { inplace19_nodes(bp, begin, end); }, sweep_bytes, 2.0 * kQ * 8);
  {
    std::vector<float *> fp(kQ);
    for (int i = 0; i < kQ; ++i) fp[i] = reinterpret_cast<float *>(dp[i]);  // 2x the cells fit
    for (int i = 0; i < kQ; ++i)
      for (std::size_t c = 0; c < end; ++c) fp[i][c] = 1.0f;
    measure("inplace19_f32", [&]() { inplace19(fp.data(), begin, end); }, sweep_bytes / 2, 2.0 * kQ * 4);
    std::vector<float *> fb(kQ);
    for (int i = 0; i < kQ; ++i) {
      fb[i] = reinterpret_cast<float *>(block.p) + static_cast<std::size_t>(i) * cells;
      for (std::size_t c = 0; c < end; ++c) fb[i][c] = 1.0f;
    }
    measure("inplace19_nodes_f32", [&]() { inplace19_nodes(fb.data(), begin, end); }, sweep_bytes / 2,
            2.0 * kQ * 4);
  }

  // classic STREAM copy / triad on three long arrays (~ same footprint)
  const std::size_t n = cells * 12;
  AlignedBuf a(n), bb(n), c(n);
  double *__restrict pa = a.p;
  double *__restrict pb = bb.p;
  double *__restrict pc = c.p;
  measure("stream_copy", [&]() { for (std::size_t i = 0; i < n; ++i) pc[i] = pa[i]; }, 16.0 * n, 0);
  measure("stream_triad", [&]() { for (std::size_t i = 0; i < n; ++i) pa[i] = pb[i] + 0.5 * pc[i]; }, 24.0 * n,
          0);
  for (auto *p : S) delete p;
  for (auto *p : D) delete p;
  return out;
}

bool has(const std::string &list, const std::string &item) {
  return ("," + list + ",").find("," + item + ",") != std::string::npos;
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  std::string cases = "periodic,flume,flume_deck,stream";
  int repeats = 5, size = 128;
  double seconds = 0.6;
  std::string variants = "trt,trt_les,bgk,trt_les_bulk";
  std::string precisions = "double,single";
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    auto next = [&]() -> std::string {
      if (a + 1 >= argc) {
        if (g_rank == 0) std::fprintf(stderr, "missing value for %s\n", arg.c_str());
        MPI_Abort(MPI_COMM_WORLD, 2);
      }
      return argv[++a];
    };
    if (arg == "--cases") cases = next();
    else if (arg == "--variants") variants = next();
    else if (arg == "--precision") precisions = next();
    else if (arg == "--repeats") repeats = std::max(1, std::atoi(next().c_str()));
    else if (arg == "--seconds") seconds = std::atof(next().c_str());
    else if (arg == "--size") size = std::max(4, std::atoi(next().c_str()));
    else {
      if (g_rank == 0)
        std::fprintf(stderr,
                     "usage: bench_lbm_kernel [--cases periodic,flume,flume_deck,flume_parts,blocked,stream] "
                     "[--variants trt,trt_les,bgk,bgk_les,trt_bulk,trt_les_bulk] [--precision double,single] "
                     "[--repeats R] [--seconds S] [--size N]\n");
      MPI_Finalize();
      return arg == "--help" ? 0 : 2;
    }
  }

  std::vector<CaseSpec> specs;
  if (has(cases, "periodic")) {
    CaseSpec c{"periodic" + std::to_string(size), {size, size, size}, {true, true, true}, {}, {0, 0, 0}};
    specs.push_back(c);
  }
  if (has(cases, "blocked")) {
    CaseSpec c{"blocked" + std::to_string(size) + "_90pct", {size, size, size}, {true, true, true}, {}, {0, 0, 0}, 0.9};
    specs.push_back(c);
  }
  // periodic x, Navier-slip y walls (slip length in dx), no-slip bottom,
  // free-slip top, body force along x
  auto flume = [](const std::string &name, int nx, int ny, int nz, double slip) {
    CaseSpec c{name, {nx, ny, nz}, {true, false, false}, {}, {1e-6, 0, 0}};
    c.faces.face[2].type = c.faces.face[3].type = FaceType::kNavierSlip;
    c.faces.face[2].slip_length = c.faces.face[3].slip_length = slip;
    c.faces.face[4].type = FaceType::kNoSlip;
    c.faces.face[5].type = FaceType::kFreeSlip;
    return c;
  };
  if (has(cases, "flume")) specs.push_back(flume("flume240x300x22", 240, 300, 22, 2.0));
  // the paper flume decks' lattice and faces (inputs/flume/paper: 0.12 x
  // 0.0105 x 0.15 m at dx 0.5 mm, slip length 0.25 mm = 0.5 dx): the Navier
  // side walls are the 240 x 300 faces
  if (has(cases, "flume_deck")) specs.push_back(flume("flume240x21x300", 240, 21, 300, 0.5));
  // flume_parts: the flume deck's lattice with its terms taken away one by
  // one, to say what each costs: all periodic without force (lbmpy's set-up),
  // periodic with the force, the deck with no-slip side walls (no Navier
  // fit, so no capture in the sweep)
  if (has(cases, "flume_parts")) {
    CaseSpec p0{"flume240x21x300_periodic", {240, 21, 300}, {true, true, true}, {}, {0, 0, 0}};
    CaseSpec p1{"flume240x21x300_periodic_force", {240, 21, 300}, {true, true, true}, {}, {1e-6, 0, 0}};
    CaseSpec p2 = flume("flume240x21x300_noslip_y", 240, 21, 300, 0.5);
    p2.faces.face[2].type = p2.faces.face[3].type = FaceType::kNoSlip;
    specs.push_back(p0);
    specs.push_back(p1);
    specs.push_back(p2);
  }
  // The step FluidSolver runs for the pure fluid (5-population halo where it
  // suffices, lbm_halo.h); each variant in every precision of --precision.
  const std::vector<Variant> all_variants = {
      {"trt", CollisionModel::kTRT, 0.0},          {"trt_les", CollisionModel::kTRT, 0.1},
      {"bgk", CollisionModel::kBGK, 0.0},          {"bgk_les", CollisionModel::kBGK, 0.1},
      {"trt_bulk", CollisionModel::kTRT, 0.0, 1.0}, {"trt_les_bulk", CollisionModel::kTRT, 0.1, 1.0}};

  if (g_rank == 0)
    std::printf("%-18s %-12s %-6s %5s %9s %9s %9s %9s %7s %6s %6s\n", "case", "variant", "prec", "ranks", "MLUPS", "min", "max",
                "MLUPS/cpu", "kernel%", "halo%", "walls%");
  for (const CaseSpec &cs : specs) {
    std::vector<Variant> vs;
    for (const Variant &v : all_variants) {
      if (!has(variants, v.name)) continue;
      for (Precision p : {Precision::kDouble, Precision::kSingle}) {
        if (!has(precisions, precision_name(p))) continue;
        Variant w = v;
        w.precision = p;
        vs.push_back(w);
      }
    }
    if (vs.empty()) continue;
    const std::vector<LbmResult> rs = run_lbm(cs, vs, repeats, seconds);
    for (std::size_t k = 0; k < vs.size(); ++k) {
      const Variant &v = vs[k];
      const LbmResult &r = rs[k];
      if (g_rank == 0) {
        std::printf("%-18s %-12s %-6s %5d %9.2f %9.2f %9.2f %9.2f %7.1f %6.1f %6.1f\n", cs.name.c_str(),
                    v.name.c_str(), precision_name(v.precision), g_size, r.mlups_median, r.mlups_min, r.mlups_max, r.mlups_cpu, 100 * r.kernel_share, 100 * r.halo_share,
                    100 * r.walls_share);
        std::printf(
            "BENCH {\"kind\": \"lbm\", \"case\": \"%s\", \"variant\": \"%s\", \"precision\": \"%s\", \"ranks\": %d, \"nodes\": %lld, "
            "\"mlups\": %.4f, \"mlups_cpu\": %.4f, \"mlups_min\": %.4f, \"mlups_max\": %.4f, \"kernel_share\": %.4f, "
            "\"halo_share\": %.4f, \"walls_share\": %.4f, \"steps\": %d, \"repeats\": %d}\n",
            cs.name.c_str(), v.name.c_str(), precision_name(v.precision), g_size,
            static_cast<long long>(cs.N[0]) * cs.N[1] * cs.N[2], r.mlups_median, r.mlups_cpu, r.mlups_min, r.mlups_max,
            r.kernel_share, r.halo_share, r.walls_share, r.steps, r.repeats);
        std::fflush(stdout);
      }
    }
  }
  if (has(cases, "stream")) {
    const int N[3] = {size, size, size};
    const std::vector<StreamResult> s = run_stream(N, repeats);
    if (g_rank == 0) {
      for (const auto &r : s) {
        const double limit = r.bytes_per_node > 0 ? r.gbps * 1e9 / (r.bytes_per_node + 1.0) / 1e6 : 0.0;
        std::printf("%-18s %-8s %5d %9.2f GB/s%s\n", r.test.c_str(), "", g_size, r.gbps,
                    r.bytes_per_node > 0 ? (" -> limit " + std::to_string(limit) + " MLUPS").c_str() : "");
        std::printf("BENCH {\"kind\": \"stream\", \"test\": \"%s\", \"ranks\": %d, \"GBps\": %.4f, "
                    "\"GBps_cpu\": %.4f, \"bytes_per_node\": %.1f}\n",
                    r.test.c_str(), g_size, r.gbps, r.gbps_cpu, r.bytes_per_node > 0 ? r.bytes_per_node + 1.0 : 0.0);
      }
      std::fflush(stdout);
    }
  }
  MPI_Finalize();
  return 0;
}
