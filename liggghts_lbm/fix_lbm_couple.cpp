/* fix lbm/couple: see fix_lbm_couple.h and docs/coupling.md. */

#include "fix_lbm_couple.h"

#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "atom.h"
#include "comm.h"
#include "domain.h"
#include "error.h"
#include "fix_gravity.h"
#include "fix_lbm_fluid.h"
#include "fix_multisphere.h"
#include "force.h"
#include "memory.h"
#include "modify.h"
#include "multisphere.h"
#include "update.h"

using namespace LAMMPS_NS;
using namespace FixConst;

namespace {
double wall_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
constexpr int kSphereRec = 6;  // centre[3] (lattice), radius (lattice, shrunk), body index, id (atom tag)
constexpr int kBodyRec = 11;   // body index, xcm[3], vcm[3], omega[3], volume (SI)
constexpr double kRestartMagic = 1280131395.0;  // "LBMC"
// 3: the geometry cache (flagged spheres, per body built + build xcm);
// 2: 25 thermo values, sphere ids; 1: 21 values, no ids
constexpr double kRestartVersion = 3.0;
constexpr int kRestartSphereRec = 6;  // centre[3], radius, body, id (version 1: 5, no id)
constexpr int kRestartBodyRec = 13;   // xcm[3], vcm[3], omega[3], built, build xcm[3] (versions 1, 2: 9)
}  // namespace

FixLbmCouple::FixLbmCouple(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg), hook_(this) {
  vector_flag = 1;
  size_vector = kVectorSize;
  global_freq = 1;
  restart_global = 1;
  extvector = 0;
  peratom_flag = 1;
  size_peratom_cols = kPerAtomCols;
  peratom_freq = 1;
  array_atom = nullptr;

  // default geometry cache: 0.1 dx moves the settling velocity of a natural grain by 0.27 % and the
  // force on a resting bed under flow by 0.3 % against rebuilding every step, and leaves 1.3 of 1000
  // resting grains rebuilt per step (docs/coupling.md, "Geometry cache")
  options_.cache_tolerance = 0.1;
  int iarg = 3;
  auto need = [&](int n) {
    if (iarg + n > narg) fail_all(std::string("Fix lbm/couple: missing value after ") + arg[iarg]);
  };
  auto yesno = [&](const char *v) {
    if (std::strcmp(v, "yes") == 0) return true;
    if (std::strcmp(v, "no") == 0) return false;
    fail_all(std::string("Fix lbm/couple: expected yes or no after ") + arg[iarg] + ", got " + v);
  };
  while (iarg < narg) {
    const char *k = arg[iarg];
    need(2);
    const char *v = arg[iarg + 1];
    if (std::strcmp(k, "fluid") == 0) {
      fluid_id_ = v;
    } else if (std::strcmp(k, "shrink") == 0) {
      char *end = nullptr;
      shrink_ = std::strtod(v, &end);
      if (end == v || *end != '\0' || !(shrink_ >= 0.0))
        fail_all(std::string("Fix lbm/couple: shrink expects a number >= 0 (Sk, in units of dx), got ") + v);
    } else if (std::strcmp(k, "buoyancy") == 0) {
      buoyancy_ = yesno(v);
    } else if (std::strcmp(k, "average") == 0) {
      average_ = yesno(v);
    } else if (std::strcmp(k, "conversion") == 0) {
      options_.conversion_force = yesno(v);
    } else if (std::strcmp(k, "galilean") == 0) {
      options_.galilean_correction = yesno(v);
    } else if (std::strcmp(k, "mass_conserving") == 0) {
      // global: the links' excess mass is taken off the whole fluid, not off each link node (docs/coupling.md)
      options_.mass_global = std::strcmp(v, "global") == 0;
      if (!options_.mass_global && std::strcmp(v, "yes") != 0 && std::strcmp(v, "no") != 0)
        fail_all(std::string("Fix lbm/couple: mass_conserving expects yes, no or global, got ") + v);
      options_.mass_conserving = options_.mass_global || std::strcmp(v, "yes") == 0;
    } else if (std::strcmp(k, "geometry_tolerance") == 0) {
      char *end = nullptr;
      options_.cache_tolerance = std::strtod(v, &end);
      if (end == v || *end != '\0' || !(options_.cache_tolerance >= 0.0) || options_.cache_tolerance > 0.5)
        fail_all(std::string("Fix lbm/couple: geometry_tolerance expects a distance in units of dx in [0, 0.5] "
                             "(0 = rebuild every body every LBM step), got ") + v);
    } else if (std::strcmp(k, "refill") == 0) {
      if (std::strcmp(v, "eq") == 0)
        options_.refill = lbm::coupling::RefillMode::kEquilibrium;
      else if (std::strcmp(v, "eq+neq") == 0)
        options_.refill = lbm::coupling::RefillMode::kEquilibriumPlusNonEq;
      else
        fail_all(std::string("Fix lbm/couple: refill expects eq or eq+neq, got ") + v);
    } else if (std::strcmp(k, "interpolation") == 0) {
      if (std::strcmp(v, "bouzidi") == 0)
        options_.interpolated = true;
      else if (std::strcmp(v, "simple") == 0)
        options_.interpolated = false;
      else
        fail_all(std::string("Fix lbm/couple: interpolation expects bouzidi or simple, got ") + v);
    } else {
      fail_all(std::string("Fix lbm/couple: unknown keyword ") + k +
               " (expected fluid, shrink, buoyancy, refill, conversion, galilean, mass_conserving, interpolation, average, "
               "geometry_tolerance)");
    }
    iarg += 2;
  }
  if (fluid_id_.empty()) fail_all("Fix lbm/couple: keyword 'fluid FLUIDFIX_ID' is required");
  core_.options() = options_;
  core_.set_sum_over_ranks([this](double *v, int n) { MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_DOUBLE, MPI_SUM, world); });

  grow_arrays(atom->nmax);
  atom->add_callback(0);
}

FixLbmCouple::~FixLbmCouple() {
  if (hook_registered_) {
    const int ifix = modify->find_fix(fluid_id_.c_str());
    if (ifix >= 0 && modify->fix[ifix] == static_cast<Fix *>(fluid_))
      fluid_->remove_coupling_hook(&hook_);
  }
  atom->delete_callback(id, 0);
  memory->destroy(array_atom);
}

void FixLbmCouple::fail_all(const std::string &msg) {
  error->all(FLERR, msg.c_str());
  std::abort();
}

int FixLbmCouple::setmask() { return POST_FORCE; }

void FixLbmCouple::init() {
  const int ifix = modify->find_fix(fluid_id_.c_str());
  if (ifix < 0) fail_all("Fix lbm/couple: fluid fix " + fluid_id_ + " not found");
  FixLbmFluid *fl = dynamic_cast<FixLbmFluid *>(modify->fix[ifix]);
  if (!fl) fail_all("Fix lbm/couple: fix " + fluid_id_ + " is not an lbm/fluid fix");
  if (fluid_ && fluid_ != fl && hook_registered_) fluid_->remove_coupling_hook(&hook_);
  fluid_ = fl;
  fluid_->add_coupling_hook(&hook_);
  hook_registered_ = true;
  int myfix = modify->find_fix(id);
  if (myfix < ifix && comm->me == 0)
    error->warning(FLERR, "Fix lbm/couple is defined before its lbm/fluid fix: the force of an LBM step is applied "
                          "from the next DEM step on");

  ms_ = nullptr;
  const int nms = modify->n_fixes_style("multisphere");
  if (nms > 1) fail_all("Fix lbm/couple: supports at most one fix multisphere");
  if (nms == 1) ms_ = dynamic_cast<FixMultisphere *>(modify->find_fix_style("multisphere", 0));
  gravity_ = nullptr;
  if (modify->n_fixes_style("gravity") > 0) gravity_ = static_cast<FixGravity *>(modify->find_fix_style("gravity", 0));
  if (!atom->radius_flag) fail_all("Fix lbm/couple requires atom attribute radius (atom_style sphere/granular)");
  if (!atom->torque_flag || !atom->omega_flag) fail_all("Fix lbm/couple requires per-atom omega and torque");
}

void FixLbmCouple::setup(int vflag) { post_force(vflag); }

int FixLbmCouple::body_index_of_atom(int i) const {
  if (ms_) {
    const int b = ms_->belongs_to(i);
    if (b >= 0) return b - 1;
  }
  return ms_tag_max_ + atom->tag[i] - 1;
}

// The particles as the fluid sees them, in lattice units, on every rank.
// Every rank gets every body's state (xcm, velocities, volume: one record per
// body). Spheres: with the geometry cache (geometry_tolerance > 0) each rank
// tests its own atoms against their bodies' views (ParticleCoupling::
// sphere_moved; the views are the same on every rank), the per-body flags and
// sphere counts are reduced over ranks, and only the spheres of the bodies
// that moved travel (to every rank): a bed at rest exchanges its body states
// only. Without the cache, and at the first step after read_restart (whose
// views come from the file), every sphere travels. Either way ParticleCoupling
// takes the decisions it takes with all spheres, on every rank alike.
void FixLbmCouple::gather_particles(const lbm::FluidContext &ctx) {
  const lbm::UnitConverter &u = ctx.units;
  const double dx = u.dx();
  const int nlocal = atom->nlocal;
  int *mask = atom->mask;
  core_.options() = options_;  // the cache test below and the decisions after it

  int ms_max = 0;
  if (ms_) {
    int loc = 0;
    Multisphere &d = ms_->data();
    for (int ib = 0; ib < d.n_body(); ++ib) loc = std::max(loc, d.tag(ib));
    MPI_Allreduce(&loc, &ms_max, 1, MPI_INT, MPI_MAX, world);
  }
  ms_tag_max_ = ms_max;
  int tag_max_loc = 0;
  for (int i = 0; i < nlocal; ++i)
    if ((mask[i] & groupbit) && body_index_of_atom(i) >= ms_tag_max_) tag_max_loc = std::max(tag_max_loc, atom->tag[i]);
  int tag_max = 0;
  MPI_Allreduce(&tag_max_loc, &tag_max, 1, MPI_INT, MPI_MAX, world);
  n_index_ = ms_tag_max_ + tag_max;

  auto allgather = [&](const std::vector<double> &loc, std::vector<double> &all) {
    int n = static_cast<int>(loc.size());
    std::vector<int> counts(comm->nprocs), displs(comm->nprocs, 0);
    MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, world);
    long total = 0;
    for (int p = 0; p < comm->nprocs; ++p) {
      displs[p] = static_cast<int>(total);
      total += counts[p];
    }
    all.resize(static_cast<std::size_t>(total));
    MPI_Allgatherv(loc.data(), n, MPI_DOUBLE, all.data(), counts.data(), displs.data(), MPI_DOUBLE, world);
  };

  // bodies: the multisphere bodies this rank owns and its plain sphere atoms
  std::vector<double> bl;
  if (ms_) {
    Multisphere &d = ms_->data();
    for (int ib = 0; ib < d.n_body(); ++ib) {
      double xc[3], vc[3], om[3];
      d.xcm(xc, ib);
      d.vcm(vc, ib);
      d.omega(om, ib);
      const double rec[kBodyRec] = {double(d.tag(ib) - 1), xc[0], xc[1], xc[2], vc[0], vc[1],
                                    vc[2],                 om[0], om[1], om[2], d.volume(ib)};
      bl.insert(bl.end(), rec, rec + kBodyRec);
    }
  }
  for (int i = 0; i < nlocal; ++i) {
    if (!(mask[i] & groupbit)) continue;
    const int idx = body_index_of_atom(i);
    if (idx < ms_tag_max_) continue;
    const double r = atom->radius[i];
    const double rec[kBodyRec] = {double(idx),       atom->x[i][0],     atom->x[i][1],    atom->x[i][2],
                                  atom->v[i][0],     atom->v[i][1],     atom->v[i][2],    atom->omega[i][0],
                                  atom->omega[i][1], atom->omega[i][2], 4.0 / 3.0 * M_PI * r * r * r};
    bl.insert(bl.end(), rec, rec + kBodyRec);
  }
  std::vector<double> bodies_all;
  allgather(bl, bodies_all);

  std::vector<lbm::coupling::Body> bodies(n_index_);
  body_volume_.assign(n_index_, 0.0);
  body_xcm_.assign(3 * static_cast<std::size_t>(n_index_), 0.0);
  const double *lo = ctx.box_lo;
  const double L[3] = {ctx.box_hi[0] - lo[0], ctx.box_hi[1] - lo[1], ctx.box_hi[2] - lo[2]};
  auto to_lat = [&](double x, int d) { return (x - lo[d]) / dx - 0.5; };
  for (std::size_t k = 0; k + kBodyRec <= bodies_all.size(); k += kBodyRec) {
    const double *r = &bodies_all[k];
    const int idx = static_cast<int>(r[0]);
    if (idx < 0 || idx >= n_index_) continue;
    lbm::coupling::Body &b = bodies[idx];
    for (int d = 0; d < 3; ++d) {
      body_xcm_[3 * idx + d] = r[1 + d];
      b.xcm[d] = to_lat(r[1 + d], d);
      b.vcm[d] = u.velocity_to_lattice(r[4 + d]);
      b.omega[d] = r[7 + d] * u.dt();
    }
    body_volume_[idx] = r[10];
  }

  // this rank's spheres (multisphere: centre at the minimum image next to its body's xcm)
  std::vector<lbm::coupling::Sphere> mine;
  mine.reserve(static_cast<std::size_t>(nlocal));
  std::vector<int> natoms(n_index_, 0);
  for (int i = 0; i < nlocal; ++i) {
    if (!(mask[i] & groupbit)) continue;
    const int idx = body_index_of_atom(i);
    if (idx < 0 || idx >= n_index_) continue;
    ++natoms[idx];
    double c[3] = {atom->x[i][0], atom->x[i][1], atom->x[i][2]};
    if (idx < ms_tag_max_)
      for (int d = 0; d < 3; ++d)
        if (ctx.periodic[d]) {
          const double dd = c[d] - body_xcm_[3 * idx + d];
          c[d] -= L[d] * std::round(dd / L[d]);
        }
    lbm::coupling::Sphere s;
    for (int d = 0; d < 3; ++d) s.centre[d] = to_lat(c[d], d);
    s.radius = atom->radius[i] / dx - shrink_;
    s.body = idx;
    s.id = atom->tag[i];
    mine.push_back(s);
  }
  body_natoms_.assign(n_index_, 0);
  MPI_Allreduce(natoms.data(), body_natoms_.data(), n_index_, MPI_INT, MPI_SUM, world);

  // which bodies moved (see above); 0 = every sphere travels
  const bool local = options_.cache_tolerance > 0.0 && !restore_flags_;
  std::vector<char> moved;
  if (local) {
    double length[3];
    for (int d = 0; d < 3; ++d) length[d] = static_cast<double>(std::llround(L[d] / dx));
    // per body: moved (any sphere), visible spheres
    std::vector<int> loc(2 * static_cast<std::size_t>(n_index_), 0), glob(loc.size(), 0);
    for (const lbm::coupling::Sphere &s : mine) {
      if (!(s.radius > 0.0)) continue;
      ++loc[2 * s.body + 1];
      if (!loc[2 * s.body] && core_.sphere_moved(s, ctx.periodic, length)) loc[2 * s.body] = 1;
    }
    MPI_Allreduce(loc.data(), glob.data(), static_cast<int>(loc.size()), MPI_INT, MPI_SUM, world);
    moved.assign(n_index_, 0);
    for (int b = 0; b < n_index_; ++b)
      moved[b] = glob[2 * b] > 0 || static_cast<std::size_t>(glob[2 * b + 1]) != core_.view_size(b);
    // a body seen by the fluid but not built is moved by view_size (0); one
    // with no visible sphere and an empty view is not
  }

  std::vector<double> sl;
  sl.reserve(mine.size() * kSphereRec);
  for (const lbm::coupling::Sphere &s : mine) {
    if (local && !moved[s.body]) continue;
    const double rec[kSphereRec] = {s.centre[0], s.centre[1], s.centre[2], s.radius, double(s.body), double(s.id)};
    sl.insert(sl.end(), rec, rec + kSphereRec);
  }
  std::vector<double> spheres_all;
  allgather(sl, spheres_all);
  std::vector<lbm::coupling::Sphere> spheres;
  spheres.reserve(spheres_all.size() / kSphereRec);
  for (std::size_t k = 0; k + kSphereRec <= spheres_all.size(); k += kSphereRec) {
    const double *r = &spheres_all[k];
    lbm::coupling::Sphere s;
    for (int d = 0; d < 3; ++d) s.centre[d] = r[d];
    s.radius = r[3];
    s.body = static_cast<int>(r[4]);
    s.id = static_cast<int>(r[5]);
    spheres.push_back(s);
  }
  core_.set_particles(spheres, bodies);
  if (local) core_.set_moved_bodies(std::move(moved));
}

bool FixLbmCouple::hook_prepare_geometry(lbm::FluidContext &ctx) {
  // the first step after read_restart restores the flags first (below): its
  // cache decisions are taken after that, in update_geometry
  if (restore_flags_) return true;
  gather_particles(ctx);
  prepared_ = true;
  return core_.prepare_geometry(ctx);
}

bool FixLbmCouple::hook_changes_reach_halo(const lbm::FluidContext &ctx) const {
  // the first step after read_restart decides in update_geometry: assume the worst
  return restore_flags_ || !prepared_ || core_.changes_reach_halo(ctx);
}

void FixLbmCouple::hook_invalidate_changed_wall_rows(lbm::FluidContext &ctx) const {
  core_.invalidate_changed_wall_rows(ctx);  // the rows were marked by update_geometry
}

void FixLbmCouple::hook_update_geometry(lbm::FluidContext &ctx) {
  if (!prepared_) gather_particles(ctx);
  prepared_ = false;
  if (restore_flags_) {
    // first LBM step after read_restart: the solid nodes of the step before
    // the restart, so that this step covers/refills exactly what the straight
    // run does (fix lbm/fluid's restart holds populations, not node flags)
    core_.restore_previous_step(restart_spheres_, restart_bodies_, ctx, restart_cache_);
    restore_flags_ = false;
    restart_spheres_.clear();
    restart_bodies_.clear();
    restart_cache_.clear();
  }
  core_.update_geometry(ctx);
}

void FixLbmCouple::hook_before_collide(lbm::FluidContext &ctx) {
  core_.before_collide(ctx);
  t_kernel_start_ = wall_seconds();
}

void FixLbmCouple::hook_after_step(lbm::FluidContext &ctx) {
  kernel_time_ += wall_seconds() - t_kernel_start_;
  const lbm::UnitConverter &u = ctx.units;
  const int n = n_index_;
  std::vector<double> loc(6 * static_cast<std::size_t>(n), 0.0);
  const std::vector<double> &F = core_.force();
  const std::vector<double> &T = core_.torque();
  for (int b = 0; b < n && 3 * static_cast<std::size_t>(b) + 2 < F.size(); ++b)
    for (int d = 0; d < 3; ++d) {
      loc[6 * b + d] = u.force_to_si(F[3 * b + d]);
      loc[6 * b + 3 + d] = u.torque_to_si(T[3 * b + d]);
    }
  f_now_.assign(loc.size(), 0.0);
  MPI_Allreduce(loc.data(), f_now_.data(), static_cast<int>(loc.size()), MPI_DOUBLE, MPI_SUM, world);
  if (!have_prev_ || f_prev_.size() != f_now_.size()) f_prev_ = f_now_;
  f_held_.resize(f_now_.size());
  for (std::size_t k = 0; k < f_now_.size(); ++k) f_held_[k] = average_ ? 0.5 * (f_now_[k] + f_prev_[k]) : f_now_[k];
  f_prev_ = f_now_;
  have_prev_ = have_held_ = true;

  const lbm::coupling::CouplingStats &st = core_.stats();
  const lbm::coupling::CouplingTiming &tm = core_.timing();
  const double mass_unit = u.rho() * u.dx() * u.dx() * u.dx();
  double s[6] = {double(st.links), double(st.fallbacks), double(st.solid_nodes), double(st.uncovered),
                 double(st.covered), (st.mass_created - st.mass_destroyed) * mass_unit};
  double g[6];
  MPI_Allreduce(s, g, 6, MPI_DOUBLE, MPI_SUM, world);
  // every rank takes the same rebuild decisions (global data): no reduction
  stats_[21] = double(st.bodies_rebuilt);
  stats_[22] = double(st.bodies_moved);
  stats_[24] += double(st.bodies_rebuilt);
  double t[5] = {tm.flag, tm.refill, tm.links, kernel_time_, tm.link_geometry}, tg[5];
  MPI_Allreduce(t, tg, 5, MPI_DOUBLE, MPI_MAX, world);
  stats_[23] = tg[4];
  for (int k = 0; k < 5; ++k) stats_[6 + k] = g[k];
  stats_[11] = g[5];
  mass_cumulative_ += g[5];
  stats_[12] = mass_cumulative_;
  int nb = 0;
  for (int b = 0; b < n; ++b) nb += body_natoms_[b] > 0;
  stats_[16] = nb;
  for (int k = 0; k < 4; ++k) stats_[17 + k] = tg[k];
}

void FixLbmCouple::post_force(int /*vflag*/) {
  const int nlocal = atom->nlocal;
  if (nlocal > nmax_) grow_arrays(atom->nmax);
  int *mask = atom->mask;
  double g[3] = {0, 0, 0};
  if (gravity_) gravity_->get_gravity(g);
  double afl[3] = {0, 0, 0};
  double rho_f = 0.0;
  if (fluid_) {
    const double *a = fluid_->body_acceleration_si();
    for (int d = 0; d < 3; ++d) afl[d] = a[d];
    rho_f = fluid_->units().rho();
  }
  auto held = [&](int idx, int k) -> double {
    if (!have_held_ || idx < 0 || 6 * static_cast<std::size_t>(idx) + 5 >= f_held_.size()) return 0.0;
    return f_held_[6 * idx + k];
  };
  auto buoy = [&](double vol, double fb[3]) {
    for (int d = 0; d < 3; ++d) fb[d] = buoyancy_ ? -rho_f * vol * (g[d] - afl[d]) : 0.0;
  };

  double ftot[6] = {0, 0, 0, 0, 0, 0}, fbuoy[3] = {0, 0, 0};
  // plain spheres: force and torque on the atom itself
  for (int i = 0; i < nlocal; ++i) {
    for (int k = 0; k < kPerAtomCols; ++k) array_atom[i][k] = 0.0;
    if (!(mask[i] & groupbit)) continue;
    const bool ms_atom = ms_ && ms_->belongs_to(i) >= 0;
    const int idx = ms_atom ? ms_->belongs_to(i) - 1 : ms_tag_max_ + atom->tag[i] - 1;
    for (int k = 0; k < 6; ++k) array_atom[i][6 + k] = held(idx, k);
    if (ms_atom) continue;  // multisphere atom: its body gets force and torque below
    const double vol = 4.0 / 3.0 * M_PI * atom->radius[i] * atom->radius[i] * atom->radius[i];
    double fb[3];
    buoy(vol, fb);
    for (int d = 0; d < 3; ++d) {
      const double f = held(idx, d) + fb[d];
      const double t = held(idx, 3 + d);
      atom->f[i][d] += f;
      atom->torque[i][d] += t;
      array_atom[i][d] = f;
      array_atom[i][3 + d] = t;
      ftot[d] += held(idx, d);
      ftot[3 + d] += t;
      fbuoy[d] += fb[d];
    }
  }
  // multisphere bodies: the CFDEM pattern (fix cfd/coupling/force): set the
  // body's external force/torque slots dragforce_cm / hdtorque_cm, which fix
  // multisphere adds to fcm / torquecm exactly once per step in calc_force
  // (final_integrate) -- no per-atom moment arm, no double counting.
  if (ms_) {
    Multisphere &d = ms_->data();
    double **fdrag = d.extract_double_vector("dragforce_cm");
    double **tdrag = d.extract_double_vector("hdtorque_cm");
    if (!fdrag || !tdrag) fail_all("Fix lbm/couple: fix multisphere has no dragforce_cm/hdtorque_cm body slots");
    for (int ib = 0; ib < d.n_body(); ++ib) {
      const int idx = d.tag(ib) - 1;
      double fb[3];
      buoy(d.volume(ib), fb);
      for (int k = 0; k < 3; ++k) {
        fdrag[ib][k] = held(idx, k) + fb[k];
        tdrag[ib][k] = held(idx, 3 + k);
        ftot[k] += held(idx, k);
        ftot[3 + k] += held(idx, 3 + k);
        fbuoy[k] += fb[k];
      }
    }
  }
  double out[9], in[9] = {ftot[0], ftot[1], ftot[2], ftot[3], ftot[4], ftot[5], fbuoy[0], fbuoy[1], fbuoy[2]};
  MPI_Allreduce(in, out, 9, MPI_DOUBLE, MPI_SUM, world);
  for (int k = 0; k < 6; ++k) stats_[k] = out[k];
  for (int k = 0; k < 3; ++k) stats_[13 + k] = out[6 + k];
}

double FixLbmCouple::compute_vector(int n) {
  if (n < 0 || n >= kVectorSize) return 0.0;
  return stats_[n];
}

void FixLbmCouple::grow_arrays(int nmax) {
  memory->grow(array_atom, nmax, kPerAtomCols, "lbm/couple:array_atom");
  for (int i = nmax_; i < nmax; ++i)
    for (int k = 0; k < kPerAtomCols; ++k) array_atom[i][k] = 0.0;
  nmax_ = nmax;
}

void FixLbmCouple::copy_arrays(int i, int j, int /*delflag*/) {
  for (int k = 0; k < kPerAtomCols; ++k) array_atom[j][k] = array_atom[i][k];
}

void FixLbmCouple::write_restart(FILE *fp) {
  // all quantities are global (identical on every rank after the reductions
  // and the allgather of gather_particles): rank 0 writes them
  if (comm->me != 0) return;
  // the spheres as last flagged (the cached bodies' views): the restored run
  // flags and links exactly what the straight run holds
  const std::vector<lbm::coupling::Sphere> sp = core_.flagged_spheres();
  const std::vector<lbm::coupling::Body> &bo = core_.bodies();
  std::vector<lbm::coupling::ParticleCoupling::CachedBody> cached = core_.cached_bodies();
  cached.resize(bo.size());
  std::vector<double> blob = {kRestartMagic,
                              kRestartVersion,
                              double(ms_tag_max_),
                              double(n_index_),
                              double(have_prev_),
                              double(have_held_),
                              mass_cumulative_,
                              double(f_prev_.size()),
                              double(f_held_.size()),
                              double(sp.size()),
                              double(bo.size())};
  blob.insert(blob.end(), stats_, stats_ + kVectorSize);
  blob.insert(blob.end(), f_prev_.begin(), f_prev_.end());
  blob.insert(blob.end(), f_held_.begin(), f_held_.end());
  for (const lbm::coupling::Sphere &s : sp) {
    const double rec[kRestartSphereRec] = {s.centre[0], s.centre[1], s.centre[2], s.radius, double(s.body),
                                           double(s.id)};
    blob.insert(blob.end(), rec, rec + kRestartSphereRec);
  }
  for (std::size_t k = 0; k < bo.size(); ++k) {
    const lbm::coupling::Body &b = bo[k];
    const lbm::coupling::ParticleCoupling::CachedBody &c = cached[k];
    const double rec[kRestartBodyRec] = {b.xcm[0],   b.xcm[1],   b.xcm[2],   b.vcm[0],         b.vcm[1],
                                         b.vcm[2],   b.omega[0], b.omega[1], b.omega[2],       double(c.built),
                                         c.xcm[0],   c.xcm[1],   c.xcm[2]};
    blob.insert(blob.end(), rec, rec + kRestartBodyRec);
  }
  const int n = static_cast<int>(blob.size() * sizeof(double));
  std::fwrite(&n, sizeof(int), 1, fp);
  std::fwrite(blob.data(), sizeof(double), blob.size(), fp);
}

void FixLbmCouple::restart(char *buf) {
  const double *r = reinterpret_cast<const double *>(buf);
  if (r[0] != kRestartMagic || !(r[1] == kRestartVersion || r[1] == 1.0 || r[1] == 2.0))
    fail_all("Fix lbm/couple: the restart file's lbm/couple section is not of version 1, 2 or 3 (re-create it)");
  const bool v1 = r[1] == 1.0;
  const bool with_cache = r[1] >= 3.0;
  const int body_rec = with_cache ? kRestartBodyRec : 9;
  const int n_stats = v1 ? 21 : kVectorSize;
  const int sphere_rec = v1 ? 5 : kRestartSphereRec;
  ms_tag_max_ = static_cast<int>(r[2]);
  n_index_ = static_cast<int>(r[3]);
  have_prev_ = r[4] != 0.0;
  have_held_ = r[5] != 0.0;
  mass_cumulative_ = r[6];
  const std::size_t n_prev = static_cast<std::size_t>(r[7]), n_held = static_cast<std::size_t>(r[8]);
  const std::size_t n_sph = static_cast<std::size_t>(r[9]), n_bod = static_cast<std::size_t>(r[10]);
  r += 11;
  std::copy(r, r + n_stats, stats_);
  r += n_stats;
  f_prev_.assign(r, r + n_prev);
  r += n_prev;
  f_held_.assign(r, r + n_held);
  r += n_held;
  restart_spheres_.resize(n_sph);
  for (lbm::coupling::Sphere &s : restart_spheres_) {
    s.centre[0] = r[0];
    s.centre[1] = r[1];
    s.centre[2] = r[2];
    s.radius = r[3];
    s.body = static_cast<int>(r[4]);
    s.id = v1 ? -1 : static_cast<int>(r[5]);
    r += sphere_rec;
  }
  restart_bodies_.resize(n_bod);
  restart_cache_.assign(with_cache ? n_bod : 0, {});
  for (std::size_t k = 0; k < n_bod; ++k) {
    lbm::coupling::Body &b = restart_bodies_[k];
    for (int d = 0; d < 3; ++d) {
      b.xcm[d] = r[d];
      b.vcm[d] = r[3 + d];
      b.omega[d] = r[6 + d];
    }
    if (with_cache) {
      restart_cache_[k].built = r[9] != 0.0;
      for (int d = 0; d < 3; ++d) restart_cache_[k].xcm[d] = r[10 + d];
    }
    r += body_rec;
  }
  restore_flags_ = !restart_spheres_.empty();
}

double FixLbmCouple::memory_usage() {
  return static_cast<double>(nmax_) * kPerAtomCols * sizeof(double) +
         static_cast<double>(f_now_.size() + f_prev_.size() + f_held_.size()) * sizeof(double);
}
