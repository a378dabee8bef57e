// Fluid state in LIGGGHTS restart files (fix lbm/fluid, restart_global = 1).
// The blob is self-describing and independent of the rank count: a header
// (magic, version, global lattice size, dx, dt, rho, LBM steps done) followed
// by all post-collision populations in global node order (x fastest, then y,
// z; 19 per node), shifted by the rest weights (f - w_i) from version 2 on.
// write: the populations are gathered to rank 0 (FluidSolver::gather_populations);
// read: every rank receives the whole blob from LIGGGHTS and takes its block.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace lbm {

class FluidSolver;

class RestartError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct RestartHeader {
  std::int32_t global_nodes[3] = {0, 0, 0};
  double dx = 0.0, dt = 0.0, rho = 0.0;
  std::int64_t lbm_steps = 0;
  std::int32_t version = 2;  // 1: unshifted populations (two-grid solver), 2: shifted f - w_i
};

// Collective. Returns the blob on rank 0 of the solver's communicator, an
// empty vector elsewhere. Throws RestartError if it would exceed the 2 GiB
// that a LIGGGHTS restart section can hold.
std::vector<char> pack_fluid_restart(const FluidSolver &solver);

// Blob of a fix that has no fluid state yet (no run before write_restart):
// a header with a 0 x 0 x 0 lattice, ignored when read back.
std::vector<char> pack_empty_fluid_restart();

// Reads a blob (as written by pack_fluid_restart) into header + populations.
// `size` may be 0 if unknown (LIGGGHTS hands restart() no size); then the
// sizes in the header are trusted. An empty blob gives global_nodes 0 0 0
// and no populations.
void unpack_fluid_restart(const char *buf, std::size_t size, RestartHeader &header, std::vector<double> &populations);

// Checks that a restart blob fits this solver (same lattice, dx, dt, rho to
// 1e-12 relative) and loads it. Throws RestartError naming the mismatch.
void apply_fluid_restart(FluidSolver &solver, const RestartHeader &header, const std::vector<double> &populations);

}  // namespace lbm
