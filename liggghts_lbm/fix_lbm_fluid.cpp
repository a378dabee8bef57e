/* fix lbm/fluid: see fix_lbm_fluid.h and docs/fix_lbm_fluid.md. */

#include "fix_lbm_fluid.h"

#include <mpi.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <sstream>

#include "comm.h"
#include "domain.h"
#include "error.h"
#include "fix_gravity.h"
#include "modify.h"
#include "update.h"

#include "lbm_decomposition.h"
#include "lbm_vtk.h"

using namespace LAMMPS_NS;
using namespace FixConst;

FixLbmFluid::FixLbmFluid(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg) {
  restart_global = 1;
  vector_flag = 1;
  size_vector = kVectorSize;
  global_freq = 1;
  extvector = 0;
  time_depend = 1;

  std::vector<std::string> args;
  for (int i = 3; i < narg; ++i) args.emplace_back(arg[i]);
  try {
    config_ = lbm::parse_fluid_config(args);
  } catch (const std::exception &e) {
    fail_all(e.what());
  }
  if (std::strcmp(update->unit_style, "si") != 0)
    fail_all(std::string("Fix lbm/fluid requires 'units si' (its keywords are SI), found units ") +
             update->unit_style);
  if (domain->triclinic) fail_all("Fix lbm/fluid requires an orthogonal simulation box");
}

FixLbmFluid::~FixLbmFluid() {
  if (profile_fp_) std::fclose(profile_fp_);
}

int FixLbmFluid::setmask() { return POST_FORCE; }

bigint FixLbmFluid::current_timestep() const { return update->ntimestep; }

void FixLbmFluid::print(const std::string &text) {
  if (comm->me != 0) return;
  if (screen) std::fputs(text.c_str(), screen);
  if (logfile) std::fputs(text.c_str(), logfile);
}

void FixLbmFluid::fail_solver(const lbm::SolverError &e, const char *where) {
  std::ostringstream s;
  s << "Fix lbm/fluid: " << e.what() << " [DEM step " << update->ntimestep << where << "]";
  fail_all(s.str());
}

void FixLbmFluid::fail_all(const std::string &msg) {
  error->all(FLERR, msg.c_str());
  std::abort();  // not reached: error->all terminates
}

lbm::FluidSolver &FixLbmFluid::solver() {
  if (!solver_) fail_all("Fix lbm/fluid: the fluid solver is created at the first run; it is not available yet");
  return *solver_;
}

void FixLbmFluid::add_coupling_hook(lbm::CouplingHook *hook) {
  for (lbm::CouplingHook *h : hooks_)
    if (h == hook) return;
  hooks_.push_back(hook);
  if (solver_) solver_->add_hook(hook);
}

void FixLbmFluid::remove_coupling_hook(lbm::CouplingHook *hook) {
  for (std::size_t i = 0; i < hooks_.size(); ++i)
    if (hooks_[i] == hook) {
      hooks_.erase(hooks_.begin() + static_cast<long>(i));
      break;
    }
  if (solver_) solver_->remove_hook(hook);
}

void FixLbmFluid::init() {
  // (re)derive the time step from the current DEM timestep: checks
  // commensurability, tau and the expected Mach number
  lbm::DerivedParameters d;
  try {
    d = lbm::derive_parameters(config_, update->dt);
  } catch (const std::exception &e) {
    fail_all(e.what());
  }
  if (solver_) {
    if (d.every != derived_.every || std::fabs(d.dt_lbm - derived_.dt_lbm) > 1e-12 * derived_.dt_lbm) {
      std::ostringstream s;
      s << "Fix lbm/fluid: the DEM timestep changed to " << update->dt << " s since the fluid was set up with dt_lbm "
        << derived_.dt_lbm << " s = " << derived_.every << " DEM steps; the fluid time step cannot change";
      fail_all(s.str());
    }
    int changed = 0;
    for (int k = 0; k < 3; ++k)
      if (domain->boxlo[k] != box_lo_[k] || domain->boxhi[k] != box_hi_[k] || domain->sublo[k] != sub_lo_[k] ||
          domain->subhi[k] != sub_hi_[k])
        changed = 1;
    int any_changed = 0;
    MPI_Allreduce(&changed, &any_changed, 1, MPI_INT, MPI_MAX, world);
    if (any_changed)
      fail_all("Fix lbm/fluid: the simulation box or the processor sub-domains changed since the fluid was set up "
               "(change_box, fix deform or load balancing are not supported with lbm/fluid)");
    return;
  }
  derived_ = d;
  for (int k = 0; k < 3; ++k) {
    box_lo_[k] = domain->boxlo[k];
    box_hi_[k] = domain->boxhi[k];
    sub_lo_[k] = domain->sublo[k];
    sub_hi_[k] = domain->subhi[k];
  }
  create_solver();
  // body force now if the gravity fix has been initialised already (defined
  // before this fix); always refreshed in setup(), after every fix's init()
  if (config_.gravity_mode == lbm::GravityMode::kNone ||
      modify->find_fix(config_.gravity_fix.c_str()) < modify->find_fix(id))
    update_body_force();
}

void FixLbmFluid::create_solver() {
  for (int d = 0; d < 3; ++d)
    for (int side = 0; side < 2; ++side)
      if (domain->boundary[d][side] > 1)
        fail_all(std::string("Fix lbm/fluid: the box face ") + lbm::face_name(2 * d + side) +
                 " is shrink-wrapped (boundary s or m); the lattice needs a fixed box: use boundary p or f");
  try {
    lbm::lattice_extent(domain->boxlo, domain->boxhi, config_.dx, global_nodes_);
    bool periodic[3];
    for (int d = 0; d < 3; ++d) periodic[d] = domain->periodicity[d] != 0;
    faces_ = lbm::resolve_boundaries(config_, periodic, derived_.units);
  } catch (const std::exception &e) {
    fail_all(e.what());
  }
  bool periodic[3];
  for (int d = 0; d < 3; ++d) periodic[d] = domain->periodicity[d] != 0;
  lbm::BlockDecomposition decomp;
  try {
    decomp = lbm::decompose_block(global_nodes_, domain->boxlo, config_.dx, domain->sublo, domain->subhi,
                                  comm->procgrid, comm->myloc, periodic, world);
  } catch (const std::exception &e) {
    fail_all(std::string("Fix lbm/fluid: lattice decomposition failed: ") + e.what());
  }

  lbm::SolverParams p;
  for (int d = 0; d < 3; ++d) {
    p.box_lo[d] = domain->boxlo[d];
    p.box_hi[d] = domain->boxhi[d];
    p.init_velocity_si[d] = config_.init_velocity[d];
    p.body_acceleration_si[d] = 0.0;
  }
  p.units = derived_.units;
  p.collision = derived_.collision;
  p.faces = faces_;
  p.mach_limit = config_.mach_limit;
  p.check_every = config_.check_every;
  p.precision = config_.precision;
  try {
    solver_ = std::make_unique<lbm::FluidSolver>(decomp, p);
  } catch (const std::exception &e) {
    error->one(FLERR, (std::string("Fix lbm/fluid: ") + e.what()).c_str());
  }
  for (lbm::CouplingHook *h : hooks_) solver_->add_hook(h);

  if (have_restart_) {
    try {
      lbm::apply_fluid_restart(*solver_, restart_header_, restart_pops_);
    } catch (const std::exception &e) {
      fail_all(e.what());
    }
    std::ostringstream s;
    s << "fix lbm/fluid: fluid state read from the restart file (" << restart_header_.lbm_steps
      << " LBM steps done)\n";
    print(s.str());
    have_restart_ = false;
    restart_pops_.clear();
    restart_pops_.shrink_to_fit();
  }
}

void FixLbmFluid::update_body_force() {
  double g[3] = {0, 0, 0};
  if (config_.gravity_mode != lbm::GravityMode::kNone) {
    const int ifix = modify->find_fix(config_.gravity_fix.c_str());
    if (ifix < 0) fail_all("Fix lbm/fluid: gravity_from: no fix with ID '" + config_.gravity_fix + "'");
    Fix *f = modify->fix[ifix];
    FixGravity *grav = std::strcmp(f->style, "gravity") == 0 ? dynamic_cast<FixGravity *>(f) : nullptr;
    if (!grav)
      fail_all("Fix lbm/fluid: gravity_from: fix '" + config_.gravity_fix + "' is of style " + f->style +
               ", not gravity");
    grav->get_gravity(g);  // direction * magnitude [m/s^2], set by FixGravity::init
  }
  lbm::body_acceleration(config_, g, body_accel_si_);
  if (solver_) solver_->set_body_acceleration_si(body_accel_si_);
}

void FixLbmFluid::setup(int /*vflag*/) {
  update_body_force();
  if (!printed_) {
    printed_ = true;
    std::ostringstream s;
    s << lbm::describe(config_, derived_, faces_, global_nodes_);
    s << "  body acceleration = (" << body_accel_si_[0] << ", " << body_accel_si_[1] << ", " << body_accel_si_[2]
      << ") m/s^2";
    if (config_.gravity_mode != lbm::GravityMode::kNone) s << " (from fix " << config_.gravity_fix << ")";
    const double *f = solver_->body_force_lattice();
    s << " -> lattice force (" << f[0] << ", " << f[1] << ", " << f[2] << ")\n";
    s << "  decomposition: " << solver_->decomposition().proc_grid[0] << " x "
      << solver_->decomposition().proc_grid[1] << " x " << solver_->decomposition().proc_grid[2] << " ranks\n";
    print(s.str());
  }
}

void FixLbmFluid::post_force(int /*vflag*/) {
  if (update->ntimestep % derived_.every != 0) return;
  // the profile written after this step carries the wall faces' force, taken during it
  if (config_.profile_every > 0 && (solver_->steps_done() + 1) % config_.profile_every == 0)
    solver_->request_face_forces(config_.profile_axis);
  try {
    solver_->step();
  } catch (const lbm::SolverError &e) {
    fail_solver(e, "");
  }
  last_step_timestep_ = update->ntimestep;
  const long n = solver_->steps_done();
  if (config_.profile_every > 0 && n % config_.profile_every == 0) write_profile();
  if (config_.vtk_every > 0 && n % config_.vtk_every == 0) write_vtk_output();
}

void FixLbmFluid::write_profile() {
  std::vector<double> rows;
  std::vector<long long> count;
  const int axis = config_.profile_axis;
  solver_->plane_profile(axis, rows, count);
  const std::vector<double> faces = solver_->face_forces();  // lattice units, 3 per layer (empty: not taken)
  if (comm->me != 0) return;
  if (!profile_fp_) {
    profile_fp_ = std::fopen(config_.profile_file.c_str(), "w");
    if (!profile_fp_) error->one(FLERR, ("Fix lbm/fluid: cannot open profile file " + config_.profile_file).c_str());
    std::fprintf(profile_fp_, "# fix %s lbm/fluid plane-averaged profile along %c: index position[m] ux uy uz [m/s] "
                 "rho[kg/m^3] fluid_nodes wall_fx wall_fy wall_fz [N] (the fluid's force on the box's wall faces "
                 "in the layer)\n", id, 'x' + axis);
  }
  std::fprintf(profile_fp_, "# lbm_step %ld timestep " BIGINT_FORMAT "\n", solver_->steps_done(),
               update->ntimestep);
  for (std::size_t k = 0; k < count.size(); ++k) {
    const double pos = domain->boxlo[axis] + (static_cast<double>(k) + 0.5) * config_.dx;
    double wf[3] = {NAN, NAN, NAN};  // not taken during the last step
    if (faces.size() == 3 * count.size())
      for (int e = 0; e < 3; ++e) wf[e] = solver_->params().units.force_to_si(faces[3 * k + e]);
    std::fprintf(profile_fp_, "%zu %.17g %.17g %.17g %.17g %.17g %lld %.17g %.17g %.17g\n", k, pos, rows[4 * k],
                 rows[4 * k + 1], rows[4 * k + 2], rows[4 * k + 3], count[k], wf[0], wf[1], wf[2]);
  }
  std::fflush(profile_fp_);
}

void FixLbmFluid::write_vtk_output() {
  lbm::VtkOptions opt;
  opt.double_precision = config_.vtk_double;
  opt.compression = config_.vtk_compression;
  const lbm::UnitConverter &u = solver_->units();
  try {
    lbm::write_vtk(solver_->lattice(), solver_->decomposition(), config_.vtk_prefix, solver_->steps_done(), u.dx(),
                   domain->boxlo, u.velocity_to_si(1.0), u.density_to_si(1.0), solver_->body_force_lattice(), opt);
  } catch (const std::exception &e) {
    fail_all(std::string("Fix lbm/fluid: VTK output failed: ") + e.what());
  }
}

void FixLbmFluid::write_restart(FILE *fp) {
  // called on every rank (LIGGGHTS Modify::write_restart); fp valid on rank 0
  std::vector<char> blob;
  try {
    blob = solver_ ? lbm::pack_fluid_restart(*solver_) : lbm::pack_empty_fluid_restart();
  } catch (const std::exception &e) {
    error->one(FLERR, e.what());
  }
  if (comm->me == 0) {
    const int n = static_cast<int>(blob.size());
    std::fwrite(&n, sizeof(int), 1, fp);
    std::fwrite(blob.data(), 1, blob.size(), fp);
  }
}

void FixLbmFluid::restart(char *buf) {
  // every rank gets the whole blob; kept until the solver is built in init()
  try {
    lbm::unpack_fluid_restart(buf, 0, restart_header_, restart_pops_);
  } catch (const std::exception &e) {
    fail_all(e.what());
  }
  have_restart_ = restart_header_.global_nodes[0] > 0;  // else: written before any run, nothing to restore
  if (have_restart_ && solver_) {
    try {
      lbm::apply_fluid_restart(*solver_, restart_header_, restart_pops_);
    } catch (const std::exception &e) {
      fail_all(e.what());
    }
    have_restart_ = false;
  }
}

double FixLbmFluid::compute_vector(int n) {
  if (!solver_ || n < 0 || n >= kVectorSize) return 0.0;
  if (n >= 11) {  // cumulative wall-clock seconds per phase of the LBM step, the slowest rank's
    const lbm::StepTiming &t = solver_->timing();
    const double mine[7] = {t.kernel, t.halo, t.walls, t.geometry, t.links, t.after, t.checks};
    double worst[7];
    MPI_Allreduce(mine, worst, 7, MPI_DOUBLE, MPI_MAX, world);
    return worst[n - 11];
  }
  if (diag_lbm_step_ != solver_->steps_done() || diag_timestep_ != update->ntimestep) {
    diag_ = solver_->diagnostics();  // collective: thermo calls compute_vector on all ranks
    diag_lbm_step_ = solver_->steps_done();
    diag_timestep_ = update->ntimestep;
    // a NaN or a Mach number above the limit between two periodic checks
    // stops the run here with its step and node, instead of going into the
    // thermo output (diag_ is global: every rank takes this branch)
    if (diag_.nonfinite_node >= 0 || diag_.max_mach > solver_->params().mach_limit) {
      try {
        solver_->check_state();
      } catch (const lbm::SolverError &e) {
        fail_solver(e, ", seen by the thermo output");
      }
    }
  }
  switch (n) {
    case 0: return diag_.mass;
    case 1: return diag_.momentum[0];
    case 2: return diag_.momentum[1];
    case 3: return diag_.momentum[2];
    case 4: return diag_.max_speed;
    case 5: return diag_.max_mach;
    case 6: return static_cast<double>(solver_->steps_done());
    case 7: return diag_.mean_velocity[0];
    case 8: return diag_.mean_velocity[1];
    case 9: return diag_.mean_velocity[2];
    case 10: return diag_.max_density_deviation;
    default: return 0.0;
  }
}
