// Benchmark driver of the particle coupling core (serial, LIGGGHTS-free):
// the flume-like scene of issue 3 -- a 240 x 22 x 300 lattice (x periodic,
// no-slip y and z faces), N multisphere bodies of 20 spheres each, moving and
// rotating every LBM step -- timed per LBM step, split into
//   fluid:    box-face walls + stream-collide kernel (FluidSolver's timers),
//   coupling: flagging, refill, link geometry (search + exact q), link
//             populations (Bouzidi + momentum exchange).
// A measurement, not a test: prints figures (medians over the timed steps).
//
//   bench_coupling_core [--bodies 250,500,1000,2000] [--shrink 0.7] [--steps 20]
//                       [--templates multisphere_templates] [--dx 5e-4]
//
// Grains: with --templates, the shipped template library (files *.multisphere,
// "x y z r" in m per line), drawn at random, at lattice spacing --dx (the
// paper's flume: 0.5 mm, grains of d_eq ~ 3.9 mm = 7.8 dx, spheres of radius
// ~1.2-3.7 dx). Without it, a bent, flattened chain of 20 spheres of radius 0.9-1.4 dx (the
// 4 x 2.5 x 1.5 mm grains of benchmarks/bench_coupling.in at dx = 0.5 mm),
// radius reduced by --shrink (Sk, in dx), placed at random without regard
// to overlap (overlaps change the link count by a few per cent only), each
// translating at 0.01-0.03 dx/step and rotating at 0.002 rad/step so that
// nodes are covered and uncovered every step as in a transport run.
// Output: one table row and one machine-readable line per body count:
//   BENCH {"kind": "coupling_core", "bodies": ..., ...}
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <mpi.h>

#include "coupling_core.h"
#include "lbm_decomposition.h"
#include "lbm_solver.h"
#include "lbm_units.h"

using namespace lbm;
using lbm::coupling::Body;
using lbm::coupling::ParticleCoupling;
using lbm::coupling::Sphere;

namespace {

using Clock = std::chrono::steady_clock;

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::vector<int> parse_list(const char *s) {
  std::vector<int> out;
  std::string str(s);
  std::size_t pos = 0;
  while (pos < str.size()) {
    const std::size_t comma = str.find(',', pos);
    out.push_back(std::atoi(str.substr(pos, comma - pos).c_str()));
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return out;
}

struct Grain {  // body frame: sphere offsets from the centre of mass, radii
  std::vector<double> off;  // 3 per sphere
  std::vector<double> radius;
};

struct Scene {
  std::vector<Grain> grains;
  std::vector<Body> bodies;
  std::vector<double> angle;  // rotation angle about y so far
};

// Template files of a library folder: sphere offsets and radii in lattice units.
std::vector<Grain> read_templates(const std::string &dir, double dx) {
  std::vector<std::string> files;
  for (const auto &e : std::filesystem::directory_iterator(dir))
    if (e.path().extension() == ".multisphere") files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  std::vector<Grain> out;
  for (const std::string &f : files) {
    std::ifstream in(f);
    std::string line;
    Grain g;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream ls(line);
      double x, y, z, r;
      if (!(ls >> x >> y >> z >> r)) continue;
      g.off.insert(g.off.end(), {x / dx, y / dx, z / dx});
      g.radius.push_back(r / dx);
    }
    if (!g.radius.empty()) out.push_back(g);
  }
  return out;
}

Scene make_scene(int nbodies, double shrink, const int n[3], unsigned seed, const std::vector<Grain> &library) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  Scene s;
  for (int b = 0; b < nbodies; ++b) {
    Grain g;
    if (!library.empty()) {
      g = library[static_cast<std::size_t>(U(rng) * library.size()) % library.size()];
      for (double &r : g.radius) r -= shrink;
    }
    for (int k = 0; library.empty() && k < 20; ++k) {
      const double t = k / 19.0 - 0.5;
      g.off.push_back(7.2 * t);
      g.off.push_back(1.6 * std::sin(M_PI * t) + 0.4 * (U(rng) - 0.5));
      g.off.push_back(0.5 * (U(rng) - 0.5));
      g.radius.push_back(0.9 + 0.5 * U(rng) - shrink);
    }
    Body body;
    body.xcm[0] = 5.0 + (n[0] - 10) * U(rng);
    body.xcm[1] = 5.0 + (n[1] - 10) * U(rng);
    body.xcm[2] = 6.0 + (n[2] - 12) * U(rng);
    body.vcm[0] = 0.01 + 0.02 * U(rng);
    body.omega[1] = 0.002;
    s.grains.push_back(g);
    s.bodies.push_back(body);
    s.angle.push_back(2.0 * M_PI * U(rng));
  }
  return s;
}

// Spheres of the scene at its current state (global node index space).
void scene_spheres(const Scene &s, std::vector<Sphere> &spheres) {
  spheres.clear();
  for (std::size_t b = 0; b < s.bodies.size(); ++b) {
    const double c = std::cos(s.angle[b]), sn = std::sin(s.angle[b]);
    const Grain &g = s.grains[b];
    for (std::size_t k = 0; k < g.radius.size(); ++k) {
      const double ox = g.off[3 * k], oy = g.off[3 * k + 1], oz = g.off[3 * k + 2];
      Sphere sp;
      sp.centre[0] = s.bodies[b].xcm[0] + c * ox + sn * oz;  // rotation about y
      sp.centre[1] = s.bodies[b].xcm[1] + oy;
      sp.centre[2] = s.bodies[b].xcm[2] - sn * ox + c * oz;
      sp.radius = g.radius[k];
      sp.body = static_cast<int>(b);
      spheres.push_back(sp);
    }
  }
}

void advance_scene(Scene &s, double length_x) {
  for (std::size_t b = 0; b < s.bodies.size(); ++b) {
    Body &body = s.bodies[b];
    body.xcm[0] += body.vcm[0];
    if (body.xcm[0] >= length_x) body.xcm[0] -= length_x;  // periodic x
    s.angle[b] += body.omega[1];
  }
}

struct Result {
  double fluid, flag, refill, geometry, populations, links, solid, fallbacks, uncovered;
};

Result run(int nbodies, double shrink, int steps, const std::vector<Grain> &library) {
  // the shipped step (lbm::FluidSolver on MPI_COMM_SELF, the coupling as its
  // hook) in lattice units: dx = dt = rho = 1
  const int n[3] = {240, 22, 300}, grid[3] = {1, 1, 1};
  SolverParams sp;
  for (int d = 0; d < 3; ++d) {
    sp.box_lo[d] = 0.0;
    sp.box_hi[d] = n[d];
  }
  sp.units = UnitConverter(1.0, 1.0, 1.0);
  sp.collision.model = CollisionModel::kTRT;
  sp.collision.tau = 0.52;
  sp.body_acceleration_si[0] = 1e-6;
  sp.init_velocity_si[0] = 0.02;
  for (int f = 2; f < 6; ++f) sp.faces.face[f].type = FaceType::kNoSlip;
  sp.check_every = 0;
  const bool periodic[3] = {true, false, false};
  FluidSolver solver(decompose_uniform(n, grid, periodic, MPI_COMM_SELF), sp);

  Scene scene = make_scene(nbodies, shrink, n, 2023u, library);
  std::vector<Sphere> spheres;
  ParticleCoupling cpl;
  solver.add_hook(&cpl);
  std::vector<double> t_fluid, t_flag, t_refill, t_geom, t_pop;
  double links = 0, solid = 0, fallbacks = 0, uncovered = 0;
  const int warmup = 3;
  for (int step = 0; step < warmup + steps; ++step) {
    scene_spheres(scene, spheres);
    cpl.set_particles(spheres, scene.bodies);
    const lbm::coupling::CouplingTiming before = cpl.timing();
    const StepTiming fluid_before = solver.timing();
    solver.step();
    advance_scene(scene, n[0]);
    if (step < warmup) continue;
    const lbm::coupling::CouplingTiming &tm = cpl.timing();
    const StepTiming &ft = solver.timing();
    t_fluid.push_back((ft.walls - fluid_before.walls) + (ft.kernel - fluid_before.kernel));
    t_flag.push_back(tm.flag - before.flag);
    t_refill.push_back(tm.refill - before.refill);
    t_geom.push_back(tm.link_geometry - before.link_geometry);
    t_pop.push_back((tm.links - before.links) - (tm.link_geometry - before.link_geometry));
    links += static_cast<double>(cpl.stats().links) / steps;
    solid += static_cast<double>(cpl.stats().solid_nodes) / steps;
    fallbacks += static_cast<double>(cpl.stats().fallbacks) / steps;
    uncovered += static_cast<double>(cpl.stats().uncovered) / steps;
  }
  return {median(t_fluid), median(t_flag), median(t_refill), median(t_geom), median(t_pop),
          links,           solid,          fallbacks,        uncovered};
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  std::vector<int> bodies = {250, 500, 1000, 2000};
  double shrink = 0.7;
  int steps = 20;
  std::string templates;
  double dx = 5e-4;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--bodies" && a + 1 < argc) {
      bodies = parse_list(argv[++a]);
    } else if (arg == "--shrink" && a + 1 < argc) {
      shrink = std::atof(argv[++a]);
    } else if (arg == "--templates" && a + 1 < argc) {
      templates = argv[++a];
    } else if (arg == "--dx" && a + 1 < argc) {
      dx = std::atof(argv[++a]);
    } else if (arg == "--steps" && a + 1 < argc) {
      steps = std::max(1, std::atoi(argv[++a]));
    } else {
      std::fprintf(stderr, "usage: %s [--bodies 250,500,1000,2000] [--shrink 0.7] [--steps 20] [--templates DIR] [--dx 5e-4]\n",
                   argv[0]);
      MPI_Finalize();
      return arg == "--help" || arg == "-h" ? 0 : 1;
    }
  }
  const std::vector<Grain> library = templates.empty() ? std::vector<Grain>() : read_templates(templates, dx);
  if (!templates.empty() && library.empty()) {
    std::fprintf(stderr, "no *.multisphere templates in %s\n", templates.c_str());
    MPI_Finalize();
    return 1;
  }
  std::printf("coupling core, lattice 240 x 22 x 300, Sk = %.2f, grains: %s, %d timed LBM steps (medians, ms per "
              "step)\n",
              shrink, templates.empty() ? "synthetic chains" : templates.c_str(), steps);
  std::printf("%7s %9s %9s %8s | %7s | %6s %6s %6s %6s %8s | %9s %6s\n", "bodies", "links", "solid", "refilled",
              "fluid", "flag", "refill", "geom", "pops", "coupling", "ns/link", "cpl/fl");
  for (int nb : bodies) {
    const Result r = run(nb, shrink, steps, library);
    const double cpl = r.flag + r.refill + r.geometry + r.populations;
    std::printf("%7d %9.0f %9.0f %8.0f | %7.2f | %6.2f %6.2f %6.2f %6.2f %8.2f | %9.1f %5.0f%%\n", nb, r.links,
                r.solid, r.uncovered, 1e3 * r.fluid, 1e3 * r.flag, 1e3 * r.refill, 1e3 * r.geometry,
                1e3 * r.populations, 1e3 * cpl, r.links > 0 ? 1e9 * cpl / r.links : 0.0, 100.0 * cpl / r.fluid);
    std::printf("BENCH {\"kind\": \"coupling_core\", \"bodies\": %d, \"shrink\": %.3f, \"links\": %.0f, "
                "\"solid\": %.0f, \"fallbacks\": %.0f, \"fluid_ms\": %.4f, \"flag_ms\": %.4f, \"refill_ms\": %.4f, "
                "\"geometry_ms\": %.4f, \"populations_ms\": %.4f, \"coupling_over_fluid\": %.4f}\n",
                nb, shrink, r.links, r.solid, r.fallbacks, 1e3 * r.fluid, 1e3 * r.flag, 1e3 * r.refill,
                1e3 * r.geometry, 1e3 * r.populations, cpl / r.fluid);
    std::fflush(stdout);
  }
  MPI_Finalize();
  return 0;
}
