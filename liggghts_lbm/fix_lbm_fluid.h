/* fix lbm/fluid: D3Q19 lattice-Boltzmann fluid on the LIGGGHTS box.
   Thin LIGGGHTS adapter around lbm::FluidSolver (lbm_solver.h); keyword
   parsing and unit derivation live in lbm_fluid_config.h. Documentation:
   docs/fix_lbm_fluid.md. */

#ifdef FIX_CLASS

FixStyle(lbm/fluid,FixLbmFluid)

#else

#ifndef LMP_FIX_LBM_FLUID_H
#define LMP_FIX_LBM_FLUID_H

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "fix.h"
#include "lbm_coupling_hook.h"
#include "lbm_fluid_config.h"
#include "lbm_restart.h"
#include "lbm_solver.h"
#include "lbm_units.h"

namespace LAMMPS_NS {

class FixLbmFluid : public Fix {
 public:
  FixLbmFluid(class LAMMPS *, int, char **);
  ~FixLbmFluid() override;
  int setmask() override;
  void init() override;
  void setup(int) override;
  void post_force(int) override;
  void write_restart(FILE *) override;
  void restart(char *) override;
  double compute_vector(int) override;

  // ---- interface for the particle coupling (fix lbm/couple) -------------
  // The solver exists from the first init() on (the first run/minimize);
  // solver() raises an error before that.
  bool has_solver() const { return static_cast<bool>(solver_); }
  lbm::FluidSolver &solver();
  // Registered hooks are called every LBM step (lbm_coupling_hook.h); may be
  // called before the solver exists. Not owned.
  void add_coupling_hook(lbm::CouplingHook *hook);
  void remove_coupling_hook(lbm::CouplingHook *hook);
  const lbm::UnitConverter &units() const { return derived_.units; }
  // SI acceleration [m/s^2] applied to the fluid as body force (after
  // gravity_from's component selection); valid from the first setup() on.
  const double *body_acceleration_si() const { return body_accel_si_; }
  int every() const { return derived_.every; }       // DEM steps per LBM step
  double dt_lbm() const { return derived_.dt_lbm; }   // [s]
  const lbm::FluidConfig &config() const { return config_; }
  const lbm::DerivedParameters &derived() const { return derived_; }
  // True if the fluid made an LBM step during the current DEM timestep.
  bool stepped_this_timestep() const { return last_step_timestep_ == current_timestep(); }

  enum { kVectorSize = 18 };  // 1-11 diagnostics, 12-18 phase timings (docs/fix_lbm_fluid.md)

 private:
  bigint current_timestep() const;
  void create_solver();
  void update_body_force();
  void write_profile();
  void write_vtk_output();
  void print(const std::string &text);
  [[noreturn]] void fail_all(const std::string &msg);
  // a solver error as the run's error, with the DEM step (`where` is appended to it)
  [[noreturn]] void fail_solver(const lbm::SolverError &e, const char *where);

  lbm::FluidConfig config_;
  lbm::DerivedParameters derived_;
  lbm::BoxBoundaries faces_;
  int global_nodes_[3] = {0, 0, 0};
  double box_lo_[3] = {0, 0, 0}, box_hi_[3] = {0, 0, 0};  // box and sub-domain the lattice was built for
  double sub_lo_[3] = {0, 0, 0}, sub_hi_[3] = {0, 0, 0};
  double body_accel_si_[3] = {0, 0, 0};
  std::unique_ptr<lbm::FluidSolver> solver_;
  std::vector<lbm::CouplingHook *> hooks_;
  // restart data read before the solver existed
  bool have_restart_ = false;
  lbm::RestartHeader restart_header_;
  std::vector<double> restart_pops_;
  // cached diagnostics for compute_vector
  lbm::FluidDiagnostics diag_;
  long diag_lbm_step_ = -1;
  bigint diag_timestep_ = -1;
  bigint last_step_timestep_ = -1;
  bool printed_ = false;
  FILE *profile_fp_ = nullptr;
};

}  // namespace LAMMPS_NS

#endif
#endif
