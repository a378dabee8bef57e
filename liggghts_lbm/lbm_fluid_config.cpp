#include "lbm_fluid_config.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <initializer_list>
#include <limits>
#include <sstream>

namespace lbm {

namespace {

const char *const kFaceNames[6] = {"xlo", "xhi", "ylo", "yhi", "zlo", "zhi"};
const char *const kAllowedKeywords =
    "dx, nu, rho, dt_lbm, u_max, every, collision, magic, Cs, bulk_viscosity, acceleration, gravity_from, boundary, "
    "init_velocity, vtk, vtk_compression, profile, check_every, mach_limit, precision";

[[noreturn]] void fail(const std::string &msg) { throw ConfigError("Fix lbm/fluid: " + msg); }

std::string fmt(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

// Cursor over the argument list.
class Args {
 public:
  explicit Args(const std::vector<std::string> &a) : a_(a) {}
  bool done() const { return i_ >= a_.size(); }
  const std::string &next() { return a_[i_++]; }
  bool peek_is(const std::string &s) const { return i_ < a_.size() && a_[i_] == s; }
  const std::string *peek() const { return i_ < a_.size() ? &a_[i_] : nullptr; }
  // Next token as value of keyword `kw`; `what` describes the expected value.
  const std::string &value(const std::string &kw, const std::string &what) {
    if (done()) fail("keyword '" + kw + "' expects " + what + ", but the argument list ended");
    return next();
  }

 private:
  const std::vector<std::string> &a_;
  std::size_t i_ = 0;
};

// The index of the next token among `names` (keyword `kw`); anything else is
// an error listing them ("a, b or c").
int one_of(Args &a, const std::string &kw, std::initializer_list<const char *> names) {
  std::string list;
  std::size_t k = 0;
  for (const char *n : names) {
    if (k > 0) list += k + 1 == names.size() ? " or " : ", ";
    list += n;
    ++k;
  }
  const std::string &m = a.value(kw, list);
  int i = 0;
  for (const char *n : names) {
    if (m == n) return i;
    ++i;
  }
  fail("keyword '" + kw + "' expects " + list + ", got '" + m + "'");
}

double to_double(const std::string &kw, const std::string &tok, const std::string &what) {
  const char *s = tok.c_str();
  char *end = nullptr;
  errno = 0;
  const double v = std::strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE || !std::isfinite(v))
    fail("keyword '" + kw + "' expects " + what + ", got '" + tok + "'");
  return v;
}

int to_int(const std::string &kw, const std::string &tok, const std::string &what) {
  const char *s = tok.c_str();
  char *end = nullptr;
  errno = 0;
  const long v = std::strtol(s, &end, 10);
  if (end == s || *end != '\0' || errno == ERANGE || v > std::numeric_limits<int>::max() ||
      v < std::numeric_limits<int>::min())
    fail("keyword '" + kw + "' expects " + what + ", got '" + tok + "'");
  return static_cast<int>(v);
}

double positive(Args &a, const std::string &kw, const std::string &unit) {
  const std::string what = "a number > 0" + (unit.empty() ? std::string() : " [" + unit + "]");
  const double v = to_double(kw, a.value(kw, what), what);
  if (!(v > 0.0)) fail("keyword '" + kw + "' expects " + what + ", got " + fmt(v));
  return v;
}

double any_number(Args &a, const std::string &kw, const std::string &unit) {
  const std::string what = "a number" + (unit.empty() ? std::string() : " [" + unit + "]");
  return to_double(kw, a.value(kw, what), what);
}

int positive_int(Args &a, const std::string &kw) {
  const std::string what = "an integer >= 1";
  const int v = to_int(kw, a.value(kw, what), what);
  if (v < 1) fail("keyword '" + kw + "' expects " + what + ", got " + std::to_string(v));
  return v;
}

void vector3(Args &a, const std::string &kw, const std::string &unit, double out[3]) {
  for (int d = 0; d < 3; ++d) out[d] = any_number(a, kw, unit);
}

void parse_boundary(Args &a, FluidConfig &c) {
  const std::string kw = "boundary";
  const std::string face_what = "a face (xlo, xhi, ylo, yhi, zlo, zhi) or a dimension (x, y, z)";
  const std::string &face = a.value(kw, face_what);
  int faces[2];
  int nfaces = 0;
  for (int f = 0; f < 6; ++f)
    if (face == kFaceNames[f]) faces[nfaces++] = f;
  if (nfaces == 0) {
    if (face == "x" || face == "y" || face == "z") {
      const int d = face[0] - 'x';
      faces[0] = 2 * d;
      faces[1] = 2 * d + 1;
      nfaces = 2;
    } else {
      fail("keyword 'boundary' expects " + face_what + ", got '" + face + "'");
    }
  }
  const std::string type_what = "a boundary type (periodic, noslip, freeslip, navier b, moving ux uy uz)";
  const std::string &type = a.value(kw + " " + face, type_what);
  FaceConfig fc;
  fc.given = true;
  if (type == "periodic") {
    fc.type = FaceType::kPeriodic;
  } else if (type == "noslip") {
    fc.type = FaceType::kNoSlip;
  } else if (type == "freeslip") {
    fc.type = FaceType::kFreeSlip;
  } else if (type == "navier") {
    fc.type = FaceType::kNavierSlip;
    const std::string what = "a slip length b >= 0 [m]";
    const std::string kwn = "boundary " + face + " navier";
    fc.slip_length_si = to_double(kwn, a.value(kwn, what), what);
    if (fc.slip_length_si < 0.0) fail("keyword '" + kwn + "' expects " + what + ", got " + fmt(fc.slip_length_si));
  } else if (type == "moving") {
    vector3(a, "boundary " + face + " moving", "m/s", fc.velocity_si);
  } else {
    fail("keyword 'boundary " + face + "' expects " + type_what + ", got '" + type + "'");
  }
  if (type == "moving") fc.type = FaceType::kMoving;
  if (fc.type == FaceType::kPeriodic && nfaces == 1) {
    // periodic faces come in pairs: apply to both faces of the dimension
    const int d = faces[0] / 2;
    faces[0] = 2 * d;
    faces[1] = 2 * d + 1;
    nfaces = 2;
  }
  for (int k = 0; k < nfaces; ++k) c.face[faces[k]] = fc;
}

void parse_gravity(Args &a, FluidConfig &c) {
  c.gravity_fix = a.value("gravity_from", "the ID of a fix gravity");
  c.gravity_mode = GravityMode::kFull;
  if (a.peek_is("full")) {
    a.next();
  } else if (a.peek_is("downslope")) {
    a.next();
    c.gravity_mode = GravityMode::kComponents;
    for (int d = 0; d < 3; ++d) c.gravity_component[d] = false;
    int n = 0;
    while (const std::string *t = a.peek()) {
      if (*t != "x" && *t != "y" && *t != "z") break;
      c.gravity_component[(*t)[0] - 'x'] = true;
      a.next();
      ++n;
    }
    if (n == 0) {
      const std::string *t = a.peek();
      fail("keyword 'gravity_from " + c.gravity_fix + " downslope' expects one or more components (x, y, z), got " +
           (t ? "'" + *t + "'" : std::string("the end of the argument list")));
    }
  }
}

}  // namespace

const char *face_name(int face) { return (face >= 0 && face < 6) ? kFaceNames[face] : "?"; }

FluidConfig parse_fluid_config(const std::vector<std::string> &args) {
  FluidConfig c;
  Args a(args);
  bool have_dx = false, have_nu = false;
  while (!a.done()) {
    const std::string kw = a.next();
    if (kw == "dx") {
      c.dx = positive(a, kw, "m");
      have_dx = true;
    } else if (kw == "nu") {
      c.nu = positive(a, kw, "m^2/s");
      have_nu = true;
    } else if (kw == "rho") {
      c.rho = positive(a, kw, "kg/m^3");
    } else if (kw == "dt_lbm") {
      c.dt_lbm = positive(a, kw, "s");
    } else if (kw == "u_max") {
      c.u_max = positive(a, kw, "m/s");
      // optional: the target lattice velocity that fixes dt_lbm
      if (a.peek_is("ma")) {
        a.next();
        const double m = positive(a, "u_max ma", "");
        if (m > kDefaultMachLimit) fail("keyword 'u_max ma' expects a Mach number in (0, 0.3], got " + fmt(m));
        c.u_lattice = m * std::sqrt(kCs2);
      } else if (a.peek_is("u_lattice")) {
        a.next();
        const double u = positive(a, "u_max u_lattice", "");
        if (u >= 0.5) fail("keyword 'u_max u_lattice' expects a lattice velocity in (0, 0.5), got " + fmt(u));
        c.u_lattice = u;
      }
    } else if (kw == "every") {
      c.every = positive_int(a, kw);
    } else if (kw == "collision") {
      c.model = one_of(a, kw, {"trt", "bgk"}) == 0 ? CollisionModel::kTRT : CollisionModel::kBGK;
    } else if (kw == "magic") {
      c.magic = positive(a, kw, "");
    } else if (kw == "Cs") {
      const std::string what = "a Smagorinsky constant >= 0 (0 = LES off)";
      c.smagorinsky_cs = to_double(kw, a.value(kw, what), what);
      if (c.smagorinsky_cs < 0.0 || c.smagorinsky_cs > 1.0)
        fail("keyword 'Cs' expects a Smagorinsky constant in [0, 1] (0 = LES off), got " + fmt(c.smagorinsky_cs));
    } else if (kw == "bulk_viscosity") {
      c.bulk_viscosity = positive(a, kw, "m^2/s");
    } else if (kw == "acceleration") {
      vector3(a, kw, "m/s^2", c.acceleration);
      c.acceleration_given = true;
    } else if (kw == "gravity_from") {
      parse_gravity(a, c);
    } else if (kw == "boundary") {
      parse_boundary(a, c);
    } else if (kw == "init_velocity") {
      vector3(a, kw, "m/s", c.init_velocity);
    } else if (kw == "vtk") {
      c.vtk_every = positive_int(a, kw);
      c.vtk_prefix = a.value("vtk", "a file prefix after the interval");
      if (a.peek_is("float") || a.peek_is("double")) c.vtk_double = a.next() == "double";
    } else if (kw == "profile") {
      c.profile_every = positive_int(a, kw);
      c.profile_file = a.value("profile", "a file name after the interval");
      const std::string &ax = a.value("profile", "an axis (x, y or z) after the file name");
      if (ax != "x" && ax != "y" && ax != "z") fail("keyword 'profile' expects an axis x, y or z, got '" + ax + "'");
      c.profile_axis = ax[0] - 'x';
    } else if (kw == "check_every") {
      c.check_every = positive_int(a, kw);
    } else if (kw == "mach_limit") {
      c.mach_limit = positive(a, kw, "");
      if (c.mach_limit > 1.0) fail("keyword 'mach_limit' expects a number in (0, 1], got " + fmt(c.mach_limit));
    } else if (kw == "precision") {
      c.precision = one_of(a, kw, {"single", "double"}) == 0 ? Precision::kSingle : Precision::kDouble;
    } else if (kw == "vtk_compression") {
      const VtkCompression kinds[] = {VtkCompression::kNone, VtkCompression::kLZ4, VtkCompression::kZLib};
      c.vtk_compression = kinds[one_of(a, kw, {"none", "lz4", "zlib"})];
    } else {
      fail("unknown keyword '" + kw + "' (allowed: " + kAllowedKeywords + ")");
    }
  }
  if (!have_dx) fail("keyword 'dx' (lattice spacing [m]) is required");
  if (!have_nu) fail("keyword 'nu' (kinematic viscosity [m^2/s]) is required");
  if (c.acceleration_given && c.gravity_mode != GravityMode::kNone)
    fail("keywords 'acceleration' and 'gravity_from' exclude each other");
  if (c.u_lattice > 0.0 && (c.dt_lbm > 0.0 || c.every > 0))
    fail("'u_max ... ma|u_lattice' sets dt_lbm; it excludes 'dt_lbm' and 'every' (give u_max alone to only check "
         "the expected Mach number)");
  if (c.model == CollisionModel::kBGK && c.magic != 3.0 / 16.0) {
    // magic has no meaning for BGK; accept silently only the default
    fail("keyword 'magic' only applies to 'collision trt'");
  }
  return c;
}

DerivedParameters derive_parameters(const FluidConfig &c, double dem_dt) {
  if (!(dem_dt > 0.0)) fail("the DEM timestep must be > 0, got " + fmt(dem_dt));
  DerivedParameters d;
  double dt = 0.0;
  int every = 0;
  if (c.dt_lbm > 0.0) {
    dt = c.dt_lbm;
    const double ratio = dt / dem_dt;
    const double n = std::round(ratio);
    if (n < 1.0 || std::fabs(ratio - n) > kCommensurateTol * ratio)
      fail("dt_lbm = " + fmt(dt) + " s is not a whole multiple of the DEM timestep " + fmt(dem_dt) +
           " s (ratio " + fmt(ratio) + "); choose dt_lbm = N * DEM timestep or give 'every N'");
    every = static_cast<int>(n);
    dt = every * dem_dt;  // the time the DEM advances per LBM step
    if (c.every > 0 && c.every != every)
      fail("dt_lbm = " + fmt(dt) + " s does not equal every " + std::to_string(c.every) + " x DEM timestep " +
           fmt(dem_dt) + " s = " + fmt(c.every * dem_dt) + " s");
  } else if (c.every > 0) {
    every = c.every;
    dt = every * dem_dt;
  } else if (c.u_max > 0.0 && c.u_lattice > 0.0) {
    // largest multiple of the DEM timestep that keeps u_max at or below u_lattice
    const double dt_target = c.u_lattice * c.dx / c.u_max;
    every = static_cast<int>(std::floor(dt_target / dem_dt * (1.0 + 1e-12)));
    if (every < 1)
      fail("u_max " + fmt(c.u_max) + " m/s with lattice velocity " + fmt(c.u_lattice) + " needs dt_lbm = " +
           fmt(dt_target) + " s, smaller than the DEM timestep " + fmt(dem_dt) +
           " s; reduce the DEM timestep or use a larger dx");
    dt = every * dem_dt;
  } else {
    fail("the LBM time step is undetermined: give 'dt_lbm', 'every' or 'u_max U ma M'");
  }
  d.every = every;
  d.dt_lbm = dt;
  d.units = UnitConverter(c.dx, dt, c.rho);
  d.nu_lattice = d.units.viscosity_to_lattice(c.nu);
  d.tau = 0.5 + d.nu_lattice / kCs2;
  if (c.u_max > 0.0) d.expected_mach = d.units.velocity_to_lattice(c.u_max) / std::sqrt(kCs2);

  if (c.smagorinsky_cs == 0.0 && d.tau < kTauMinNoLes)
    fail("tau = " + fmt(d.tau) + " is too close to 0.5 (minimum " + fmt(kTauMinNoLes) +
         " without LES; nu_lattice = " + fmt(d.nu_lattice) + ", dt_lbm = " + fmt(dt) + " s, dx = " + fmt(c.dx) +
         " m): increase dt_lbm or nu, decrease dx, or enable LES with Cs > 0");
  if (!(d.tau > 0.5)) fail("tau = " + fmt(d.tau) + " must be > 0.5");
  if (d.expected_mach > c.mach_limit)
    fail("expected Mach number " + fmt(d.expected_mach) + " (u_max " + fmt(c.u_max) + " m/s, dt_lbm " + fmt(dt) +
         " s, dx " + fmt(c.dx) + " m) exceeds the limit " + fmt(c.mach_limit) + "; reduce dt_lbm");
  const double init_mach = d.units.velocity_to_lattice(std::sqrt(c.init_velocity[0] * c.init_velocity[0] +
                                                                  c.init_velocity[1] * c.init_velocity[1] +
                                                                  c.init_velocity[2] * c.init_velocity[2])) /
                           std::sqrt(kCs2);
  if (init_mach > c.mach_limit)
    fail("init_velocity gives Mach number " + fmt(init_mach) + ", above the limit " + fmt(c.mach_limit));

  d.collision.model = c.model;
  d.collision.tau = d.tau;
  d.collision.magic = c.magic;
  d.collision.smagorinsky_cs = c.smagorinsky_cs;
  if (c.bulk_viscosity > 0.0) {
    // Dellar (2001): the trace of the momentum flux relaxes with 1/bulk_tau
    d.collision.bulk_tau = bulk_tau_from_viscosity(d.units.viscosity_to_lattice(c.bulk_viscosity));
  }
  return d;
}

void lattice_extent(const double box_lo[3], const double box_hi[3], double dx, int global_nodes[3]) {
  for (int d = 0; d < 3; ++d) {
    const double len = box_hi[d] - box_lo[d];
    const double n = len / dx;
    const double r = std::round(n);
    if (r < 1.0 || std::fabs(n - r) > 1e-6 * std::max(1.0, r)) {
      const char name[2] = {static_cast<char>('x' + d), '\0'};
      fail(std::string("box length in ") + name + " (" + fmt(len) + " m, from " + fmt(box_lo[d]) + " to " +
           fmt(box_hi[d]) + ") is not a whole number of dx = " + fmt(dx) + " m (ratio " + fmt(n) + ")");
    }
    global_nodes[d] = static_cast<int>(r);
  }
}

BoxBoundaries resolve_boundaries(const FluidConfig &c, const bool periodic[3], const UnitConverter &u) {
  BoxBoundaries b;
  for (int f = 0; f < 6; ++f) {
    const int d = f / 2;
    const FaceConfig &fc = c.face[f];
    FaceBoundary &out = b.face[f];
    if (!fc.given) {
      out.type = periodic[d] ? FaceType::kPeriodic : FaceType::kNoSlip;
      continue;
    }
    if (periodic[d] && fc.type != FaceType::kPeriodic)
      fail(std::string("boundary ") + kFaceNames[f] + " is a wall, but the LIGGGHTS box is periodic in " +
           static_cast<char>('x' + d) + " (boundary command); use 'boundary " + static_cast<char>('x' + d) +
           " periodic' or make the LIGGGHTS box non-periodic there");
    if (!periodic[d] && fc.type == FaceType::kPeriodic)
      fail(std::string("boundary ") + kFaceNames[f] + " is periodic, but the LIGGGHTS box is not periodic in " +
           static_cast<char>('x' + d) + "; use 'boundary p ...' in LIGGGHTS or give a wall type");
    out.type = fc.type;
    for (int k = 0; k < 3; ++k) out.wall_velocity[k] = u.velocity_to_lattice(fc.velocity_si[k]);
    out.slip_length = u.length_to_lattice(fc.slip_length_si);
    if (fc.type == FaceType::kMoving) {
      const double w = std::sqrt(out.wall_velocity[0] * out.wall_velocity[0] +
                                 out.wall_velocity[1] * out.wall_velocity[1] +
                                 out.wall_velocity[2] * out.wall_velocity[2]);
      if (w / std::sqrt(kCs2) > c.mach_limit)
        fail(std::string("boundary ") + kFaceNames[f] + " moving: the wall speed is Mach " + fmt(w / std::sqrt(kCs2)) +
             " in lattice units, above the limit " + fmt(c.mach_limit) + "; reduce dt_lbm");
    }
    if (fc.type == FaceType::kMoving && fc.velocity_si[d] != 0.0)
      fail(std::string("boundary ") + kFaceNames[f] + " moving: the wall velocity must be tangential (component " +
           static_cast<char>('x' + d) + " must be 0)");
  }
  return b;
}

void body_acceleration(const FluidConfig &c, const double g[3], double a[3]) {
  for (int d = 0; d < 3; ++d) {
    switch (c.gravity_mode) {
      case GravityMode::kNone:
        a[d] = c.acceleration[d];
        break;
      case GravityMode::kFull:
        a[d] = g[d];
        break;
      case GravityMode::kComponents:
        a[d] = c.gravity_component[d] ? g[d] : 0.0;
        break;
    }
  }
}

std::string describe(const FluidConfig &c, const DerivedParameters &d, const BoxBoundaries &b, const int n[3]) {
  std::ostringstream s;
  s << "fix lbm/fluid: D3Q19 " << (c.model == CollisionModel::kTRT ? "TRT" : "BGK") << " lattice " << n[0] << " x "
    << n[1] << " x " << n[2] << " nodes, dx = " << fmt(c.dx) << " m\n";
  s << "  nu = " << fmt(c.nu) << " m^2/s, rho = " << fmt(c.rho) << " kg/m^3\n";
  s << "  dt_lbm = " << fmt(d.dt_lbm) << " s = " << d.every << " DEM step(s)\n";
  s << "  tau = " << fmt(d.tau) << ", lattice viscosity = " << fmt(d.nu_lattice);
  if (c.model == CollisionModel::kTRT) s << ", magic = " << fmt(c.magic);
  s << ", Smagorinsky Cs = " << fmt(c.smagorinsky_cs) << (c.smagorinsky_cs > 0 ? "" : " (LES off)") << "\n";
  if (d.collision.bulk_tau > 0.0)
    s << "  bulk viscosity = " << fmt(c.bulk_viscosity) << " m^2/s (" << fmt(c.bulk_viscosity / c.nu)
      << " x nu), bulk_tau = " << fmt(d.collision.bulk_tau) << " (Dellar 2001 trace relaxation"
      << (c.model == CollisionModel::kTRT
              ? "; energy flux at omega_q = " + fmt(trt_omega_minus(d.collision.bulk_tau, c.magic)) +
                    ", the magic of the shear pair"
              : std::string())
      << ")\n";
  else
    s << "  bulk viscosity = (2/3) nu (the collision's own; keyword bulk_viscosity damps sound waves)\n";
  if (d.expected_mach >= 0.0)
    s << "  expected Mach = " << fmt(d.expected_mach) << " (u_max = " << fmt(c.u_max)
      << " m/s -> lattice velocity " << fmt(d.units.velocity_to_lattice(c.u_max)) << ")\n";
  else
    s << "  expected Mach: n/a (no u_max given; 1 m/s = lattice velocity " << fmt(d.units.velocity_to_lattice(1.0))
      << ", Mach " << fmt(d.units.velocity_to_lattice(1.0) / std::sqrt(kCs2)) << ")\n";
  s << "  populations: " << (c.precision == Precision::kSingle ? "single" : "double")
    << " precision storage, shifted by the rest equilibrium; in-place (AA) streaming\n";
  s << "  faces:";
  for (int f = 0; f < 6; ++f) {
    static const char *const names[] = {"periodic", "noslip", "moving", "freeslip", "navier"};
    s << " " << kFaceNames[f] << "=" << names[static_cast<int>(b.face[f].type)];
    if (b.face[f].type == FaceType::kNavierSlip) s << "(b=" << fmt(c.face[f].slip_length_si) << " m)";
    if (b.face[f].type == FaceType::kMoving)
      s << "(" << fmt(c.face[f].velocity_si[0]) << "," << fmt(c.face[f].velocity_si[1]) << ","
        << fmt(c.face[f].velocity_si[2]) << " m/s)";
  }
  s << "\n";
  return s.str();
}

}  // namespace lbm
