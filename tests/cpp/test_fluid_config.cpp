// Unit tests of the LIGGGHTS-free part of fix lbm/fluid: keyword parsing,
// validation messages, unit derivation (lbm_fluid_config.h).
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "lbm_fluid_config.h"

using namespace lbm;

namespace {

std::vector<std::string> split(const std::string &s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  for (std::string w; in >> w;) out.push_back(w);
  return out;
}

FluidConfig parse(const std::string &s) { return parse_fluid_config(split(s)); }

// The message of the ConfigError thrown by f, or "" if none.
template <typename F>
std::string error_of(F f) {
  try {
    f();
  } catch (const ConfigError &e) {
    return e.what();
  }
  return "";
}

std::string parse_error(const std::string &s) {
  return error_of([&] { parse(s); });
}

bool contains(const std::string &text, const std::string &part) { return text.find(part) != std::string::npos; }

}  // namespace

TEST(FluidConfig, Defaults) {
  const FluidConfig c = parse("dx 0.0005 nu 1e-6");
  EXPECT_DOUBLE_EQ(c.dx, 5e-4);
  EXPECT_DOUBLE_EQ(c.nu, 1e-6);
  EXPECT_DOUBLE_EQ(c.rho, 1000.0);
  EXPECT_EQ(c.model, CollisionModel::kTRT);
  EXPECT_DOUBLE_EQ(c.magic, 3.0 / 16.0);
  EXPECT_DOUBLE_EQ(c.smagorinsky_cs, 0.0);
  EXPECT_EQ(c.gravity_mode, GravityMode::kNone);
  EXPECT_EQ(c.check_every, 100);
  EXPECT_DOUBLE_EQ(c.mach_limit, 0.3);
  for (const FaceConfig &f : c.face) EXPECT_FALSE(f.given);
}

TEST(FluidConfig, AllKeywords) {
  const FluidConfig c = parse(
      "dx 0.001 nu 2e-6 rho 1200 u_max 0.5 ma 0.1 collision bgk Cs 0.12 gravity_from grav downslope x "
      "boundary x periodic boundary ylo navier 0.0002 boundary yhi moving 0.1 0 0.2 boundary zhi freeslip "
      "init_velocity 0.01 0 0 vtk 50 out/fl double profile 10 p.txt z check_every 7 mach_limit 0.2");
  EXPECT_DOUBLE_EQ(c.rho, 1200);
  EXPECT_DOUBLE_EQ(c.u_max, 0.5);
  EXPECT_NEAR(c.u_lattice, 0.1 / std::sqrt(3.0), 1e-15);
  EXPECT_EQ(c.model, CollisionModel::kBGK);
  EXPECT_DOUBLE_EQ(c.smagorinsky_cs, 0.12);
  EXPECT_EQ(c.gravity_mode, GravityMode::kComponents);
  EXPECT_EQ(c.gravity_fix, "grav");
  EXPECT_TRUE(c.gravity_component[0]);
  EXPECT_FALSE(c.gravity_component[1]);
  EXPECT_FALSE(c.gravity_component[2]);
  EXPECT_EQ(c.face[0].type, FaceType::kPeriodic);
  EXPECT_EQ(c.face[1].type, FaceType::kPeriodic);
  EXPECT_EQ(c.face[2].type, FaceType::kNavierSlip);
  EXPECT_DOUBLE_EQ(c.face[2].slip_length_si, 2e-4);
  EXPECT_EQ(c.face[3].type, FaceType::kMoving);
  EXPECT_DOUBLE_EQ(c.face[3].velocity_si[2], 0.2);
  EXPECT_FALSE(c.face[4].given);
  EXPECT_EQ(c.face[5].type, FaceType::kFreeSlip);
  EXPECT_EQ(c.vtk_every, 50);
  EXPECT_EQ(c.vtk_prefix, "out/fl");
  EXPECT_TRUE(c.vtk_double);
  EXPECT_EQ(c.profile_every, 10);
  EXPECT_EQ(c.profile_axis, 2);
  EXPECT_EQ(c.check_every, 7);
  EXPECT_DOUBLE_EQ(c.mach_limit, 0.2);
}

TEST(FluidConfig, GravityModes) {
  EXPECT_EQ(parse("dx 1 nu 1 gravity_from g").gravity_mode, GravityMode::kFull);
  EXPECT_EQ(parse("dx 1 nu 1 gravity_from g full").gravity_mode, GravityMode::kFull);
  const FluidConfig c = parse("dx 1 nu 1 gravity_from g downslope x y every 2");
  EXPECT_TRUE(c.gravity_component[0] && c.gravity_component[1] && !c.gravity_component[2]);
  EXPECT_EQ(c.every, 2);
  const double g[3] = {0.1, 0.2, -9.8};
  double a[3];
  body_acceleration(c, g, a);
  EXPECT_DOUBLE_EQ(a[0], 0.1);
  EXPECT_DOUBLE_EQ(a[1], 0.2);
  EXPECT_DOUBLE_EQ(a[2], 0.0);
  body_acceleration(parse("dx 1 nu 1 gravity_from g full"), g, a);
  EXPECT_DOUBLE_EQ(a[2], -9.8);
  body_acceleration(parse("dx 1 nu 1 acceleration 1 2 3"), g, a);
  EXPECT_DOUBLE_EQ(a[0], 1);
  EXPECT_DOUBLE_EQ(a[2], 3);
}

TEST(FluidConfig, ParseErrorsNameKeywordAndRange) {
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 foo 3"), "unknown keyword 'foo' (allowed: dx, nu,"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu -2"), "keyword 'nu' expects a number > 0 [m^2/s], got -2"));
  EXPECT_TRUE(contains(parse_error("dx abc nu 1"), "keyword 'dx' expects a number > 0 [m], got 'abc'"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 every 0"), "keyword 'every' expects an integer >= 1, got 0"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 every 2.5"), "keyword 'every' expects an integer >= 1, got '2.5'"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 collision lbgk"), "keyword 'collision' expects trt or bgk"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 Cs -0.1"), "keyword 'Cs' expects a Smagorinsky constant in [0, 1]"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 acceleration 1 2"), "keyword 'acceleration' expects a number"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 boundary top noslip"), "keyword 'boundary' expects a face"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 boundary xlo sticky"), "keyword 'boundary xlo' expects a boundary type"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 boundary y navier -1"), "expects a slip length b >= 0 [m], got -1"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 u_max 1 ma 0.4"), "expects a Mach number in (0, 0.3], got 0.4"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 u_max 1 u_lattice 0.6"), "lattice velocity in (0, 0.5)"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 u_max 1 ma 0.1 every 2"), "excludes 'dt_lbm' and 'every'"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 gravity_from g downslope"), "expects one or more components"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 acceleration 0 0 1 gravity_from g"), "exclude each other"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 profile 10 f w"), "keyword 'profile' expects an axis x, y or z"));
  EXPECT_TRUE(contains(parse_error("nu 1"), "keyword 'dx' (lattice spacing [m]) is required"));
  EXPECT_TRUE(contains(parse_error("dx 1"), "keyword 'nu' (kinematic viscosity [m^2/s]) is required"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 collision bgk magic 0.25"), "'magic' only applies to 'collision trt'"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 vtk 10"), "keyword 'vtk' expects a file prefix"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 bulk_viscosity 0"), "keyword 'bulk_viscosity' expects a number > 0 [m^2/s]"));
  EXPECT_TRUE(contains(parse_error("dx 1 nu 1 precision half"), "keyword 'precision' expects single or double, got 'half'"));
}

TEST(FluidConfig, PrecisionKeyword) {
  EXPECT_EQ(parse("dx 1 nu 1").precision, Precision::kDouble);  // the default
  EXPECT_EQ(parse("dx 1 nu 1 precision single").precision, Precision::kSingle);
  EXPECT_EQ(parse("dx 1 nu 1 precision double").precision, Precision::kDouble);
}

TEST(FluidConfig, BulkViscosityGivesBulkTau) {
  // dx 0.5 mm, dt_lbm 3.6e-5 s: nu_b = dx^2 / (9 dt) is (2/9)(bulk_tau - 1/2) = 1/9 in lattice units -> bulk_tau = 1
  const double nu_b = 0.0005 * 0.0005 / (9.0 * 3.6e-5);
  const FluidConfig c = parse("dx 0.0005 nu 1e-6 Cs 0.17 dt_lbm 3.6e-5 bulk_viscosity " + std::to_string(nu_b));
  const DerivedParameters d = derive_parameters(c, 1.8e-5);
  EXPECT_NEAR(d.collision.bulk_tau, 1.0, 1e-3);  // std::to_string keeps 6 decimals of nu_b
  EXPECT_DOUBLE_EQ(derive_parameters(parse("dx 0.0005 nu 1e-6 Cs 0.17 dt_lbm 3.6e-5"), 1.8e-5).collision.bulk_tau, 0.0);
}

TEST(FluidConfig, DeriveFromDtLbm) {
  const FluidConfig c = parse("dx 0.0005 nu 1e-6 dt_lbm 0.025 u_max 2e-4");
  const DerivedParameters d = derive_parameters(c, 0.0125);
  EXPECT_EQ(d.every, 2);
  EXPECT_DOUBLE_EQ(d.dt_lbm, 0.025);
  EXPECT_NEAR(d.nu_lattice, 0.1, 1e-14);
  EXPECT_NEAR(d.tau, 0.8, 1e-14);
  EXPECT_NEAR(d.expected_mach, 2e-4 * 0.025 / 0.0005 * std::sqrt(3.0), 1e-14);
  EXPECT_NEAR(d.units.velocity_to_lattice(1.0), 50.0, 1e-12);
  EXPECT_EQ(d.collision.model, CollisionModel::kTRT);
  EXPECT_NEAR(d.collision.tau, 0.8, 1e-14);
}

TEST(FluidConfig, DeriveFromEveryAndFromUmax) {
  DerivedParameters d = derive_parameters(parse("dx 0.0005 nu 1e-6 every 4"), 0.00625);
  EXPECT_EQ(d.every, 4);
  EXPECT_DOUBLE_EQ(d.dt_lbm, 0.025);
  // u_max 2e-4 m/s at Mach 0.02: dt target 0.02/sqrt(3) * dx / u = 0.028868 s -> 4 DEM steps of 0.00625 s
  d = derive_parameters(parse("dx 0.0005 nu 1e-6 u_max 2e-4 ma 0.02"), 0.00625);
  EXPECT_EQ(d.every, 4);
  EXPECT_DOUBLE_EQ(d.dt_lbm, 0.025);
  EXPECT_LE(d.expected_mach, 0.02 + 1e-12);
  d = derive_parameters(parse("dx 0.0005 nu 1e-6 u_max 2e-4 u_lattice 0.01"), 0.001);
  EXPECT_EQ(d.every, 25);  // exactly 0.025 s
}

TEST(FluidConfig, DeriveErrors) {
  auto derive_error = [](const std::string &s, double dt) {
    return error_of([&] { derive_parameters(parse(s), dt); });
  };
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 dt_lbm 0.03", 0.025),
                       "dt_lbm = 0.03 s is not a whole multiple of the DEM timestep 0.025 s (ratio 1.2)"));
  // within the 1e-6 relative tolerance: accepted
  EXPECT_EQ(derive_parameters(parse("dx 0.0005 nu 1e-6 dt_lbm 0.0500000001"), 0.025).every, 2);
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 dt_lbm 0.05001", 0.025), "not a whole multiple"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 dt_lbm 0.05 every 3", 0.025),
                       "dt_lbm = 0.05 s does not equal every 3 x DEM timestep 0.025 s = 0.075 s"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-9 every 1", 0.025), "tau = 0.5003 is too close to 0.5"));
  // LES allows tau close to 0.5
  EXPECT_NO_THROW(derive_parameters(parse("dx 0.0005 nu 1e-9 every 1 Cs 0.1"), 0.025));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 dt_lbm 0.025 u_max 0.004", 0.025),
                       "expected Mach number 0.3464101615"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6", 0.025), "the LBM time step is undetermined"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 u_max 10 ma 0.1", 0.025), "smaller than the DEM timestep"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 every 1 init_velocity 0.004 0 0", 0.025),
                       "init_velocity gives Mach number 0.3464101615"));
  EXPECT_TRUE(contains(derive_error("dx 0.0005 nu 1e-6 every 1", 0.0), "the DEM timestep must be > 0"));
}

TEST(FluidConfig, LatticeExtent) {
  const double lo[3] = {0, -0.005, 1.0};
  const double hi[3] = {0.12, 0.0055, 1.15};
  int n[3];
  lattice_extent(lo, hi, 0.0005, n);
  EXPECT_EQ(n[0], 240);
  EXPECT_EQ(n[1], 21);  // the paper's W = 10.5 mm flume: 21 nodes between the walls
  EXPECT_EQ(n[2], 300);
  const double bad_hi[3] = {0.12, 0.0055, 1.1502};
  const std::string e = error_of([&] { lattice_extent(lo, bad_hi, 0.0005, n); });
  EXPECT_TRUE(contains(e, "box length in z (0.1502 m, from 1 to 1.1502) is not a whole number of dx = 0.0005 m"));
}

TEST(FluidConfig, ResolveBoundaries) {
  const UnitConverter u(0.0005, 0.025, 1000);
  const bool periodic[3] = {true, false, false};
  BoxBoundaries b = resolve_boundaries(parse("dx 1 nu 1 boundary zhi freeslip boundary ylo moving 0.001 0 0"),
                                       periodic, u);
  EXPECT_EQ(b.face[0].type, FaceType::kPeriodic);
  EXPECT_EQ(b.face[1].type, FaceType::kPeriodic);
  EXPECT_EQ(b.face[2].type, FaceType::kMoving);
  EXPECT_NEAR(b.face[2].wall_velocity[0], 0.05, 1e-15);  // 0.001 m/s * dt/dx
  EXPECT_EQ(b.face[3].type, FaceType::kNoSlip);  // default for a non-periodic face
  EXPECT_EQ(b.face[4].type, FaceType::kNoSlip);
  EXPECT_EQ(b.face[5].type, FaceType::kFreeSlip);
  b = resolve_boundaries(parse("dx 1 nu 1 boundary y navier 0.001"), periodic, u);
  EXPECT_NEAR(b.face[2].slip_length, 2.0, 1e-14);
  EXPECT_NEAR(b.face[3].slip_length, 2.0, 1e-14);
  auto err = [&](const std::string &s) {
    return error_of([&] { resolve_boundaries(parse(s), periodic, u); });
  };
  EXPECT_TRUE(contains(err("dx 1 nu 1 boundary x noslip"), "boundary xlo is a wall, but the LIGGGHTS box is periodic in x"));
  EXPECT_TRUE(contains(err("dx 1 nu 1 boundary zlo periodic"),
                       "boundary zlo is periodic, but the LIGGGHTS box is not periodic in z"));
  EXPECT_TRUE(contains(err("dx 1 nu 1 boundary ylo moving 0 0.001 0"), "the wall velocity must be tangential"));
  EXPECT_TRUE(contains(err("dx 1 nu 1 boundary ylo moving 0.004 0 0"), "the wall speed is Mach 0.3464"));
}

TEST(FluidConfig, DescribePrintsDerivedValues) {
  const FluidConfig c = parse("dx 0.0005 nu 1e-6 dt_lbm 0.025 u_max 2e-4");
  const DerivedParameters d = derive_parameters(c, 0.025);
  const bool periodic[3] = {true, false, true};
  const BoxBoundaries b = resolve_boundaries(c, periodic, d.units);
  const int n[3] = {2, 20, 2};
  const std::string s = describe(c, d, b, n);
  EXPECT_TRUE(contains(s, "lattice 2 x 20 x 2 nodes"));
  EXPECT_TRUE(contains(s, "tau = 0.8"));
  EXPECT_TRUE(contains(s, "lattice viscosity = 0.1"));
  EXPECT_TRUE(contains(s, "expected Mach = 0.01732"));
  EXPECT_TRUE(contains(s, "ylo=noslip"));
}
