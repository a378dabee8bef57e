// Resolved particle coupling of the LBM fluid (paper section 2.2), LIGGGHTS-
// free: a CouplingHook that, every LBM step (phase 1, update_geometry: after
// the halo exchange; phase 2, before_collide: after the second halo exchange
// and the box-face walls, before the kernel),
//   1. flags the nodes inside the (shrunk) spheres as solid, searching only the
//      bounding box of each sphere (periodic images included);
//   2. removes covered nodes and refills uncovered owned ones (equilibrium at the
//      local solid velocity and the neighbour-averaged density, optionally plus
//      the non-equilibrium part extrapolated from the fluid neighbour), and
//      accounts the mass this destroys/creates;
//   3. cuts every link from an owned fluid node to a solid node, computes the
//      exact wall distance q as the first intersection with the union of the
//      owning body's spheres, and writes the Bouzidi-Firdaouss-Lallemand (2001)
//      interpolated bounce-back value with the moving-wall term into the pull
//      slot of f_i(x) (Lattice::set_pull; simple bounce-back where the second
//      fluid node is missing, counted);
//   4. accumulates the momentum-exchange force per link (Ladd 1994 with the
//      Galilean-invariant correction of Wen et al. 2014) and the torque about
//      the body's centre of mass, per body.
// Steps 1-3 are cached per body (CouplingOptions::cache_tolerance): a body
// whose spheres moved less than the tolerance since its geometry was built,
// and whose neighbourhood did not change, keeps its solid nodes, links, q
// values and lever arms; only step 4 and the Bouzidi writes run for it, with
// its current velocity. "Neighbourhood" = every body whose bounding box grown
// by two nodes (the reach of a link's second node) meets the old or new box
// of a rebuilt body is rebuilt too, at its own cached pose, so that no cached
// link ever reads a node that changed. All decisions use global data only,
// hence every rank takes the same ones (MPI results equal serial results).
// Everything in lattice units; positions in the global node index space (see
// coupling_geometry.h). Forces are this rank's partial sums over the links of
// its OWNED fluid nodes (each link counted exactly once over all ranks); the
// caller reduces them over ranks (MPI_Allreduce over the body index).
//
// Derivation (pull form, see docs/coupling.md): fluid node x reads f_i(x) from
// its pull slot (lbm_lattice.h, both phases of the in-place streaming). If
// x_s = x - c_i is solid, the population that arrives is
// the one that left x in the direction ib = opp(i) (towards the wall) and was
// reflected. With q the wall distance from x along c_ib (wall point
// x_b = x + q c_ib), u_w the wall velocity at x_b and f~ post-collision values:
//   q <  1/2: f_i(x) = 2q f~_ib(x) + (1-2q) f~_ib(x + c_i) + 6 w_i rho_w c_i.u_w
//   q >= 1/2: f_i(x) = f~_ib(x)/(2q) + (2q-1)/(2q) f~_i(x) + 6 w_i rho_w c_i.u_w/(2q)
// Force on the body from the link (Wen et al. 2014):
//   F = (c_ib - u_w) f~_ib(x) - (c_i - u_w) f_i(x).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "coupling_geometry.h"
#include "lbm_coupling_hook.h"
#include "lbm_d3q19.h"
#include "lbm_memory.h"

namespace lbm {
namespace coupling {

enum class RefillMode { kEquilibrium, kEquilibriumPlusNonEq };

// One particle link, kept between steps while its body's geometry is cached.
struct LinkCache {
  std::size_t cf;  // fluid cell; it pulls direction i from the solid cell cf - c_i
  double q;        // wall distance along c_opp(i)
  double r[3];     // lever arm: wall point - body's xcm at the build (body frame)
  int i;
  int second;      // q < 1/2: the second fluid node cf + c_i exists (else simple bounce-back)
};

struct CouplingOptions {
  RefillMode refill = RefillMode::kEquilibrium;
  bool galilean_correction = true;  // Wen et al. (2014); false = plain Ladd momentum exchange
  bool interpolated = true;         // Bouzidi; false = simple (half-way) bounce-back for every link
  double rho_wall = 1.0;            // density in the moving-wall term (lattice reference density)
  // Momentum of covered nodes goes to the body, momentum given to refilled
  // nodes is taken from it (Aidun, Lu & Ding 1998), so that fluid + particles
  // conserve momentum through the node conversions.
  bool conversion_force = true;
  // Mass-conserving links: linear Bouzidi interpolation adds val - fout - m_w
  // (m_w = the moving-wall term) of mass to the fluid node per link; with this
  // option that excess is taken off the node's rest population in the same
  // step, so each node gets the mass of half-way bounce-back (fout + m_w) and
  // the interpolation's momentum. Local, hence independent of the domain
  // decomposition; the momentum exchange is unchanged. See docs/coupling.md.
  bool mass_conserving = false;
  // With mass_conserving: the links' excess is not taken off each node's rest
  // population but summed over the box (this rank's links, summed by
  // set_sum_over_ranks()'s function) and taken off every fluid node alike in
  // before_collide() (or by the sweep that follows, FluidContext::
  // rest_removal), so the fluid keeps its mass while each link node
  // behaves as plain Bouzidi. The local
  // form turns rest mass into momentum along c_i at nodes whose flow leaves
  // several far walls (q >= 1/2) and can pump such a node up to the Mach
  // limit (docs/coupling.md, "Limitations").
  bool mass_global = false;
  // Geometry cache: a body's solid nodes, links, q values and lever arms are
  // rebuilt only when one of its sphere centres moved by more than this many
  // dx since they were built (translation and rotation both move them), or a
  // rebuilt neighbour may have changed its surroundings. 0 = rebuild every
  // body every step (the uncached algorithm, bitwise).
  double cache_tolerance = 0.0;
};

// Per-step statistics (this rank).
struct CouplingStats {
  long long links = 0;              // links cut this step (owned fluid nodes)
  long long fallbacks = 0;          // links with q < 1/2 and no second fluid node -> simple BB
  long long solid_nodes = 0;        // owned nodes flagged solid by particles
  long long covered = 0;            // owned nodes turned fluid -> solid this step
  long long uncovered = 0;          // owned nodes turned solid -> fluid (refilled) this step
  double mass_created = 0.0;        // sum of populations written into refilled owned nodes
  double mass_destroyed = 0.0;      // sum of populations of covered owned nodes
  long long bodies_rebuilt = 0;     // bodies whose geometry was rebuilt this step (moved or neighbour)
  long long bodies_moved = 0;       // of which: moved beyond the cache tolerance (or new)
  // cumulative since construction
  long long total_fallbacks = 0;
  long long total_links = 0;
  double total_mass_change = 0.0;   // created - destroyed
};

// Wall-clock split of the coupling (seconds, cumulative, this rank).
struct CouplingTiming {
  double flag = 0.0;     // solid flagging (bounding-box sweep)
  double refill = 0.0;   // covered/uncovered nodes
  double links = 0.0;    // link search, q, Bouzidi + momentum exchange (both phases)
  double link_geometry = 0.0;  // of which: link search and q (geometry phase, rebuilt bodies)
  double cache = 0.0;          // which bodies to rebuild (displacement and neighbour tests)
  long long steps = 0;
};

class ParticleCoupling : public CouplingHook {
 public:
  explicit ParticleCoupling(const CouplingOptions &options = CouplingOptions()) : options_(options) {}

  // The particles as the fluid will see them at the next LBM step. Sphere
  // radii are the fluid radii (already shrunk); body indices must stay stable
  // between steps for the same body (refill uses the previous owner's index).
  void set_particles(const std::vector<Sphere> &spheres, const std::vector<Body> &bodies);
  std::vector<Sphere> &spheres() { return spheres_; }
  std::vector<Body> &bodies() { return bodies_; }

  // Cache decisions taken by the caller, for a caller that holds only part of
  // the current spheres (fix lbm/couple on MPI ranks: each rank tests its own
  // atoms with sphere_moved() and the flags are reduced over ranks). moved[b]
  // != 0: body b is rebuilt from its current spheres, which the particles
  // (set_particles) must then hold in full; the other bodies' current spheres
  // may be absent. The decisions are those select_bodies would take with all
  // spheres (moved: not built, a sphere count, id or radius that differs from
  // the view, or a centre that moved beyond the tolerance). Cleared by
  // set_particles().
  void set_moved_bodies(std::vector<char> moved);
  // Sum over the ranks, in place (fix lbm/couple: MPI_Allreduce); the default
  // leaves the values as they are (one rank). before_collide() uses it for the
  // mass_global removal: the box's link excess over the box's fluid nodes.
  void set_sum_over_ranks(std::function<void(double *values, int n)> sum) { sum_over_ranks_ = std::move(sum); }
  // One current sphere against its body's view: true if the body is not
  // built, the view has no sphere of this id and radius, or the centre moved
  // beyond the tolerance (minimum image in periodic dimensions; length: the
  // box in nodes).
  bool sphere_moved(const Sphere &s, const bool periodic[3], const double length[3]) const;
  // Spheres in body b's view (0 for a body not built).
  std::size_t view_size(int b) const;

  // Which bodies are rebuilt this step (the cache decisions, from the
  // particles only); true if any is, i.e. update_geometry will flag, cover or
  // refill nodes. update_geometry() decides itself when this was not called.
  bool prepare_geometry(FluidContext &context) override;
  // After prepare_geometry(): whether a body rebuilt this step, at its old or
  // its new place, comes within two nodes of the boundary layer of a face
  // whose ghost layer copies owned nodes (FluidContext::ghost_copy).
  bool changes_reach_halo(const FluidContext &context) const override;
  // update_geometry() marks the wall-capture rows its changes reach itself
  // (mark_changed_wall_rows), for FluidSolver and direct callers alike.
  void invalidate_changed_wall_rows(FluidContext & /*context*/) const override {}
  // Phase 1 (steps 1-2 above): flags, removal of covered and refill of
  // uncovered OWNED nodes; ghost cells only get their flags (from the
  // geometry, identically on every rank). The caller then re-exchanges the
  // halo (FluidSolver does) so that ghost copies of refilled nodes are exact.
  void update_geometry(FluidContext &context) override;
  // Phase 2 (steps 3-4): links, Bouzidi values into the pull slots of solid
  // cells, momentum exchange. Runs update_geometry() first if it was not
  // called since the last before_collide() (then ghost copies of refilled
  // nodes keep their halo values unless the caller re-exchanges them).
  void before_collide(FluidContext &context) override;

  // This rank's partial per-body force/torque (3 per body, lattice units) of
  // the last before_collide(); torque about the body's xcm.
  const std::vector<double> &force() const { return force_; }
  const std::vector<double> &torque() const { return torque_; }
  const CouplingStats &stats() const { return stats_; }
  const CouplingTiming &timing() const { return timing_; }
  CouplingOptions &options() { return options_; }

  // Owner body of a padded cell after the last step (-1: not a particle node).
  int owner(std::size_t cell) const { return cell < owner_.size() ? owner_[cell] : -1; }
  // The geometry cache's state, for restart files: per body whether its links
  // are cached and the xcm they were built at, and the spheres each body was
  // last flagged with (its view; with tolerance 0, the last step's spheres).
  struct CachedBody {
    bool built = false;
    double xcm[3] = {0.0, 0.0, 0.0};
  };
  std::vector<CachedBody> cached_bodies() const;
  std::vector<Sphere> flagged_spheres() const;
  // After a restart, before the first update_geometry(): flag the nodes of the
  // particles as they were flagged at the last step before the restart
  // (flagged_spheres(); owned ones become kSolid, no mass or force is
  // accounted), and rebuild the cached links of the bodies `cached` marks
  // built, at their build xcm, so that the next step covers, refills and
  // links exactly what the uninterrupted run does. Without `cached` (restart
  // files of version <= 2) every body is rebuilt at the next step.
  void restore_previous_step(const std::vector<Sphere> &spheres, const std::vector<Body> &bodies,
                             FluidContext &context, const std::vector<CachedBody> &cached = {});

 private:
  struct Instance {  // a sphere (or a periodic image of it) touching this block
    double centre[3];  // LOCAL node coordinates
    double r2;
    double radius;
    double shift[3];  // image shift (global index space) subtracted to get the body frame
    int body;
  };
  struct SolidCell {
    std::size_t c;
    int x, y, z;  // local coordinates (-1..n)
    int body;     // owner_[c] (saves the scattered load)
  };
  struct BodyCache {
    std::vector<SolidCell> cells, cells_prev;  // cells the body owns (flag order): now, before this step
    std::vector<LinkCache> links;              // valid while built; by direction i, then in search order
    std::uint32_t dir_start[kQ + 1] = {};      // links of direction i: [dir_start[i], dir_start[i + 1])
    std::vector<Sphere> view;                  // spheres the fluid sees (as at the last build), by id
    double xcm_built[3] = {0.0, 0.0, 0.0};     // the body's xcm when its links were built (lever arms)
    double box[6] = {0, 0, 0, -1, -1, -1};     // global box of the view's spheres (lo, hi; empty: lo > hi)
    long long owned_cells = 0;
    bool built = false;  // links and view valid
    bool moved = false;  // this step: moved beyond the tolerance, new, or not built
    bool dirty = false;  // this step: rebuilt (moved, or a neighbour of a moved body)
  };

  void size_for(const Lattice &lat);  // flag arrays and block extents for this lattice
  // The rows of each wall capture (Lattice::wall_captures) that a moved
  // body's old or new box comes within two nodes of, in the capture's two
  // layers, are marked stale: every node update_geometry changes lies there.
  void mark_changed_wall_rows(FluidContext &context) const;
  // mass_global with Bouzidi links: the links' excess (link_excess_, sum over
  // this rank's links of val - fout - m_w) is taken off every owned fluid
  // node's rest population (pull slot), `per_node` each
  bool mass_removed_globally() const {
    return options_.mass_global && options_.mass_conserving && options_.interpolated;
  }
  long long fluid_nodes(const Lattice &lat) const;
  void remove_mass_uniformly(Lattice &lat, double per_node) const;
  void select_bodies(const FluidContext &ctx);  // moved / dirty per body, view_ = the spheres to flag
  void build_instances(const FluidContext &ctx);
  void flag(FluidContext &ctx);
  void refill(FluidContext &ctx);
  void add_force_torque(int body, const double f[3], const double r[3]);
  void links(FluidContext &ctx);
  void link_geometry(FluidContext &ctx, int body, const std::ptrdiff_t nbr[]);
  static void order_links_by_direction(BodyCache &bc);
  void link_populations(FluidContext &ctx, const std::ptrdiff_t nbr[]);

  CouplingOptions options_;
  std::vector<Sphere> spheres_;
  std::vector<Body> bodies_;
  std::vector<Sphere> view_;  // spheres of the bodies rebuilt this step (flagging and link search)
  std::vector<char> moved_ext_;   // set_moved_bodies()
  bool has_moved_ext_ = false;
  std::vector<double> force_, torque_;
  CouplingStats stats_;
  double link_excess_ = 0.0;  // mass_global: this step's link excess on this rank (lattice units)
  std::function<void(double *, int)> sum_over_ranks_;
  CouplingTiming timing_;

  std::vector<Instance> inst_;
  // SoA copy for the per-solid-cell candidate filter of the link search:
  // centre and (R + sqrt 2)^2 (a sphere can meet a link segment ending at x_s
  // only if |x_s - c| < R + |c_i|, |c_i| <= sqrt 2).
  std::vector<double> inst_x_, inst_y_, inst_z_, inst_reach2_;
  std::vector<int> body_first_, body_last_;  // instance range per body (instances sorted by body)
  // Per-cell flags on huge pages like the lattice: flagging and linking
  // touch them at scattered rows (a 4 KiB page per z plane and array).
  using CellInts = std::vector<int, HugePageAllocator<int>>;
  CellInts owner_;       // per padded cell: owning body, -1 none
  CellInts owner_prev_;  // the same, previous step (equal to owner_ outside update_geometry)
  CellInts owner_inst_;  // per padded cell: instance that flagged it (rebuilt bodies, this step)
  std::vector<BodyCache> cache_;    // per body index
  // The link pass runs over runs of links of one body and one direction.
  struct LinkChunk {
    int body, i;
    std::uint32_t begin, end;
  };
  std::vector<LinkChunk> chunks_;
  std::vector<int> dirty_;          // bodies rebuilt this step, ascending
  std::vector<SolidCell> covered_;    // owned cells of rebuilt bodies that were fluid the step before
  std::vector<SolidCell> uncovered_;  // owned cells released by rebuilt bodies and claimed by none
  std::vector<int> body_box_;       // per body: lo[3], hi[3] of its spheres' nodes (local, clipped)
  std::size_t cells_ = 0;
  int n_[3] = {0, 0, 0};
  bool geometry_done_ = false;  // update_geometry() ran, before_collide() pending
  // select_bodies(): the old and new boxes (global, 6 each) of the bodies moved this step
  std::vector<double> moved_boxes_;
  bool selected_ = false;       // prepare_geometry() ran, update_geometry() pending
};

}  // namespace coupling
}  // namespace lbm
