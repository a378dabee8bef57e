// Interface between the fluid fix (lbm/fluid) and anything that adds
// boundaries inside the fluid, such as the particle coupling (lbm/couple).
// The fluid fix owns the lattice and calls every registered hook once per LBM
// step, in the step order documented in lbm_lattice.h.
#pragma once

#include <cmath>

#include "lbm_lattice.h"
#include "lbm_units.h"

namespace lbm {

struct FluidContext {
  Lattice &lattice;              // this rank's block (owned nodes + one ghost layer)
  const UnitConverter &units;    // SI <-> lattice
  double node0_position[3];      // SI position of the centre of local node (0,0,0)
  double box_lo[3];              // SI lower corner of the global box
  double box_hi[3];              // SI upper corner of the global box
  bool periodic[3];              // periodic box dimensions
  double body_force[3];          // fluid body force density, lattice units
  double body_acceleration_si[3];  // acceleration the fluid receives as body force [m/s^2]
  long lbm_step;                 // LBM steps done so far
  // Set by a caller whose next call after before_collide is the sweep
  // (FluidSolver): a hook may then add a uniform removal from every fluid
  // node's rest population to rest_removal instead of sweeping the lattice
  // itself; the sweep applies it as it reads those populations
  // (CollisionParams::rest_removal), with the same arithmetic.
  bool sweep_follows = false;
  double rest_removal = 0.0;
  // Faces 2d + s (s = 0 lower, 1 upper) of this block whose ghost layer holds
  // copies of owned nodes (a neighbour rank's or a periodic image), not walls.
  bool ghost_copy[6] = {true, true, true, true, true, true};
  // Box lengths in nodes, the periods of the global node index space (the
  // fluid fix checked at set-up that each is a whole number of dx).
  void global_length(double length[3]) const {
    for (int d = 0; d < 3; ++d) length[d] = static_cast<double>(std::llround((box_hi[d] - box_lo[d]) / units.dx()));
  }
};

class CouplingHook {
 public:
  virtual ~CouplingHook() = default;
  // Called every LBM step before the step's first halo exchange. True:
  // update_geometry may change owned nodes this step, and FluidSolver
  // exchanges the full halo before and after it unless changes_reach_halo
  // says false on every rank. False: the solid geometry
  // is unchanged this step, update_geometry will neither change a node nor
  // read a population, and FluidSolver exchanges only what the sweep reads
  // (the 5-population halo, once). FluidSolver takes the maximum over ranks.
  virtual bool prepare_geometry(FluidContext & /*context*/) { return true; }
  // After prepare_geometry returned true: whether this step's changes may
  // reach a face whose ghost layer copies owned nodes (FluidContext::
  // ghost_copy): then update_geometry reads ghost cells in full (the refill's
  // moments) and the copies of changed nodes must be renewed, so FluidSolver
  // exchanges the full halo before and after it. False (on every rank): the
  // changes stay inside the block, away from its copied faces, and the
  // 5-population halo once is enough, as without changes.
  virtual bool changes_reach_halo(const FluidContext & /*context*/) const { return true; }
  // After update_geometry, on a rank where prepare_geometry returned true:
  // mark the wall-capture rows whose nodes this step's changes may have
  // touched (Lattice::invalidate_wall_capture_rows). Default: all of them.
  virtual void invalidate_changed_wall_rows(FluidContext &context) const { context.lattice.invalidate_wall_captures(); }
  // Phase 1, called every LBM step right after the (first) halo exchange,
  // before the box-face walls: update the solid flags and change OWNED nodes
  // only (remove covered nodes, refill uncovered ones), reading ghost cells as
  // the halo left them. FluidSolver then exchanges the halo a second time, so
  // ghost copies of refilled nodes equal their owner's values exactly.
  virtual void update_geometry(FluidContext & /*context*/) {}
  // Phase 2, called every LBM step after the second halo exchange and the
  // box-face walls, before stream_collide: cut the links and write the
  // bounce-back values into the pull slots (see lbm_lattice.h). Must not change owned
  // fluid populations nor the ghost copies of fluid nodes.
  virtual void before_collide(FluidContext &context) = 0;
  // Called after stream_collide (which flips the lattice's phase).
  virtual void after_step(FluidContext & /*context*/) {}
};

}  // namespace lbm
