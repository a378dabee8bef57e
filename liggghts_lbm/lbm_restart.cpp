#include "lbm_restart.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <sstream>

#include "lbm_d3q19.h"
#include "lbm_solver.h"

namespace lbm {

namespace {

constexpr char kMagic[8] = {'L', 'B', 'M', 'F', 'L', 'U', 'I', 'D'};
// Version 2 (in-place streaming): populations stored shifted, f - w_i, as the
// lattice holds them (bitwise restarts in single and double precision).
// Version 1 (the two-grid solver): unshifted f; read and converted.
constexpr std::int32_t kVersion = 2;
constexpr std::int32_t kVersionUnshifted = 1;
constexpr std::size_t kHeaderBytes = 8 + 4 + 3 * 4 + 3 * 8 + 8;

template <typename T>
void put(std::vector<char> &b, std::size_t &p, const T &v) {
  std::memcpy(b.data() + p, &v, sizeof(T));
  p += sizeof(T);
}
template <typename T>
T get(const char *b, std::size_t &p) {
  T v;
  std::memcpy(&v, b + p, sizeof(T));
  p += sizeof(T);
  return v;
}

bool close(double a, double b) { return std::fabs(a - b) <= 1e-12 * std::max(std::fabs(a), std::fabs(b)); }

}  // namespace

std::vector<char> pack_fluid_restart(const FluidSolver &solver) {
  const std::vector<double> pops = solver.gather_populations(0, /*shifted=*/true);
  int rank = 0;
  MPI_Comm_rank(solver.decomposition().comm, &rank);
  std::vector<char> blob;
  if (rank != 0) return blob;
  const std::size_t bytes = kHeaderBytes + pops.size() * sizeof(double);
  if (bytes > static_cast<std::size_t>(INT_MAX))
    throw RestartError("fix lbm/fluid: the fluid state (" + std::to_string(bytes) +
                       " bytes) exceeds the 2 GiB a LIGGGHTS restart section can hold");
  blob.resize(bytes);
  std::size_t p = 0;
  std::memcpy(blob.data(), kMagic, 8);
  p += 8;
  put(blob, p, kVersion);
  for (int d = 0; d < 3; ++d) put(blob, p, static_cast<std::int32_t>(solver.decomposition().global_nodes[d]));
  put(blob, p, solver.units().dx());
  put(blob, p, solver.units().dt());
  put(blob, p, solver.units().rho());
  put(blob, p, static_cast<std::int64_t>(solver.steps_done()));
  std::memcpy(blob.data() + p, pops.data(), pops.size() * sizeof(double));
  return blob;
}

std::vector<char> pack_empty_fluid_restart() {
  std::vector<char> blob(kHeaderBytes);
  std::size_t p = 0;
  std::memcpy(blob.data(), kMagic, 8);
  p += 8;
  put(blob, p, kVersion);
  for (int d = 0; d < 3; ++d) put(blob, p, std::int32_t{0});
  put(blob, p, 0.0);
  put(blob, p, 0.0);
  put(blob, p, 0.0);
  put(blob, p, std::int64_t{0});
  return blob;
}

void unpack_fluid_restart(const char *buf, std::size_t size, RestartHeader &h, std::vector<double> &pops) {
  if (size != 0 && size < kHeaderBytes) throw RestartError("fix lbm/fluid: restart data truncated");
  if (std::memcmp(buf, kMagic, 8) != 0)
    throw RestartError("fix lbm/fluid: restart data is not an lbm/fluid state (bad magic)");
  std::size_t p = 8;
  const std::int32_t version = get<std::int32_t>(buf, p);
  if (version != kVersion && version != kVersionUnshifted)
    throw RestartError("fix lbm/fluid: restart data version " + std::to_string(version) + ", this build reads " +
                       std::to_string(kVersionUnshifted) + " and " + std::to_string(kVersion));
  h.version = version;
  for (int d = 0; d < 3; ++d) h.global_nodes[d] = get<std::int32_t>(buf, p);
  h.dx = get<double>(buf, p);
  h.dt = get<double>(buf, p);
  h.rho = get<double>(buf, p);
  h.lbm_steps = get<std::int64_t>(buf, p);
  const std::size_t n = static_cast<std::size_t>(h.global_nodes[0]) * h.global_nodes[1] * h.global_nodes[2] * kQ;
  if (size != 0 && size != kHeaderBytes + n * sizeof(double))
    throw RestartError("fix lbm/fluid: restart data size does not match its lattice");
  pops.resize(n);
  std::memcpy(pops.data(), buf + p, n * sizeof(double));
}

void apply_fluid_restart(FluidSolver &solver, const RestartHeader &h, const std::vector<double> &pops) {
  const int *g = solver.decomposition().global_nodes;
  std::ostringstream why;
  if (h.global_nodes[0] != g[0] || h.global_nodes[1] != g[1] || h.global_nodes[2] != g[2])
    why << "lattice " << h.global_nodes[0] << "x" << h.global_nodes[1] << "x" << h.global_nodes[2]
        << " in the restart file, " << g[0] << "x" << g[1] << "x" << g[2] << " now";
  else if (!close(h.dx, solver.units().dx()))
    why << "dx " << h.dx << " m in the restart file, " << solver.units().dx() << " m now";
  else if (!close(h.dt, solver.units().dt()))
    why << "dt_lbm " << h.dt << " s in the restart file, " << solver.units().dt() << " s now";
  else if (!close(h.rho, solver.units().rho()))
    why << "rho " << h.rho << " kg/m^3 in the restart file, " << solver.units().rho() << " kg/m^3 now";
  if (!why.str().empty())
    throw RestartError("fix lbm/fluid: the restart file's fluid state does not fit this fix (" + why.str() + ")");
  solver.scatter_populations(pops.data(), /*shifted=*/h.version >= 2);
  solver.set_steps_done(static_cast<long>(h.lbm_steps));
}

}  // namespace lbm
