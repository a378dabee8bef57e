/* fix lbm/couple: resolved coupling of the lbm/fluid fluid with LIGGGHTS
   sphere atoms and fix multisphere bodies (paper section 2.2).

     fix ID group lbm/couple fluid FLUIDFIX_ID [shrink Sk] [buoyancy yes|no]
         [refill eq|eq+neq] [conversion yes|no] [galilean yes|no]
         [interpolation bouzidi|simple] [average yes|no] [geometry_tolerance D]

   The geometry, Bouzidi links and momentum exchange live in the LIGGGHTS-free
   lbm::coupling::ParticleCoupling (coupling_core.h); this fix gathers the
   particles, hands them to the fluid as a CouplingHook, reduces the per-body
   force/torque over ranks, averages the current and previous LBM steps and
   applies the result to the atoms every DEM step (post_force). Documentation:
   docs/coupling.md. Define it AFTER the lbm/fluid fix. */

#ifdef FIX_CLASS

FixStyle(lbm/couple,FixLbmCouple)

#else

#ifndef LMP_FIX_LBM_COUPLE_H
#define LMP_FIX_LBM_COUPLE_H

#include <string>
#include <vector>

#include "coupling_core.h"
#include "fix.h"
#include "lbm_coupling_hook.h"

namespace LAMMPS_NS {

class FixLbmFluid;
class FixMultisphere;

class FixLbmCouple : public Fix {
 public:
  FixLbmCouple(class LAMMPS *, int, char **);
  ~FixLbmCouple() override;
  int setmask() override;
  void init() override;
  void setup(int) override;
  void post_force(int) override;
  double compute_vector(int) override;
  void grow_arrays(int) override;
  void copy_arrays(int, int, int) override;
  double memory_usage() override;
  // Restart (restart_global): the held and previous-step forces, the body
  // index space, the thermo vector and the spheres/bodies of the last LBM
  // step, so that a run continued from a restart file repeats the straight
  // run bitwise (with fix lbm/fluid's populations).
  void write_restart(FILE *fp) override;
  void restart(char *buf) override;

  // Global vector (thermo: f_ID[k], 1-based):
  //  1-3 total hydrodynamic force [N] (held average), 4-6 total torque [N m],
  //  7 links, 8 simple-bounce-back fallbacks, 9 solid nodes, 10 refilled
  //  (uncovered) nodes, 11 covered nodes (last LBM step), 12 mass change of the
  //  last LBM step [kg], 13 cumulative mass change [kg], 14-16 total buoyancy
  //  [N], 17 bodies coupled, 18-20 cumulative coupling time [s]: flagging,
  //  refill, links+momentum exchange; 21 cumulative kernel (stream+collide)
  //  time [s] measured between before_collide and after_step; 22 bodies whose
  //  geometry was rebuilt at the last LBM step, 23 of which moved beyond
  //  geometry_tolerance (or were new); 24 cumulative link search time [s]
  //  (part of 20), 25 cumulative count of body rebuilds.
  enum { kVectorSize = 25 };

  // Per-atom array (dump f_ID[k]): 1-3 force and 4-6 torque this fix adds to
  // the atom, 7-9 and 10-12 the hydrodynamic force and torque of the atom's
  // whole body (held average, SI; for plain spheres the same as 1-6 less
  // buoyancy).
  enum { kPerAtomCols = 12 };

 private:
  class Hook : public lbm::CouplingHook {
   public:
    explicit Hook(FixLbmCouple *f) : fix(f) {}
    bool prepare_geometry(lbm::FluidContext &ctx) override { return fix->hook_prepare_geometry(ctx); }
    bool changes_reach_halo(const lbm::FluidContext &ctx) const override { return fix->hook_changes_reach_halo(ctx); }
    void invalidate_changed_wall_rows(lbm::FluidContext &ctx) const override { fix->hook_invalidate_changed_wall_rows(ctx); }
    void update_geometry(lbm::FluidContext &ctx) override { fix->hook_update_geometry(ctx); }
    void before_collide(lbm::FluidContext &ctx) override { fix->hook_before_collide(ctx); }
    void after_step(lbm::FluidContext &ctx) override { fix->hook_after_step(ctx); }
    FixLbmCouple *fix;
  };
  friend class Hook;

  bool hook_prepare_geometry(lbm::FluidContext &ctx);
  bool hook_changes_reach_halo(const lbm::FluidContext &ctx) const;
  void hook_invalidate_changed_wall_rows(lbm::FluidContext &ctx) const;
  void hook_update_geometry(lbm::FluidContext &ctx);
  void hook_before_collide(lbm::FluidContext &ctx);
  void hook_after_step(lbm::FluidContext &ctx);
  void gather_particles(const lbm::FluidContext &ctx);
  int body_index_of_atom(int i) const;
  [[noreturn]] void fail_all(const std::string &msg);

  std::string fluid_id_;
  double shrink_ = 0.0;
  bool buoyancy_ = true;
  bool average_ = true;
  lbm::coupling::CouplingOptions options_;

  FixLbmFluid *fluid_ = nullptr;
  FixMultisphere *ms_ = nullptr;
  class FixGravity *gravity_ = nullptr;
  Hook hook_;
  bool hook_registered_ = false;
  bool prepared_ = false;  // this LBM step's particles gathered by hook_prepare_geometry
  lbm::coupling::ParticleCoupling core_;

  // Body index space: multisphere bodies by tag (tag - 1), then plain sphere
  // atoms by atom tag (ms_tag_max + tag - 1).
  int ms_tag_max_ = 0;
  int n_index_ = 0;
  std::vector<double> body_volume_;   // DEM volume per index [m^3]
  std::vector<double> body_xcm_;      // SI xcm per index (for the per-atom moment arm)
  std::vector<int> body_natoms_;      // atoms per index in the group
  std::vector<double> f_now_, f_prev_, f_held_;  // 6 per index, SI
  bool have_prev_ = false;
  bool have_held_ = false;
  // stats (global, last LBM step)
  double stats_[kVectorSize] = {};
  double t_kernel_start_ = 0.0;
  double kernel_time_ = 0.0;
  double mass_cumulative_ = 0.0;
  double buoy_total_[3] = {0, 0, 0};
  int nmax_ = 0;
  // from a restart file: the particles as the fluid saw them at the last LBM
  // step, flagged once before the first step (no spurious cover/refill)
  std::vector<lbm::coupling::Sphere> restart_spheres_;
  std::vector<lbm::coupling::Body> restart_bodies_;
  std::vector<lbm::coupling::ParticleCoupling::CachedBody> restart_cache_;  // version 3 files
  bool restore_flags_ = false;
};

}  // namespace LAMMPS_NS

#endif
#endif
