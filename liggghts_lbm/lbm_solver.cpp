#include "lbm_solver.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "lbm_halo.h"

namespace lbm {

namespace {

std::string fmt(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.8g", v);
  return buf;
}

}  // namespace

FluidSolver::FluidSolver(const BlockDecomposition &decomp, const SolverParams &params)
    : decomp_(decomp),
      params_(params),
      collision_(params.collision),
      lattice_(decomp.local_nodes[0], decomp.local_nodes[1], decomp.local_nodes[2], decomp.offset, 1.0,
               params.precision) {
  // Halo mode. The 5-population halo (HaloMode::kInward, ~4x less traffic)
  // supplies every ghost value the in-place kernel and the box-face walls
  // read, except the Navier-slip fit on a block one node thick along the wall
  // normal, whose second node is a ghost read with all 19 post values. The
  // particle coupling (coupling_core.cpp) also needs full ghost cells: its
  // refill of uncovered nodes sums all 19 post values (density, moments) of
  // neighbour cells that may be ghosts (in phase 0 from the ghost-post store,
  // lbm_lattice.h). So: kInward for the pure fluid, the
  // full halo (kAll) for such thin Navier blocks (decided collectively) and
  // in a coupled step whose geometry changes (hooks are added on all ranks by
  // the fixes): that step exchanges it twice, the second time after the
  // hooks' update_geometry so that ghost copies of refilled nodes are exact.
  // Both exchanges are created here (collective).
  int need_all = 0;
  for (int f = 0; f < 6; ++f)
    if (decomp_.is_global_face[f] && params_.faces.face[f].type == FaceType::kNavierSlip &&
        decomp_.local_nodes[f / 2] < 2)
      need_all = 1;
  int need_all_global = need_all;
  MPI_Allreduce(&need_all, &need_all_global, 1, MPI_INT, MPI_MAX, decomp_.comm);
  halo_ = std::make_unique<HaloExchange>(decomp_, HaloMode::kAll);
  if (!need_all_global) halo_inward_ = std::make_unique<HaloExchange>(decomp_, HaloMode::kInward);
  mark_wall_ghosts(lattice_, params_.faces, decomp_.is_global_face);
  // The kernel captures the first layers of the Navier-slip and moving y and
  // z faces for the walls (lbm_lattice.h, WallCapture): on the paper flume's
  // Navier side walls the walls otherwise re-read 2 x 19 rows per face node
  // (docs/performance.md). x faces (their rows cross the face) and blocks
  // too thin along the normal keep the walls' own reads.
  add_wall_captures(lattice_, params_.faces, decomp_.is_global_face);
  set_body_acceleration_si(params_.body_acceleration_si);
  double u0[3];
  for (int d = 0; d < 3; ++d) u0[d] = params_.units.velocity_to_lattice(params_.init_velocity_si[d]);
  if (u0[0] != 0.0 || u0[1] != 0.0 || u0[2] != 0.0) {
    for (int z = 0; z < lattice_.nz(); ++z)
      for (int y = 0; y < lattice_.ny(); ++y)
        for (int x = 0; x < lattice_.nx(); ++x) lattice_.set_equilibrium(lattice_.cell(x, y, z), 1.0, u0);
  }
}

FluidSolver::~FluidSolver() = default;

void FluidSolver::add_hook(CouplingHook *hook) {
  if (hook && std::find(hooks_.begin(), hooks_.end(), hook) == hooks_.end()) hooks_.push_back(hook);
}

void FluidSolver::remove_hook(CouplingHook *hook) {
  hooks_.erase(std::remove(hooks_.begin(), hooks_.end(), hook), hooks_.end());
}

void FluidSolver::set_body_acceleration_si(const double a[3]) {
  for (int d = 0; d < 3; ++d) {
    params_.body_acceleration_si[d] = a[d];
    // force density in lattice units with reference density 1
    collision_.force[d] = params_.units.acceleration_to_lattice(a[d]);
  }
}

FluidContext FluidSolver::context() {
  FluidContext ctx{lattice_, params_.units, {0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {false, false, false},
                   {0, 0, 0}, {0, 0, 0}, steps_, false, 0.0};
  for (int d = 0; d < 3; ++d) {
    ctx.node0_position[d] = params_.box_lo[d] + (decomp_.offset[d] + 0.5) * params_.units.dx();
    ctx.box_lo[d] = params_.box_lo[d];
    ctx.box_hi[d] = params_.box_hi[d];
    ctx.periodic[d] = decomp_.periodic[d];
    ctx.body_force[d] = collision_.force[d];
    ctx.body_acceleration_si[d] = params_.body_acceleration_si[d];
  }
  for (int f = 0; f < 6; ++f) ctx.ghost_copy[f] = !decomp_.is_global_face[f] || decomp_.periodic[f / 2];
  return ctx;
}

void FluidSolver::step() {
  StepTiming &t = timing_;
  double t0 = MPI_Wtime();
  double rest_removal = 0.0;  // the hooks' uniform mass removal, done by the sweep
  if (hooks_.empty()) {
    if (halo_inward_)
      halo_inward_->exchange(lattice_);
    else
      halo_->exchange(lattice_);
    const double t1 = MPI_Wtime();
    apply_face_boundaries(lattice_, params_.faces, decomp_.is_global_face, collision_.force);
    take_face_forces();
    const double t2 = MPI_Wtime();
    t.halo += t1 - t0;
    t.walls += t2 - t1;
    t0 = t2;
  } else {
    // Coupled step: the hooks change owned nodes only (update_geometry), then
    // a second full halo re-synchronises the ghost copies before the walls
    // and the links read them (before_collide); see lbm_coupling_hook.h.
    // A step in which no hook changes the geometry (every body cached) needs
    // neither the full halo (the refill's ghost moments) nor the second
    // exchange: the 5-population halo once, as the fluid alone.
    // A step whose changes stay away from the copied faces on every rank
    // (changes_reach_halo) keeps the 5-population halo too.
    FluidContext ctx = context();
    int mine[2] = {0, 0};  // geometry changes, changes within reach of a copied face
    std::vector<CouplingHook *> changing;
    for (CouplingHook *h : hooks_) {
      if (!h->prepare_geometry(ctx)) continue;
      changing.push_back(h);
      mine[0] = 1;
      mine[1] |= h->changes_reach_halo(ctx) ? 1 : 0;
    }
    int any[2] = {0, 0};
    MPI_Allreduce(mine, any, 2, MPI_INT, MPI_MAX, decomp_.comm);
    const int changes_any = any[0];
    const double tp = MPI_Wtime();
    const bool full = (changes_any != 0 && any[1] != 0) || !halo_inward_;
    full_halo_steps_ += full ? 1 : 0;
    if (full)
      halo_->exchange(lattice_);
    else
      halo_inward_->exchange(lattice_);
    const double t1 = MPI_Wtime();
    for (CouplingHook *h : hooks_) h->update_geometry(ctx);
    // node types and post values may have changed on this rank: the walls
    // recompute the rows the changes reach (the captures are of owned
    // layers only, so other ranks' changes leave them)
    for (CouplingHook *h : changing) h->invalidate_changed_wall_rows(ctx);
    const double t2 = MPI_Wtime();
    if (full) halo_->exchange(lattice_);
    const double t3 = MPI_Wtime();
    t.geometry += tp - t0;
    t0 = tp;
    apply_face_boundaries(lattice_, params_.faces, decomp_.is_global_face, collision_.force);
    take_face_forces();
    const double t4 = MPI_Wtime();
    ctx.sweep_follows = true;
    for (CouplingHook *h : hooks_) h->before_collide(ctx);
    rest_removal = ctx.rest_removal;
    const double t5 = MPI_Wtime();
    t.halo += (t1 - t0) + (t3 - t2);
    t.geometry += t2 - t1;
    t.walls += t4 - t3;
    t.links += t5 - t4;
    t0 = t5;
  }
  collision_.rest_removal = rest_removal;
  stream_collide(lattice_, collision_, nullptr);
  collision_.rest_removal = 0.0;
  const double t6 = MPI_Wtime();
  t.kernel += t6 - t0;
  ++steps_;
  ++t.steps;
  if (!hooks_.empty()) {
    FluidContext ctx = context();
    for (CouplingHook *h : hooks_) h->after_step(ctx);
  }
  const double t7 = MPI_Wtime();
  t.after += t7 - t6;
  if (params_.check_every > 0 && steps_ % params_.check_every == 0) check_state();
  t.checks += MPI_Wtime() - t7;
}

void FluidSolver::node_position(long long i, long long j, long long k, double x[3]) const {
  const long long ijk[3] = {i, j, k};
  for (int d = 0; d < 3; ++d) x[d] = params_.box_lo[d] + (static_cast<double>(ijk[d]) + 0.5) * params_.units.dx();
}

void FluidSolver::global_index_to_ijk(long long g, long long ijk[3]) const {
  const long long nx = decomp_.global_nodes[0], ny = decomp_.global_nodes[1];
  ijk[0] = g % nx;
  ijk[1] = (g / nx) % ny;
  ijk[2] = g / (nx * ny);
}

std::string FluidSolver::describe_node(long long g) const {
  long long ijk[3];
  global_index_to_ijk(g, ijk);
  double x[3];
  node_position(ijk[0], ijk[1], ijk[2], x);
  std::ostringstream s;
  s << "node (i, j, k) = (" << ijk[0] << ", " << ijk[1] << ", " << ijk[2] << ") at (" << fmt(x[0]) << ", "
    << fmt(x[1]) << ", " << fmt(x[2]) << ") m";
  return s.str();
}

namespace {

// Density and velocity of the owned nodes of row (y, z), those of
// Lattice::moments() bit for bit (row_velocity, lbm_lattice.h), a row at a
// time: node by node the diagnostics sweep cost 25 ms on a rank of the paper
// flume (847 000 cells), a quarter of a millisecond per LBM step at its
// check_every 100.
struct RowMoments {
  std::ptrdiff_t post[kQ];
  std::vector<double> buf;
  double *rho, *ux, *uy, *uz;
  explicit RowMoments(const Lattice &L) : buf(4 * static_cast<std::size_t>(L.nx())) {
    const std::size_t c0 = L.cell(0, 0, 0);
    for (int i = 0; i < kQ; ++i)
      post[i] = static_cast<std::ptrdiff_t>(L.post_index(i, c0)) - static_cast<std::ptrdiff_t>(c0);
    rho = buf.data();
    ux = rho + L.nx();
    uy = ux + L.nx();
    uz = uy + L.nx();
  }
  void row(const Lattice &L, int y, int z, const double *force) {
    const auto base = static_cast<std::ptrdiff_t>(L.cell(0, y, z));
    L.with_data([&](const auto *A) { row_velocity(A, post, base, L.nx(), force, rho, ux, uy, uz); });
  }
};

}  // namespace

FluidDiagnostics FluidSolver::diagnostics() const {
  const Lattice &L = lattice_;
  double sums[5] = {0, 0, 0, 0, 0};  // mass, px, py, pz, count
  double max_u2 = 0.0;
  long long max_node = LLONG_MAX;
  double max_drho = 0.0;
  long long max_drho_node = LLONG_MAX;
  long long bad = LLONG_MAX;
  const long long gnx = decomp_.global_nodes[0], gny = decomp_.global_nodes[1];
  RowMoments rm(L);
  for (int z = 0; z < L.nz(); ++z)
    for (int y = 0; y < L.ny(); ++y) {
      rm.row(L, y, z, collision_.force);
      for (int x = 0; x < L.nx(); ++x) {
        const std::size_t c = L.cell(x, y, z);
        if (L.node_type(c) != kFluid) continue;
        const double rho = rm.rho[x], u[3] = {rm.ux[x], rm.uy[x], rm.uz[x]};
        const long long g =
            ((static_cast<long long>(z) + L.offset(2)) * gny + (y + L.offset(1))) * gnx + (x + L.offset(0));
        if (!std::isfinite(rho) || !std::isfinite(u[0]) || !std::isfinite(u[1]) || !std::isfinite(u[2])) {
          bad = std::min(bad, g);
          continue;
        }
        sums[0] += rho;
        sums[1] += rho * u[0];
        sums[2] += rho * u[1];
        sums[3] += rho * u[2];
        sums[4] += 1.0;
        const double u2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        if (u2 > max_u2 || max_node == LLONG_MAX) {
          if (u2 > max_u2) max_u2 = u2;
          max_node = g;
        }
        const double drho = std::fabs(rho - 1.0);  // lattice rho0 = 1
        if (drho > max_drho || max_drho_node == LLONG_MAX) {
          if (drho > max_drho) max_drho = drho;
          max_drho_node = g;
        }
      }
    }
  MPI_Comm comm = decomp_.comm;
  double gsums[5];
  MPI_Allreduce(sums, gsums, 5, MPI_DOUBLE, MPI_SUM, comm);
  const double local_max[2] = {max_u2, max_drho};
  double gmax[2] = {0.0, 0.0};
  MPI_Allreduce(local_max, gmax, 2, MPI_DOUBLE, MPI_MAX, comm);
  const double gmax_u2 = gmax[0];
  // ties between ranks: the lowest global index wins (same answer for any rank count)
  long long idx[3] = {bad, max_u2 == gmax_u2 ? max_node : LLONG_MAX, max_drho == gmax[1] ? max_drho_node : LLONG_MAX};
  long long gidx[3];
  MPI_Allreduce(idx, gidx, 3, MPI_LONG_LONG, MPI_MIN, comm);

  FluidDiagnostics d;
  const UnitConverter &u = params_.units;
  const double cell_mass = u.rho() * u.dx() * u.dx() * u.dx();  // kg per lattice density unit and node
  d.mass = gsums[0] * cell_mass;
  for (int k = 0; k < 3; ++k) {
    d.momentum[k] = u.velocity_to_si(gsums[1 + k]) * cell_mass;
    d.mean_velocity[k] = gsums[0] > 0 ? u.velocity_to_si(gsums[1 + k] / gsums[0]) : 0.0;
  }
  const double umax = std::sqrt(gmax_u2);
  d.max_speed = u.velocity_to_si(umax);
  d.max_mach = umax / std::sqrt(kCs2);
  d.fluid_nodes = static_cast<long long>(gsums[4] + 0.5);
  d.nonfinite_node = gidx[0] == LLONG_MAX ? -1 : gidx[0];
  d.max_speed_node = gidx[1] == LLONG_MAX ? -1 : gidx[1];
  d.max_density_deviation = gmax[1];
  d.max_density_node = gidx[2] == LLONG_MAX ? -1 : gidx[2];
  return d;
}

void FluidSolver::check_state() {
  const FluidDiagnostics d = diagnostics();
  if (d.nonfinite_node >= 0) {
    long long ijk[3];
    global_index_to_ijk(d.nonfinite_node, ijk);
    std::ostringstream s;
    s << "NaN/Inf in the fluid at LBM step " << steps_ << " at " << describe_node(d.nonfinite_node)
      << " (the lowest-index non-finite node; checks every " << params_.check_every << " LBM steps";
    if (last_mach_step_ >= 0)
      s << ", the last check at LBM step " << last_mach_step_ << " was finite with max Mach " << fmt(last_mach_);
    s << "). Likely cause: ";
    std::vector<std::string> causes;
    if (last_mach_step_ >= 0 && last_mach_ > 0.15)
      causes.push_back("Mach number too high (max Mach " + fmt(last_mach_) + " at LBM step " +
                       std::to_string(last_mach_step_) + "): reduce dt_lbm or the driving force");
    if (collision_.tau < 0.52)
      causes.push_back("tau = " + fmt(collision_.tau) +
                       " close to 0.5 (under-resolved, unstable): reduce dx or raise dt_lbm, or use Cs > 0");
    std::string walls;
    static const char *const names[6] = {"xlo", "xhi", "ylo", "yhi", "zlo", "zhi"};
    for (int dim = 0; dim < 3; ++dim) {
      for (int side = 0; side < 2; ++side) {
        const int f = 2 * dim + side;
        if (params_.faces.face[f].type == FaceType::kPeriodic) continue;
        const long long edge = side == 0 ? 0 : decomp_.global_nodes[dim] - 1;
        if (std::llabs(ijk[dim] - edge) <= 1) walls += std::string(walls.empty() ? "" : ", ") + names[f];
      }
    }
    if (!walls.empty())
      causes.push_back("blow-up at a boundary (the node is next to the " + walls +
                       " wall(s): check their type, wall velocity and slip length)");
    if (causes.empty())
      causes.push_back("unstable flow (body force or initial velocity too large for dt_lbm, or tau too low)");
    for (std::size_t i = 0; i < causes.size(); ++i) s << (i ? "; or " : "") << causes[i];
    s << ". Lower check_every to catch the instability earlier";
    throw SolverError(s.str());
  }
  last_mach_ = d.max_mach;
  last_mach_step_ = steps_;
  if (d.max_mach > params_.mach_limit) {
    std::ostringstream s;
    s << "max Mach number " << fmt(d.max_mach) << " (speed " << fmt(d.max_speed) << " m/s) at LBM step " << steps_
      << " at " << describe_node(d.max_speed_node) << " exceeds the limit " << fmt(params_.mach_limit)
      << " (mach_limit); reduce dt_lbm (or u_max ... ma) or the driving force"
      << " (largest density deviation |rho/rho0 - 1| = " << fmt(d.max_density_deviation) << " at "
      << describe_node(d.max_density_node)
      << "; a deviation of several per cent next to moving particles points to a coupling instability";
    if (collision_.bulk_tau == 0.0) {
      const UnitConverter &u = params_.units;
      s << " fed by undamped sound waves: add 'bulk_viscosity " << fmt(u.dx() * u.dx() / (9.0 * u.dt()))
        << "' (m^2/s, = dx^2 / (9 dt_lbm), bulk_tau 1)";
    }
    s << ", see docs/coupling.md, \"Contact instability\")";
    throw SolverError(s.str());
  }
}

void FluidSolver::take_face_forces() {
  if (face_force_axis_ < 0) return;
  const int axis = face_force_axis_;
  face_force_axis_ = -1;
  face_force_taken_axis_ = axis;
  face_force_rows_.assign(static_cast<std::size_t>(3) * decomp_.global_nodes[axis], 0.0);
  add_face_forces(lattice_, params_.faces, decomp_.is_global_face, axis, face_force_rows_.data());
}

std::vector<double> FluidSolver::face_forces() const {
  int have = face_force_taken_axis_ >= 0 ? 1 : 0, all = 0;
  MPI_Allreduce(&have, &all, 1, MPI_INT, MPI_MIN, decomp_.comm);
  if (!all) return {};
  std::vector<double> global(face_force_rows_.size());
  MPI_Allreduce(face_force_rows_.data(), global.data(), static_cast<int>(global.size()), MPI_DOUBLE, MPI_SUM,
                decomp_.comm);
  return global;
}

void FluidSolver::plane_profile(int axis, std::vector<double> &rows, std::vector<long long> &count) const {
  const Lattice &L = lattice_;
  const int n = decomp_.global_nodes[axis];
  std::vector<double> local(static_cast<std::size_t>(5) * n, 0.0);
  RowMoments rm(L);
  for (int z = 0; z < L.nz(); ++z)
    for (int y = 0; y < L.ny(); ++y) {
      rm.row(L, y, z, collision_.force);
      for (int x = 0; x < L.nx(); ++x) {
        const std::size_t c = L.cell(x, y, z);
        if (L.node_type(c) != kFluid) continue;
        const int xyz[3] = {x, y, z};
        const int k = xyz[axis] + L.offset(axis);
        const double rho = rm.rho[x], u[3] = {rm.ux[x], rm.uy[x], rm.uz[x]};
        double *r = &local[static_cast<std::size_t>(5) * k];
        r[0] += u[0];
        r[1] += u[1];
        r[2] += u[2];
        r[3] += rho;
        r[4] += 1.0;
      }
    }
  std::vector<double> global(local.size());
  MPI_Allreduce(local.data(), global.data(), static_cast<int>(local.size()), MPI_DOUBLE, MPI_SUM, decomp_.comm);
  rows.assign(static_cast<std::size_t>(4) * n, 0.0);
  count.assign(n, 0);
  const UnitConverter &u = params_.units;
  for (int k = 0; k < n; ++k) {
    const double *g = &global[static_cast<std::size_t>(5) * k];
    count[k] = static_cast<long long>(g[4] + 0.5);
    if (g[4] <= 0) continue;
    for (int d = 0; d < 3; ++d) rows[4 * k + d] = u.velocity_to_si(g[d] / g[4]);
    rows[4 * k + 3] = u.density_to_si(g[3] / g[4]);
  }
}

std::vector<double> FluidSolver::gather_populations(int root, bool shifted) const {
  const Lattice &L = lattice_;
  const int nx = L.nx(), ny = L.ny(), nz = L.nz();
  std::vector<double> mine(static_cast<std::size_t>(nx) * ny * nz * kQ);
  std::size_t p = 0;
  for (int z = 0; z < nz; ++z)
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x) {
        const std::size_t c = L.cell(x, y, z);
        for (int i = 0; i < kQ; ++i) mine[p++] = shifted ? L.raw(L.post_index(i, c)) : L.post(i, c);
      }
  int rank = 0, size = 1;
  MPI_Comm comm = decomp_.comm;
  MPI_Comm_rank(comm, &rank);
  MPI_Comm_size(comm, &size);
  // block geometry of every rank
  int geo[6] = {L.offset(0), L.offset(1), L.offset(2), nx, ny, nz};
  std::vector<int> all_geo(rank == root ? 6 * size : 0);
  MPI_Gather(geo, 6, MPI_INT, all_geo.data(), 6, MPI_INT, root, comm);
  std::vector<int> counts, displs;
  std::vector<double> recv;
  if (rank == root) {
    counts.resize(size);
    displs.resize(size);
    long long total = 0;
    for (int r = 0; r < size; ++r) {
      const long long n = static_cast<long long>(all_geo[6 * r + 3]) * all_geo[6 * r + 4] * all_geo[6 * r + 5] * kQ;
      if (total + n > INT_MAX) throw SolverError("lattice too large to gather for a restart (> 2^31 values)");
      counts[r] = static_cast<int>(n);
      displs[r] = static_cast<int>(total);
      total += n;
    }
    recv.resize(static_cast<std::size_t>(total));
  }
  MPI_Gatherv(mine.data(), static_cast<int>(mine.size()), MPI_DOUBLE, recv.data(), counts.data(), displs.data(),
              MPI_DOUBLE, root, comm);
  std::vector<double> global;
  if (rank != root) return global;
  const long long gnx = decomp_.global_nodes[0], gny = decomp_.global_nodes[1], gnz = decomp_.global_nodes[2];
  global.resize(static_cast<std::size_t>(gnx * gny * gnz * kQ));
  for (int r = 0; r < size; ++r) {
    const int *g = &all_geo[6 * r];
    const double *src = recv.data() + displs[r];
    std::size_t q = 0;
    for (int z = 0; z < g[5]; ++z)
      for (int y = 0; y < g[4]; ++y)
        for (int x = 0; x < g[3]; ++x) {
          const long long gi = ((static_cast<long long>(z) + g[2]) * gny + (y + g[1])) * gnx + (x + g[0]);
          std::copy(src + q, src + q + kQ, global.begin() + gi * kQ);
          q += kQ;
        }
  }
  return global;
}

void FluidSolver::scatter_populations(const double *global, bool shifted) {
  Lattice &L = lattice_;
  L.invalidate_wall_captures();
  const long long gnx = decomp_.global_nodes[0], gny = decomp_.global_nodes[1];
  for (int z = 0; z < L.nz(); ++z)
    for (int y = 0; y < L.ny(); ++y)
      for (int x = 0; x < L.nx(); ++x) {
        const long long gi =
            ((static_cast<long long>(z) + L.offset(2)) * gny + (y + L.offset(1))) * gnx + (x + L.offset(0));
        const std::size_t c = L.cell(x, y, z);
        for (int i = 0; i < kQ; ++i) {
          const double v = global[gi * kQ + i];
          if (shifted)
            L.set_raw(L.post_index(i, c), v);
          else
            L.set_post(i, c, v);
        }
      }
}

}  // namespace lbm
