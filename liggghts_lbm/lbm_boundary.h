// Box-face boundary conditions. Each of the six faces of the global box is
// periodic or a wall of one kind; walls sit at the box face, half-way between
// the outermost node layer and the ghost layer (see lbm_lattice.h).
#pragma once

#include <cstddef>
#include <cstdint>

#include "lbm_lattice.h"

namespace lbm {

enum class FaceType {
  kPeriodic,    // handled by the halo exchange / periodic copy
  kNoSlip,      // half-way bounce-back, wall at rest
  kMoving,      // half-way bounce-back with wall velocity (Ladd 1994)
  kFreeSlip,    // specular reflection: zero normal velocity, zero shear stress
  kNavierSlip,  // partial slip u_t = b du_t/dn at the wall, slip length b
};

struct FaceBoundary {
  FaceType type = FaceType::kPeriodic;
  double wall_velocity[3] = {0, 0, 0};  // lattice units (kMoving only)
  double slip_length = 0.0;             // lattice units (kNavierSlip only), >= 0
  // (addition) kNavierSlip only: magic parameter Lambda of the bulk collision
  // (TRT: CollisionParams::magic; BGK: (tau - 1/2)^2). Used to cancel the
  // Lambda-dependent wall-location error of bounce-back in the slip velocity;
  // the default matches the default TRT collision (no correction needed).
  double bounce_back_magic = 3.0 / 16.0;
};

// Face order: 0 = x lo, 1 = x hi, 2 = y lo, 3 = y hi, 4 = z lo, 5 = z hi.
struct BoxBoundaries {
  FaceBoundary face[6];
};

// For every owned fluid node adjacent to a wall face of THIS block that lies
// on the global box face (is_global_face[f] true), write the populations the
// node will read across that face into their pull slots (lbm_lattice.h, in
// either phase; precision as the lattice's). Call after the
// halo exchange (it may read ghost cells along the wall). body_force is needed
// by kNavierSlip to evaluate the near-wall velocity (may be nullptr).
void apply_face_boundaries(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6],
                           const double body_force[3]);

// Force the fluid exerts on the wall faces of this block (lattice units),
// added per plane along `axis` into rows[3 * (offset + k) + e] (k the owned
// plane, offset = lattice.offset(axis), e the component). Call after
// apply_face_boundaries and before the sweep: each link from an owned fluid
// node x across a wall face carries the population the node streamed out,
// f_out = post(opp(i), x), and the one the face returned, f_in = pull(i, x),
// c_i pointing into the fluid; the face takes the momentum -c_i (f_out + f_in)
// (Ladd 1994's momentum exchange, for every wall rule alike). A link across
// several faces (edges, corners) counts once, for the lowest-index face, as
// in apply_face_boundaries. The normal component includes the reference
// pressure rho0 cs^2 the rest state exerts.
void add_face_forces(const Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6], int axis,
                     double *rows);

// Serial stand-in for the halo exchange along the periodic dimensions (dims
// with periodic[d] true), by the lattice's phase as HaloExchange does
// (lbm_halo.h): phase 1 copies all 19 slots of the image cells into the ghost
// cells (edges and corners by composition, x then y then z); phase 0 moves
// what the sweep streamed into the ghost layer to the image cells (z, y, x)
// and, with ghost_posts (the full halo's kAll: coupled runs), also fills the
// ghost-post store.
void copy_periodic_ghosts(Lattice &lattice, const bool periodic[3], bool ghost_posts = false);

// Register the kernel's wall captures (lbm_lattice.h, WallCapture; with the
// fused walls) of the Navier-slip and moving y and z faces of this block
// that lie on the global box face (is_global_face[f]), where the block has
// the layers they need along the normal (2 for Navier, 1 for moving). x
// faces and thinner blocks keep the walls' own reads. Call once after the
// boundaries are set up (FluidSolver does).
void add_wall_captures(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6]);

// Mark ghost cells behind wall faces as kWall (so particle coupling and output
// can tell them apart); call once after setting up the boundaries.
void mark_wall_ghosts(Lattice &lattice, const BoxBoundaries &faces, const bool is_global_face[6]);

// --- additions (lbm core engineer) -----------------------------------------
// Navier slip wall velocity (one tangential component) used by kNavierSlip:
// moving-wall bounce-back (Ladd) whose wall velocity u_w is chosen so that the
// quadratic through the first two fluid nodes, u1 = u(1/2), u2 = u(3/2)
// (n = distance from the wall, lattice units), satisfies the Navier condition
// u(0) = b du/dn(0) at the wall:  a1 = (9 u1 - u2)/(3 + 8 b),
// a2 = 4 (u1 - (b + 1/2) a1),  u_w = b a1 + (16 Lambda - 3)/12 a2
// (the last term cancels the bounce-back wall offset for Lambda != 3/16).
// Exact for any parabolic profile: slip-Poiseuille is reproduced to round-off
// with TRT (any Lambda, given here) and with BGK (Lambda = (tau - 1/2)^2).
// Inline: the walls' row loops and the kernel's wall capture vectorise it.
inline double navier_slip_velocity(double u1, double u2, double slip_length, double magic = 3.0 / 16.0) {
  // Quadratic u(n) = a0 + a1 n + a2 n^2 through u1, u2 with a0 = b a1; half-way
  // bounce-back with wall velocity u_w gives, for a parabola, the fluid wall
  // value a0 = u_w - (16 Lambda - 3)/12 a2, hence u_w below.
  const double b = slip_length;
  const double a1 = (9.0 * u1 - u2) / (3.0 + 8.0 * b);
  const double a2 = 4.0 * (u1 - (b + 0.5) * a1);
  return b * a1 + (16.0 * magic - 3.0) / 12.0 * a2;
}
// Node 2 may be owned fluid or a halo-filled ghost (kGhost; needs all 19
// populations there, HaloMode::kAll). Fallback when node 2 is neither (linear
// fit): u_w = 2 b u1 / (1 + 2 b).
inline double navier_slip_velocity_linear(double u1, double slip_length) {
  return 2.0 * slip_length * u1 / (1.0 + 2.0 * slip_length);
}

// Ladd (1994) moving-wall term of link i: 2 w_i rho (c_i . u_w) / cs^2.
inline double ladd_term(int i, double rho, const double uw[3]) {
  const double cuw = kCx[i] * uw[0] + kCy[i] * uw[1] + kCz[i] * uw[2];
  return 2.0 * kWeight[i] * rho * cuw / kCs2;
}

// Whether the m node types at t are all `type`: an OR reduction without an
// early exit, which vectorises (the early-exit loop ran byte by byte and took
// a fifth of the flume faces' time).
inline bool all_of_type(const std::uint8_t *__restrict t, int m, std::uint8_t type) {
  unsigned acc = 0;
  for (int x = 0; x < m; ++x) acc |= static_cast<unsigned>(t[x] ^ type);
  return acc == 0;
}

// The rule of moving and Navier-slip faces on m consecutive face nodes from
// cell cb: bounce-back plus the Ladd term, f_i(x) = f*_opp(i)(x) + ladd_term,
// into the pull slot of every inward direction dirs[k] of the face's fluid
// nodes (t: their node types; all_fluid: all of them fluid). pull[k], bb[k]:
// offsets from a node's cell of that pull slot and of the post slot of
// opp(dirs[k]); rho, (ux, uy, uz): density and wall velocity per node. The
// walls (face_interior) and the kernel's fused walls (WallCapture) both run
// it. Equal weights of i and opp(i): the stored shift cancels.
template <class T>
inline void ladd_bounce_row(T *A, const int *dirs, int ndirs, const std::ptrdiff_t *pull, const std::ptrdiff_t *bb,
                            std::ptrdiff_t cb, int m, const std::uint8_t *t, bool all_fluid, const double *rho,
                            const double *ux, const double *uy, const double *uz) {
  const double *__restrict rr = rho;
  const double *__restrict ua = ux;
  const double *__restrict ub = uy;
  const double *__restrict uc = uz;
  const std::uint8_t *__restrict tt = t;
  for (int k = 0; k < ndirs; ++k) {
    const int i = dirs[k];
    T *__restrict to = A + (pull[k] + cb);
    const T *__restrict from = A + (bb[k] + cb);
    if (all_fluid) {  // no node to skip: one vectorised loop
      for (int x = 0; x < m; ++x) {
        const double u[3] = {ua[x], ub[x], uc[x]};
        to[x] = static_cast<T>(static_cast<double>(from[x]) + (0.0 + ladd_term(i, rr[x], u)));
      }
      continue;
    }
    for (int x = 0; x < m; ++x) {
      if (tt[x] != kFluid) continue;
      const double u[3] = {ua[x], ub[x], uc[x]};
      to[x] = static_cast<T>(static_cast<double>(from[x]) + (0.0 + ladd_term(i, rr[x], u)));
    }
  }
}

}  // namespace lbm
