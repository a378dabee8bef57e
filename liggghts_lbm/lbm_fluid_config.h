// Keyword parsing, validation and unit derivation for `fix ID group lbm/fluid`.
// Deliberately LIGGGHTS-free (plain strings in, plain structs out) so that it
// can be unit-tested on its own (tests/cpp/test_fluid_config.cpp). Every
// problem is reported by throwing ConfigError with a complete, user-facing
// message; the fix turns it into error->all(FLERR, msg).
//
// All SI <-> lattice conversions go through lbm::UnitConverter (lbm_units.h).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "lbm_boundary.h"
#include "lbm_collision.h"
#include "lbm_units.h"
#include "lbm_vtk.h"

namespace lbm {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Physical limits enforced by the fix (documented in docs/fix_lbm_fluid.md).
constexpr double kTauMinNoLes = 0.5005;   // tau below this needs LES (Cs > 0)
constexpr double kDefaultMachLimit = 0.3;  // expected / observed Mach limit
constexpr double kCommensurateTol = 1e-6;  // relative mismatch dt_lbm vs every*dt_dem

// One box face as given in the input (SI units).
struct FaceConfig {
  bool given = false;                 // set by a `boundary` keyword
  FaceType type = FaceType::kNoSlip;
  double velocity_si[3] = {0, 0, 0};  // moving wall velocity [m/s]
  double slip_length_si = 0.0;        // navier slip length b [m]
};

enum class GravityMode { kNone, kFull, kComponents };

struct FluidConfig {
  // fluid and lattice
  double dx = 0.0;    // lattice spacing [m] (required)
  double nu = 0.0;    // kinematic viscosity [m^2/s] (required)
  double rho = 1000.0;  // density [kg/m^3]
  // time step: dt_lbm, or u_max + (ma | u_lattice), and/or every
  double dt_lbm = 0.0;        // [s], 0 = not given
  double u_max = 0.0;         // expected max speed [m/s], 0 = not given
  double u_lattice = 0.0;     // target lattice velocity for u_max (from ma or u_lattice)
  int every = 0;              // DEM steps per LBM step, 0 = derive
  // collision
  CollisionModel model = CollisionModel::kTRT;
  double magic = 3.0 / 16.0;
  double smagorinsky_cs = 0.0;
  double bulk_viscosity = 0.0;  // kinematic bulk viscosity [m^2/s]; 0 = the collision's own, (2/3) nu
  // body force
  bool acceleration_given = false;
  double acceleration[3] = {0, 0, 0};  // [m/s^2]
  GravityMode gravity_mode = GravityMode::kNone;
  std::string gravity_fix;             // ID of a fix gravity
  bool gravity_component[3] = {true, true, true};
  // boundaries, face order xlo xhi ylo yhi zlo zhi
  FaceConfig face[6];
  // initial state
  double init_velocity[3] = {0, 0, 0};  // [m/s]
  // output and checks
  int vtk_every = 0;
  std::string vtk_prefix;
  bool vtk_double = false;  // Float64 arrays instead of Float32
  VtkCompression vtk_compression = VtkOptions().compression;
  int profile_every = 0;
  std::string profile_file;
  int profile_axis = 1;
  int check_every = 100;
  double mach_limit = kDefaultMachLimit;
  // population storage, and the kernel's arithmetic (float or double); docs/fix_lbm_fluid.md
  Precision precision = Precision::kDouble;
};

// Parses the keyword/value list after `fix ID group lbm/fluid`. Throws
// ConfigError naming the keyword and the allowed values on any problem.
FluidConfig parse_fluid_config(const std::vector<std::string> &args);

// Everything derived from the config and the DEM timestep.
struct DerivedParameters {
  UnitConverter units;
  int every = 1;           // DEM steps per LBM step
  double dt_lbm = 0.0;     // [s]
  double tau = 0.0;        // molecular relaxation time
  double nu_lattice = 0.0;
  double expected_mach = -1.0;  // from u_max, -1 if u_max not given
  CollisionParams collision;    // force left zero (set from the body force)
};

// Derives dt_lbm / every / tau and checks tau and the expected Mach number.
// dem_dt: LIGGGHTS update->dt [s].
DerivedParameters derive_parameters(const FluidConfig &config, double dem_dt);

// Number of nodes along each dimension; throws if the box length is not a
// whole number of dx (relative tolerance 1e-6), naming the dimension.
void lattice_extent(const double box_lo[3], const double box_hi[3], double dx, int global_nodes[3]);

// Box-face boundaries in lattice units, completing faces not given by the
// LIGGGHTS periodicity (periodic dims -> periodic, others -> noslip). Throws
// if a given face contradicts the LIGGGHTS periodicity.
BoxBoundaries resolve_boundaries(const FluidConfig &config, const bool periodic[3], const UnitConverter &units);

// SI body acceleration the fluid receives, given the gravity vector g [m/s^2]
// of the referenced fix gravity (ignored unless gravity_from is used).
void body_acceleration(const FluidConfig &config, const double gravity_si[3], double accel_si[3]);

// Human-readable summary of the derived parameters (printed at setup).
std::string describe(const FluidConfig &config, const DerivedParameters &derived, const BoxBoundaries &faces,
                     const int global_nodes[3]);

const char *face_name(int face);

}  // namespace lbm
