// FluidSolver: one rank's share of the LBM fluid, independent of LIGGGHTS.
// Owns the Lattice block, the collision parameters, the box-face boundaries,
// the halo exchange and the list of coupling hooks, and runs one LBM step in
// the order of lbm_lattice.h:
//   halo exchange -> box-face walls -> stream_collide (in place, flips the
//   phase) -> (every check_every steps) global checks; with coupling hooks:
//   hooks' prepare_geometry (does any hook change the geometry this step?
//   reduced over ranks) -> halo exchange -> hooks' update_geometry (owned
//   nodes only) -> second halo exchange -> box-face walls -> hooks'
//   before_collide -> stream_collide -> hooks' after_step -> (every
//   check_every steps) global checks. When no hook changes the geometry, or
//   the changes stay away from every copied face on every rank
//   (CouplingHook::changes_reach_halo), the step exchanges the 5-population
//   halo once (no second exchange).
// All collective calls are marked; every rank must make them together.
#pragma once

#include <mpi.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_coupling_hook.h"
#include "lbm_decomposition.h"
#include "lbm_lattice.h"
#include "lbm_units.h"

namespace lbm {

class HaloExchange;

// Thrown on all ranks alike (after a collective check) when the fluid state
// is unphysical: NaN/Inf or Mach above the limit.
class SolverError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct SolverParams {
  double box_lo[3] = {0, 0, 0};     // SI
  double box_hi[3] = {0, 0, 0};     // SI
  UnitConverter units;
  CollisionParams collision;        // force is overwritten from body_acceleration_si
  BoxBoundaries faces;
  double body_acceleration_si[3] = {0, 0, 0};
  double init_velocity_si[3] = {0, 0, 0};
  double mach_limit = 0.3;
  int check_every = 100;            // LBM steps between global NaN/Mach checks (0 = never)
  Precision precision = Precision::kDouble;  // population storage and kernel arithmetic
};

// Global fluid diagnostics in SI units (collective to compute).
struct FluidDiagnostics {
  double mass = 0.0;                 // [kg]
  double momentum[3] = {0, 0, 0};    // [kg m/s]
  double max_speed = 0.0;            // [m/s]
  double max_mach = 0.0;
  double mean_velocity[3] = {0, 0, 0};  // momentum / mass [m/s]
  long long fluid_nodes = 0;
  long long nonfinite_node = -1;     // global linear node index (x fastest) of the first NaN/Inf, -1 if none
  long long max_speed_node = -1;     // global linear node index of the max speed
  double max_density_deviation = 0.0;  // max |rho / rho0 - 1| over fluid nodes (acoustic/compression noise)
  long long max_density_node = -1;   // global linear node index of that maximum
};

// Wall-clock split of step() (seconds, cumulative, this rank).
struct StepTiming {
  double halo = 0.0;      // halo exchanges / periodic copies (both of a coupled step)
  double walls = 0.0;     // box-face boundaries
  double geometry = 0.0;  // hooks' prepare_geometry (with its reduction) and update_geometry
  double links = 0.0;     // hooks' before_collide
  double kernel = 0.0;    // stream_collide
  double after = 0.0;     // hooks' after_step
  double checks = 0.0;    // periodic NaN/Mach checks
  long steps = 0;
  double total() const { return halo + walls + geometry + links + kernel + after + checks; }
};

class FluidSolver {
 public:
  // decomp: this rank's block (lbm::decompose_block). Collective (the halo
  // exchange duplicates the communicator).
  FluidSolver(const BlockDecomposition &decomp, const SolverParams &params);
  ~FluidSolver();
  FluidSolver(const FluidSolver &) = delete;
  FluidSolver &operator=(const FluidSolver &) = delete;

  // One LBM step (collective). Throws SolverError from the periodic checks.
  void step();

  // Coupling hooks, called in registration order. Not owned. Register them
  // on all ranks alike: with hooks, step() uses the full 19-population halo
  // (HaloMode::kAll) twice in a step whose geometry changes and the
  // 5-population kInward halo once otherwise (where that suffices, see the
  // constructor), so the hooks must match across ranks.
  void add_hook(CouplingHook *hook);
  void remove_hook(CouplingHook *hook);

  Lattice &lattice() { return lattice_; }
  const Lattice &lattice() const { return lattice_; }
  const BlockDecomposition &decomposition() const { return decomp_; }
  HaloExchange &halo() { return *halo_; }
  const UnitConverter &units() const { return params_.units; }
  const SolverParams &params() const { return params_; }
  const CollisionParams &collision() const { return collision_; }

  // Body acceleration [m/s^2]; sets the lattice force density accordingly.
  void set_body_acceleration_si(const double a[3]);
  const double *body_acceleration_si() const { return params_.body_acceleration_si; }
  const double *body_force_lattice() const { return collision_.force; }

  long steps_done() const { return steps_; }
  // Coupled steps that exchanged the full halo twice (a hook changed the
  // geometry within reach of a copied face); the others exchanged the
  // 5-population halo once.
  long full_halo_steps() const { return full_halo_steps_; }
  const StepTiming &timing() const { return timing_; }
  void reset_timing() { timing_ = StepTiming(); }
  void set_steps_done(long n) { steps_ = n; }

  // Context handed to the hooks (also usable by output code).
  FluidContext context();

  // SI position of the centre of global node (i, j, k).
  void node_position(long long i, long long j, long long k, double x[3]) const;
  void global_index_to_ijk(long long g, long long ijk[3]) const;
  // Text naming a node: "node (i, j, k) at (x, y, z) m".
  std::string describe_node(long long global_index) const;

  // Collective: global diagnostics from the current state (one sweep).
  FluidDiagnostics diagnostics() const;
  // Collective: NaN/Inf and Mach checks; throws SolverError on all ranks.
  void check_state();
  double last_checked_mach() const { return last_mach_; }

  // Collective: plane averages along `axis` over fluid nodes; on return every
  // rank holds n_axis rows of {ux, uy, uz, rho} (SI; rho in kg/m^3) and the
  // number of fluid nodes per layer.
  void plane_profile(int axis, std::vector<double> &rows, std::vector<long long> &count) const;
  // The force the fluid exerts on the wall faces (add_face_forces,
  // lbm_boundary.h) per plane along `axis`, taken during the next step
  // (between the walls and the sweep; it costs one pass over the face nodes
  // then, nothing otherwise). face_forces() (collective) returns it, 3
  // components per plane, lattice units, summed over ranks, of the last
  // step that took them; empty before the first.
  void request_face_forces(int axis) { face_force_axis_ = axis; }
  std::vector<double> face_forces() const;

  // Restart support, global node order (x fastest, then y, then z; 19
  // post-collision populations per node, lbm_d3q19.h order), independent of
  // the rank count and of the lattice's phase. shifted: the stored values
  // f - w_i (exact in both precisions, so a restart continues bitwise),
  // otherwise f. Collective: returns the whole lattice on `root`, an empty
  // vector elsewhere.
  std::vector<double> gather_populations(int root, bool shifted = false) const;
  // Every rank passes the whole global array; each takes its block.
  void scatter_populations(const double *global, bool shifted = false);

 private:
  void take_face_forces();  // step(): after the walls, if requested
  void apply_force();

  BlockDecomposition decomp_;
  SolverParams params_;
  CollisionParams collision_;
  Lattice lattice_;
  std::unique_ptr<HaloExchange> halo_;         // HaloMode::kAll (fields, node types, coupled runs)
  std::unique_ptr<HaloExchange> halo_inward_;  // HaloMode::kInward for step() when sufficient; may be null
  std::vector<CouplingHook *> hooks_;
  long steps_ = 0;
  long full_halo_steps_ = 0;
  int face_force_axis_ = -1;             // request_face_forces: the axis, for the next step; -1 none
  int face_force_taken_axis_ = -1;       // of face_force_rows_ (this rank's part); -1 none
  std::vector<double> face_force_rows_;
  StepTiming timing_;
  double last_mach_ = 0.0;
  long last_mach_step_ = -1;
};

}  // namespace lbm
