// Geometry of the particle coupling (LIGGGHTS-free): spheres as the fluid sees
// them (radius shrunk by Sk dx, paper section 2.3) and the exact first
// intersection of a lattice link with a sphere or a union of spheres.
// All quantities in lattice units (dx = 1); positions are in the GLOBAL node
// index space, i.e. global node (i, j, k) sits at (i, j, k) (its SI position is
// box_lo + (index + 0.5) dx, see lbm_lattice.h).
#pragma once

#include <cmath>

namespace lbm {
namespace coupling {

// One sphere of the fluid's view. `radius` is already shrunk (r/dx - Sk);
// spheres with radius <= 0 are invisible to the fluid.
struct Sphere {
  double centre[3];
  double radius;
  int body;     // index into the body table
  int id = -1;  // stable identity within its body (atom tag) for the geometry cache; -1: position in order
};

// Rigid-body state of one body (a plain sphere or a multisphere body).
struct Body {
  double xcm[3] = {0, 0, 0};    // centre of mass, global node index space
  double vcm[3] = {0, 0, 0};    // lattice units (dx/dt)
  double omega[3] = {0, 0, 0};  // 1/dt
};

// Rigid-body velocity of `b` at lever arm r = x - b.xcm: v_cm + omega x r.
inline void rigid_velocity_at_arm(const Body &b, const double r[3], double u[3]) {
  u[0] = b.vcm[0] + b.omega[1] * r[2] - b.omega[2] * r[1];
  u[1] = b.vcm[1] + b.omega[2] * r[0] - b.omega[0] * r[2];
  u[2] = b.vcm[2] + b.omega[0] * r[1] - b.omega[1] * r[0];
}

// Rigid-body velocity of `b` at point x (same frame as b.xcm).
inline void rigid_velocity(const Body &b, const double x[3], double u[3]) {
  const double r[3] = {x[0] - b.xcm[0], x[1] - b.xcm[1], x[2] - b.xcm[2]};
  rigid_velocity_at_arm(b, r, u);
}

// First intersection parameter t in [0, tmax] of the segment p + t d
// (t >= 0) with the sphere |x - c| = R entered from outside; returns a value
// > tmax (here +inf) when the segment does not enter the sphere. If p is
// inside or on the sphere, returns 0.
inline double ray_sphere_entry(const double p[3], const double d[3], const double c[3], double radius,
                               double tmax = 1.0) {
  const double m0 = p[0] - c[0], m1 = p[1] - c[1], m2 = p[2] - c[2];
  const double cc = m0 * m0 + m1 * m1 + m2 * m2 - radius * radius;
  if (cc <= 0.0) return 0.0;
  const double a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
  const double b = m0 * d[0] + m1 * d[1] + m2 * d[2];  // half the linear coefficient
  if (b >= 0.0) return INFINITY;                       // moving away from the centre
  const double disc = b * b - a * cc;
  if (disc < 0.0) return INFINITY;
  // Numerically stable smaller root: t = cc / (-b + sqrt(disc)).
  const double t = cc / (-b + std::sqrt(disc));
  return t <= tmax ? t : INFINITY;
}

// First intersection with the union of spheres[first..last) (all spheres of
// one body): the minimum over the spheres. Returns the index of the sphere hit
// in *hit (or -1) and t (INFINITY when nothing is hit within tmax).
template <class SphereLike>
inline double ray_union_entry(const double p[3], const double d[3], const SphereLike *spheres, int first, int last,
                              int *hit, double tmax = 1.0) {
  double best = INFINITY;
  int best_i = -1;
  for (int s = first; s < last; ++s) {
    const double t = ray_sphere_entry(p, d, spheres[s].centre, spheres[s].radius, tmax);
    if (t < best) {
      best = t;
      best_i = s;
    }
  }
  if (hit) *hit = best_i;
  return best;
}

}  // namespace coupling
}  // namespace lbm
