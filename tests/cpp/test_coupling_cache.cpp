// Geometry cache of the particle coupling (CouplingOptions::cache_tolerance,
// fix lbm/couple geometry_tolerance): a body whose spheres moved less than the
// tolerance, and whose neighbourhood did not change, keeps its solid nodes and
// links. Checked against the uncached algorithm (tolerance 0) on scenes where
// the cache must be exact: static bodies, and bodies that move in jumps larger
// than the tolerance next to bodies at rest (the cached neighbours must be
// rebuilt exactly when a jump can change what their links read).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "test_coupling_common.h"

namespace {

using lbm::coupling::Body;
using lbm::coupling::Sphere;

// A three-sphere grain (r 1.3-1.8 dx) with its xcm at (x, y, z), velocity v.
void grain(double x, double y, double z, const double v[3], int body, std::vector<Sphere> &sp,
           std::vector<Body> &bodies) {
  Body b = cpltest::body_at(x, y, z);
  for (int d = 0; d < 3; ++d) b.vcm[d] = v[d];
  b.omega[2] = 0.002;
  bodies.push_back(b);
  const double off[3][4] = {{-1.6, 0.3, 0.0, 1.8}, {0.9, -0.4, 0.5, 1.5}, {2.2, 0.6, -0.3, 1.3}};
  for (int k = 0; k < 3; ++k) {
    Sphere s = cpltest::sphere(x + off[k][0], y + off[k][1], z + off[k][2], off[k][3], body);
    s.id = 10 * body + k;
    sp.push_back(s);
  }
}

struct SceneRun {
  std::vector<double> force, torque;   // per step, all bodies (3 each)
  std::vector<long long> rebuilt, links;
  long full_halo_steps = 0;  // steps that exchanged the full halo (FluidSolver)
  long long spheres_handed = 0;  // caller_decides: spheres handed over, all steps
};

// Five grains in a periodic 40 x 24 x 24 box with a driven flow: grain 0
// moves along x in jumps of `jump` dx every `period` steps (xcm and spheres
// together; its vcm says it moves at jump/period), grain 1 sits beside its
// path (within reach of it), grains 2-4 sit far away, one across the periodic
// seam. `shuffle` permutes the spheres handed over each step (as the ranks'
// gather would); `wrap` hands grain 1 over at its image one box length
// further in x every other jump period (as LIGGGHTS wraps a body's xcm into
// the box, its spheres following at the minimum image). `caller_decides`:
// the cache decisions are taken as fix lbm/couple takes them on MPI ranks
// (ParticleCoupling::sphere_moved per sphere, the sphere count against the
// view, set_moved_bodies) and only the moved bodies' spheres are handed over.
// A hook that reports a geometry change every step within reach of the
// halo: FluidSolver then exchanges the full halo before and after the
// geometry update at every step, as it did for every change before
// changes_reach_halo.
struct FullHaloEveryStep : lbm::CouplingHook {
  bool prepare_geometry(lbm::FluidContext &) override { return true; }
  void before_collide(lbm::FluidContext &) override {}
};

// x_start: grain 0's first xcm; full_halo: the solver's full halo at every step (FullHaloEveryStep).
SceneRun run_scene(double tolerance, int steps, double jump, int period, bool shuffle, bool wrap = false,
                   bool caller_decides = false, bool drop_last = false, double x_start = 6.0,
                   bool full_halo = false) {
  cpltest::Sim s(40, 24, 24, 0.6);
  FullHaloEveryStep full_hook;
  if (full_halo) s.solver.add_hook(&full_hook);
  s.set_force(2e-6, 0, 0);
  s.cpl.options().cache_tolerance = tolerance;
  s.cpl.options().mass_conserving = true;
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  std::mt19937 gen(3);
  SceneRun r;
  for (int t = 0; t < steps; ++t) {
    std::vector<Sphere> sp;
    std::vector<Body> bodies;
    const double x0 = x_start + jump * (t / period);
    const double v0[3] = {jump / period, 0.0, 0.0};
    grain(x0, 11.0, 12.0, v0, 0, sp, bodies);
    const double x1 = 12.0 + (wrap && (t / period) % 2 == 1 ? 40.0 : 0.0);
    grain(x1, 16.5, 12.5, zero, 1, sp, bodies);  // 4.5 dx beside grain 0's path
    grain(30.0, 6.0, 6.0, zero, 2, sp, bodies);
    grain(38.5, 18.0, 18.0, zero, 3, sp, bodies);  // across the periodic seam in x
    if (!drop_last || t < steps / 2) grain(24.0, 6.0, 19.0, zero, 4, sp, bodies);  // drop_last: then deleted
    if (shuffle) std::shuffle(sp.begin(), sp.end(), gen);
    if (caller_decides) {
      const bool periodic[3] = {true, true, true};
      const double length[3] = {40.0, 24.0, 24.0};
      std::vector<char> moved(bodies.size(), 0);
      std::vector<std::size_t> count(bodies.size(), 0);
      for (const Sphere &q : sp) {
        ++count[q.body];
        if (s.cpl.sphere_moved(q, periodic, length)) moved[q.body] = 1;
      }
      for (std::size_t b = 0; b < bodies.size(); ++b) moved[b] |= count[b] != s.cpl.view_size(static_cast<int>(b));
      std::vector<Sphere> travelling;
      for (const Sphere &q : sp)
        if (moved[q.body]) travelling.push_back(q);
      r.spheres_handed += static_cast<long long>(travelling.size());
      s.cpl.set_particles(travelling, bodies);
      s.cpl.set_moved_bodies(moved);
    } else {
      s.cpl.set_particles(sp, bodies);
    }
    s.step();
    r.force.insert(r.force.end(), s.cpl.force().begin(), s.cpl.force().end());
    r.torque.insert(r.torque.end(), s.cpl.torque().begin(), s.cpl.torque().end());
    r.rebuilt.push_back(s.cpl.stats().bodies_rebuilt);
    r.links.push_back(s.cpl.stats().links);
  }
  r.full_halo_steps = s.solver.full_halo_steps();
  if (full_halo) s.solver.remove_hook(&full_hook);
  return r;
}

// Forces and torques of the cached run equal the uncached ones to round-off
// (1e-11 of the largest), and exactly grain 0 and its neighbour are rebuilt
// at every jump.
void expect_round_off_equal_with_jump_rebuilds(const SceneRun &ref, const SceneRun &cached, int steps, int period) {
  double fmax = 0.0, tmax = 0.0;
  for (std::size_t k = 0; k < ref.force.size(); ++k) {
    fmax = std::max(fmax, std::fabs(ref.force[k]));
    tmax = std::max(tmax, std::fabs(ref.torque[k]));
  }
  for (std::size_t k = 0; k < ref.force.size(); ++k) {
    ASSERT_NEAR(ref.force[k], cached.force[k], 1e-11 * fmax) << "force entry " << k;
    ASSERT_NEAR(ref.torque[k], cached.torque[k], 1e-11 * tmax) << "torque entry " << k;
  }
  for (int t = 1; t < steps; ++t) ASSERT_EQ(cached.rebuilt[t], t % period == 0 ? 2 : 0) << "step " << t;
}

}  // namespace

TEST(CouplingCache, StaticBodiesGiveBitwiseTheUncachedResult) {
  const SceneRun ref = run_scene(0.0, 200, 0.0, 1, false);
  const SceneRun cached = run_scene(0.3, 200, 0.0, 1, false);
  ASSERT_EQ(ref.force.size(), cached.force.size());
  for (std::size_t k = 0; k < ref.force.size(); ++k) {
    ASSERT_EQ(ref.force[k], cached.force[k]) << "force entry " << k;
    ASSERT_EQ(ref.torque[k], cached.torque[k]) << "torque entry " << k;
  }
  EXPECT_EQ(ref.rebuilt[5], 5);  // tolerance 0: every body every step
  EXPECT_EQ(cached.rebuilt[0], 5);
  for (std::size_t t = 1; t < cached.rebuilt.size(); ++t) ASSERT_EQ(cached.rebuilt[t], 0) << "step " << t;
  EXPECT_GT(std::fabs(ref.force[3 * 200 - 15]), 0.0);  // the flow does push the grains
  // the steps after the first changed no node: the 5-population halo once,
  // bitwise the result of the full halo twice (grain 3 lies across the seam)
  EXPECT_EQ(ref.full_halo_steps, 200);
  EXPECT_EQ(cached.full_halo_steps, 1);
}

TEST(CouplingCache, JumpingBodyRebuildsItsNeighboursAndMatchesTheUncachedResult) {
  // jumps of 0.37 dx every 10 steps (> tolerance 0.1): the cached run must
  // equal the uncached one bitwise, which holds only if grain 1 (in reach of
  // grain 0's boxes) is rebuilt at every jump and the far grains never are
  const int steps = 300, period = 10;
  const SceneRun ref = run_scene(0.0, steps, 0.37, period, false);
  const SceneRun cached = run_scene(0.1, steps, 0.37, period, false);
  for (std::size_t k = 0; k < ref.force.size(); ++k) {
    ASSERT_EQ(ref.force[k], cached.force[k]) << "force entry " << k << " (step " << k / 15 << ")";
    ASSERT_EQ(ref.torque[k], cached.torque[k]) << "torque entry " << k;
  }
  for (int t = 1; t < steps; ++t) {
    const long long expect = t % period == 0 ? 2 : 0;  // grain 0 and its neighbour grain 1
    ASSERT_EQ(cached.rebuilt[t], expect) << "step " << t;
    ASSERT_EQ(cached.links[t], ref.links[t]) << "step " << t;
  }
  // the first step only: grain 0 jumps 4 dx and more away from the periodic faces
  EXPECT_EQ(cached.full_halo_steps, 1);
}

TEST(CouplingCache, ChangesAwayFromTheCopiedFacesKeepTheInwardHaloBitwise) {
  // The 5-population halo once, where a step's changes stay two nodes and
  // more away from every face whose ghost layer is a copy (here the periodic
  // images), gives bitwise the result of the full halo before and after the
  // geometry update at every step. Grain 0 starts in the middle (never near a
  // face) or jumps across the periodic seam in x (there the full halo runs).
  const int steps = 300, period = 10;
  for (const double x_start : {14.0, 31.0}) {
    const SceneRun full = run_scene(0.1, steps, 0.37, period, false, false, false, false, x_start, true);
    const SceneRun mixed = run_scene(0.1, steps, 0.37, period, false, false, false, false, x_start, false);
    for (std::size_t k = 0; k < full.force.size(); ++k) {
      ASSERT_EQ(full.force[k], mixed.force[k]) << "x_start " << x_start << " force entry " << k;
      ASSERT_EQ(full.torque[k], mixed.torque[k]) << "x_start " << x_start << " torque entry " << k;
    }
    EXPECT_EQ(full.full_halo_steps, steps);
    if (x_start < 20.0) {
      EXPECT_EQ(mixed.full_halo_steps, 1);
    } else {
      // grain 0's box, x - 3.4 to x + 3.5, comes within 2 nodes of the upper
      // face's layers (x = 39, 40) from xcm 33.5 on, i.e. from its 7th jump
      // (31 + 7 x 0.37 = 33.6) to the last (41.7): the first step and 23 jumps
      EXPECT_EQ(mixed.full_halo_steps, 1 + 23) << "x_start " << x_start;
    }
  }
}

TEST(CouplingCache, SphereOrderChangingEveryStepChangesOnlyTheSummationOrder) {
  // the gather over ranks hands the spheres over in any order: the cache
  // compares them by id, so the same links are kept; the sums over a body's
  // links run in another order than the uncached run's (round-off only)
  const int steps = 300, period = 10;
  const SceneRun ref = run_scene(0.0, steps, 0.37, period, true);
  const SceneRun cached = run_scene(0.1, steps, 0.37, period, true);
  expect_round_off_equal_with_jump_rebuilds(ref, cached, steps, period);
}

TEST(CouplingCache, BodyWrappedAcrossThePeriodicBoxIsRebuiltAtItsCurrentImage) {
  // grain 1 is handed over one box length further every other period; when
  // grain 0's jumps make it rebuild (from its cached spheres), its lever arms
  // must be measured from its current xcm: forces as in the uncached run
  // (round-off: the image shift enters the wall point's coordinates)
  const int steps = 300, period = 10;
  const SceneRun ref = run_scene(0.0, steps, 0.37, period, false, true);
  const SceneRun cached = run_scene(0.1, steps, 0.37, period, false, true);
  expect_round_off_equal_with_jump_rebuilds(ref, cached, steps, period);
}

TEST(CouplingCache, DecisionsOfACallerWithTheMovedBodiesSpheresOnlyAreBitwiseTheSame) {
  // fix lbm/couple on MPI ranks: each rank tests its own atoms, the flags are
  // reduced, only the moved bodies' spheres travel; here one caller does all
  // of it. Jumps, a neighbour, the periodic seam, a wrapped body and a sphere
  // order that changes every step: bitwise the run that hands over all spheres.
  const int steps = 300, period = 10;
  const SceneRun all = run_scene(0.1, steps, 0.37, period, true, true);
  const SceneRun moved = run_scene(0.1, steps, 0.37, period, true, true, true);
  for (std::size_t k = 0; k < all.force.size(); ++k) {
    ASSERT_EQ(all.force[k], moved.force[k]) << "force entry " << k << " (step " << k / 15 << ")";
    ASSERT_EQ(all.torque[k], moved.torque[k]) << "torque entry " << k;
  }
  for (int t = 0; t < steps; ++t) {
    ASSERT_EQ(moved.rebuilt[t], all.rebuilt[t]) << "step " << t;
    ASSERT_EQ(moved.links[t], all.links[t]) << "step " << t;
  }
  // all 15 spheres at the first step, then grain 0's 3 at its 29 jumps
  EXPECT_EQ(moved.spheres_handed, 15 + 3 * (steps / period - 1));
  // the last body deleted half-way (the body table shrinks): the same again
  const SceneRun all_d = run_scene(0.1, steps, 0.37, period, true, true, false, true);
  const SceneRun moved_d = run_scene(0.1, steps, 0.37, period, true, true, true, true);
  for (std::size_t k = 0; k < all_d.force.size(); ++k) ASSERT_EQ(all_d.force[k], moved_d.force[k]) << "entry " << k;
  for (int t = 0; t < steps; ++t) ASSERT_EQ(moved_d.rebuilt[t], all_d.rebuilt[t]) << "step " << t;
  EXPECT_EQ(moved_d.rebuilt[steps / 2 + 1], all_d.rebuilt[steps / 2 + 1]);
}

TEST(CouplingCache, JitterBelowTheToleranceKeepsTheForceOnRestingGrains) {
  // resting grains that rattle by up to 0.025 dx per coordinate (DEM contacts): the cache
  // keeps their geometry (a pose up to 0.043 dx from the true one); the mean
  // drag stays within 2 % of the grains' drag at rest, as does the uncached
  // result, which rebuilds (and converts nodes) at every step
  auto run = [](double tol, double amp, long long *rebuilt) {
    cpltest::Sim s(32, 24, 24, 0.6);
    s.set_force(2e-6, 0, 0);
    s.cpl.options().cache_tolerance = tol;
    s.cpl.options().mass_conserving = true;
    const double zero[3] = {0, 0, 0};
    s.init_uniform(1.0, zero);
    std::mt19937 gen(11);
    std::uniform_real_distribution<double> u(-amp, amp);
    double fsum = 0.0;
    *rebuilt = 0;
    const int steps = 3000;
    for (int t = 0; t < steps; ++t) {
      std::vector<Sphere> sp;
      std::vector<Body> bodies;
      grain(10.0 + u(gen), 11.0 + u(gen), 12.0 + u(gen), zero, 0, sp, bodies);
      grain(20.0 + u(gen), 12.0 + u(gen), 11.5 + u(gen), zero, 1, sp, bodies);
      for (Body &b : bodies) b.omega[2] = 0.0;
      s.cpl.set_particles(sp, bodies);
      s.step();
      if (t > 0) *rebuilt += s.cpl.stats().bodies_rebuilt;
      if (t >= steps / 2) fsum += s.cpl.force()[0] + s.cpl.force()[3];
    }
    return fsum / (steps / 2);
  };
  long long rb0 = 0, rb1 = 0, rbs = 0;
  const double fs = run(0.0, 0.0, &rbs);  // the grains at rest exactly
  const double f0 = run(0.0, 0.025, &rb0);
  const double f1 = run(0.1, 0.025, &rb1);
  std::printf("[ RESULT ] rattling grains: mean drag at rest %.6e; rattling uncached %.6e (%.5f), cached at tol 0.1 "
              "%.6e (%.5f); rebuilds %lld / %lld\n",
              fs, f0, f0 / fs, f1, f1 / fs, rb1, rb0);
  EXPECT_GT(fs, 0.0);
  EXPECT_NEAR(f1 / fs, 1.0, 0.02);
  EXPECT_NEAR(f0 / fs, 1.0, 0.02);
  EXPECT_EQ(rb1, 0);
  EXPECT_EQ(rb0, 2 * 2999);
}

// A body index without spheres (a multisphere body LIGGGHTS deleted or lost:
// the fix's body index space keeps its slot) beside cached grains: its empty
// view is "unchanged" every step and must not be read (it was: a segfault in
// the paper-flume benchmark with 998 of 1000 grains). Equal to tolerance 0.
TEST(CouplingCache, BodyWithoutSpheresIsSkipped) {
  auto run = [](double tolerance) {
    cpltest::Sim s(24, 24, 24, 0.6);
    s.set_force(2e-6, 0, 0);
    s.cpl.options().cache_tolerance = tolerance;
    const double zero[3] = {0, 0, 0};
    s.init_uniform(1.0, zero);
    std::vector<double> f;
    for (int t = 0; t < 6; ++t) {
      std::vector<Sphere> sp;
      std::vector<Body> bodies;
      grain(8.0, 11.0, 12.0, zero, 0, sp, bodies);
      bodies.push_back(cpltest::body_at(16.0, 12.0, 12.0));  // body 1: no spheres
      grain(16.0, 6.0, 6.0, zero, 2, sp, bodies);
      s.cpl.set_particles(sp, bodies);
      s.step();
      f.insert(f.end(), s.cpl.force().begin(), s.cpl.force().end());
    }
    return f;
  };
  const std::vector<double> cached = run(0.1), uncached = run(0.0);
  ASSERT_EQ(cached.size(), uncached.size());
  for (std::size_t k = 0; k < cached.size(); ++k) EXPECT_EQ(cached[k], uncached[k]) << k;
  EXPECT_EQ(cached[3], 0.0);  // body 1 feels nothing
}

TEST(CouplingCache, SphereMovedFindsItsViewSphereWhateverTheIds) {
  // sphere_moved() looks a sphere up in its body's view (sorted by id) at
  // id - first id, then by binary search: a body with consecutive ids, one
  // with gaps and unordered input, and a sphere the view does not have
  cpltest::Sim s(24, 24, 24, 0.6);
  s.cpl.options().cache_tolerance = 0.25;
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  std::vector<Sphere> sp;
  std::vector<Body> bodies{cpltest::body_at(6, 12, 12), cpltest::body_at(17, 12, 12)};
  const int ids[2][3] = {{40, 41, 42}, {9, 3, 25}};
  for (int b = 0; b < 2; ++b)
    for (int k = 0; k < 3; ++k) {
      Sphere q = cpltest::sphere(bodies[b].xcm[0] - 1.5 + 1.5 * k, 12.0, 12.0, 1.4, b);
      q.id = ids[b][k];
      sp.push_back(q);
    }
  s.cpl.set_particles(sp, bodies);
  s.step();  // builds both views
  const bool periodic[3] = {true, true, true};
  const double length[3] = {24.0, 24.0, 24.0};
  for (const Sphere &q : sp) {
    Sphere a = q;
    a.centre[1] += 0.2;  // below the tolerance
    EXPECT_FALSE(s.cpl.sphere_moved(a, periodic, length)) << "id " << q.id;
    a.centre[0] += 24.0;  // the same point, one box length on
    EXPECT_FALSE(s.cpl.sphere_moved(a, periodic, length)) << "id " << q.id << " at its periodic image";
    a.centre[2] += 0.3;  // now 0.36 dx away
    EXPECT_TRUE(s.cpl.sphere_moved(a, periodic, length)) << "id " << q.id;
    Sphere r = q;
    r.radius += 0.1;  // another sphere under the same id
    EXPECT_TRUE(s.cpl.sphere_moved(r, periodic, length)) << "id " << q.id;
  }
  Sphere stranger = sp[4];
  stranger.id = 4;  // between the second body's ids, not in its view
  EXPECT_TRUE(s.cpl.sphere_moved(stranger, periodic, length));
  stranger.id = 43;  // one past the first body's ids, in the second body
  EXPECT_TRUE(s.cpl.sphere_moved(stranger, periodic, length));
}

namespace {

// Reports a change every step without asking for the full halo; after the
// geometry update it records how many rows of each y face's wall capture are
// stale (inspect) or, with inspect false, marks them all stale, as every
// change did before the captures kept their rows.
struct WallRowProbe : lbm::CouplingHook {
  bool inspect = true;
  std::vector<int> stale_lo, stale_hi;  // per step: stale rows of face 2 (y lo) and 3 (y hi)
  int rows = 0;
  bool prepare_geometry(lbm::FluidContext &) override { return true; }
  bool changes_reach_halo(const lbm::FluidContext &) const override { return false; }
  void invalidate_changed_wall_rows(lbm::FluidContext &ctx) const override {
    auto *self = const_cast<WallRowProbe *>(this);
    if (!inspect) {
      ctx.lattice.invalidate_wall_captures();
      return;
    }
    int n[2] = {0, 0};
    for (const lbm::WallCapture &c : ctx.lattice.wall_captures()) {
      if (c.face != 2 && c.face != 3) continue;
      self->rows = static_cast<int>(c.row_stale.size());
      for (unsigned char v : c.row_stale) n[c.face - 2] += v;
    }
    self->stale_lo.push_back(n[0]);
    self->stale_hi.push_back(n[1]);
  }
  void before_collide(lbm::FluidContext &) override {}
};

struct WallScene {
  std::vector<double> force, torque;
  std::vector<int> stale_lo, stale_hi;
  int rows = 0;
};

// Navier-slip side walls (y), periodic x and z, a driven flow: grain 0 jumps
// along x 4 nodes from the y-lo wall, grain 1 sits at rest in mid-channel.
WallScene run_wall_scene(bool rows_kept, int steps, int period) {
  lbm::BoxBoundaries faces;
  for (int f : {2, 3}) {
    faces.face[f].type = lbm::FaceType::kNavierSlip;
    faces.face[f].slip_length = 0.8;
  }
  cpltest::Sim s(40, 24, 24, 0.6, lbm::CollisionModel::kTRT, faces);
  s.set_force(2e-6, 0, 0);
  s.cpl.options().cache_tolerance = 0.1;
  s.cpl.options().mass_conserving = true;
  const double zero[3] = {0, 0, 0};
  s.init_uniform(1.0, zero);
  WallRowProbe probe;
  probe.inspect = rows_kept;
  s.solver.add_hook(&probe);
  WallScene r;
  for (int t = 0; t < steps; ++t) {
    std::vector<Sphere> sp;
    std::vector<Body> bodies;
    const double v0[3] = {0.37 / period, 0.0, 0.0};
    grain(8.0 + 0.37 * (t / period), 4.0, 12.0, v0, 0, sp, bodies);
    grain(26.0, 12.0, 12.0, zero, 1, sp, bodies);
    s.cpl.set_particles(sp, bodies);
    s.step();
    r.force.insert(r.force.end(), s.cpl.force().begin(), s.cpl.force().end());
    r.torque.insert(r.torque.end(), s.cpl.torque().begin(), s.cpl.torque().end());
  }
  s.solver.remove_hook(&probe);
  r.stale_lo = probe.stale_lo;
  r.stale_hi = probe.stale_hi;
  r.rows = probe.rows;
  return r;
}

}  // namespace

TEST(CouplingCache, WallCapturesKeepTheRowsNoMovedBodyReaches) {
  // A step that moves a grain next to a Navier wall marks only the capture
  // rows its old and new boxes reach (here z 8 to 16); the walls recompute
  // those and read the kernel's capture elsewhere: bitwise the result of
  // recomputing every row whenever a node changed.
  const int steps = 120, period = 10;
  const WallScene all = run_wall_scene(false, steps, period);
  const WallScene kept = run_wall_scene(true, steps, period);
  for (std::size_t k = 0; k < all.force.size(); ++k) {
    ASSERT_EQ(all.force[k], kept.force[k]) << "force entry " << k << " (step " << k / 6 << ")";
    ASSERT_EQ(all.torque[k], kept.torque[k]) << "torque entry " << k;
  }
  ASSERT_EQ(kept.rows, 24);
  ASSERT_EQ(static_cast<int>(kept.stale_lo.size()), steps);
  for (int t = 0; t < steps; t += period) {
    // grain 0's box spans z 10.2 to 14.0 (radii included), its y 2.1 to 5.9,
    // within 2 nodes of the y-lo layers 0 and 1: rows z 8 to 16 with the margin
    EXPECT_EQ(kept.stale_lo[t], 9) << "step " << t;
    EXPECT_EQ(kept.stale_hi[t], 0) << "step " << t;  // 16 nodes from the y-hi wall
    EXPECT_EQ(kept.stale_lo[t + 1], 0) << "step " << t + 1;  // no jump, no change
  }
}
