// Cost and size of one fluid VTK snapshot (lbm::write_vtk) on the paper
// flume's lattice, per compressor, in one run:
//   build/benchmarks/bench_vtk_output [OUT_DIR] [REPEATS]
// The state imitates a flume snapshot: a grain bed (60 % solid nodes) below
// z = 120 nodes, a log-law stream above it with 5 % turbulent noise, density
// noise of 1e-3. Prints the CPU, then per compressor the median write time
// of REPEATS snapshots (default 5), the bytes on disk and the write rate.
#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "lbm_decomposition.h"
#include "lbm_lattice.h"
#include "lbm_vtk.h"

namespace {

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown CPU";
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  const std::string out = argc > 1 ? argv[1] : (std::filesystem::temp_directory_path() / "bench_vtk").string();
  const int repeats = argc > 2 ? std::max(1, std::atoi(argv[2])) : 5;
  const int N[3] = {240, 21, 300};
  const int grid[3] = {1, 1, 1};
  const bool periodic[3] = {true, false, false};
  lbm::BlockDecomposition b = lbm::decompose_uniform(N, grid, periodic, MPI_COMM_SELF);
  lbm::Lattice lat(N[0], N[1], N[2], b.offset);
  std::mt19937 gen(7);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int bed = 120;
  for (int z = 0; z < N[2]; ++z)
    for (int y = 0; y < N[1]; ++y)
      for (int x = 0; x < N[0]; ++x) {
        const std::size_t c = lat.cell(x, y, z);
        if (z < bed && unit(gen) < 0.6) {
          lat.node_type(c) = lbm::kSolid;
          continue;
        }
        const double ubar = z < bed ? 0.002 : 0.05 * std::log(1.0 + (z - bed) / 2.0) / std::log(91.0);
        const double u[3] = {ubar * (1 + 0.05 * noise(gen)), 0.002 * noise(gen), 0.002 * noise(gen)};
        lat.set_equilibrium(c, 1.0 + 1e-3 * noise(gen), u);
      }
  const double box_lo[3] = {0, 0, 0}, force[3] = {0, 0, 0};
  std::printf("CPU: %s; lattice %d x %d x %d (%.2f M nodes), 1 rank, %d snapshots per compressor, into %s\n",
              cpu_model().c_str(), N[0], N[1], N[2], 1e-6 * N[0] * N[1] * N[2], repeats, out.c_str());
  std::printf("%-6s %-8s %12s %12s %12s\n", "arrays", "compress", "median_ms", "MB_on_disk", "MB_per_s");
  struct Variant {
    const char *name;
    lbm::VtkCompression c;
  };
  for (const bool f64 : {false, true})
    for (const Variant v : {Variant{"none", lbm::VtkCompression::kNone}, Variant{"zlib", lbm::VtkCompression::kZLib},
                            Variant{"lz4", lbm::VtkCompression::kLZ4}}) {
      lbm::VtkOptions opt;
      opt.double_precision = f64;
      opt.compression = v.c;
      std::vector<double> ms;
      double bytes = 0;
      for (int r = 0; r < repeats; ++r) {
        const std::string prefix = out + "/" + v.name + (f64 ? "_f64" : "_f32");
        const auto t0 = std::chrono::steady_clock::now();
        lbm::write_vtk(lat, b, prefix, r, 5e-4, box_lo, 1.0, 1000.0, force, opt);
        ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
        bytes = static_cast<double>(std::filesystem::file_size(lbm::vtk_piece_path(prefix, r, 0)) +
                                    std::filesystem::file_size(lbm::vtk_index_path(prefix, r)));
        std::filesystem::remove(lbm::vtk_piece_path(prefix, r, 0));
      }
      std::sort(ms.begin(), ms.end());
      const double med = ms[ms.size() / 2];
      std::printf("%-6s %-8s %12.1f %12.2f %12.1f\n", f64 ? "f64" : "f32", v.name, med, bytes * 1e-6,
                  bytes * 1e-6 / (med * 1e-3));
    }
  std::error_code ec;
  std::filesystem::remove_all(out, ec);
  MPI_Finalize();
  return 0;
}
