"""The scenes of the cost/accuracy map: each writes a runnable deck for a Settings and measures its observables.

* ``sphere_re2``, ``sphere_re10``, ``sphere_re30``: a glass-density sphere (rho_s/rho_f = 2.5, d = 4 mm)
  settling from rest in a closed box of 6 d x 6 d (no-slip walls); the viscosity is chosen so that the
  Schiller-Naumann terminal velocity has Re = 2, 10 or 30. Observable: terminal velocity (slope of z(t) over
  the last 30 % of the run). Correlation: Schiller & Naumann (1933) with the wall factor of Di Felice (1996).
* ``sphere_water``: a sphere of the grains' mean size and density (d = 4.14 mm, rho_s = 2471 kg/m^3, the paper's
  d_o and the decks' grain density) settling in water (nu = 1e-6 m^2/s) at the grains' Reynolds number (~1800,
  Galileo number ~1000), in a periodic 7 d x 7 d box 38 d tall (no-slip floor and lid), the settling
  experiment's fluid model. Observable: terminal velocity (last 30 % of 0.3 s). Correlation: Brown & Lawler
  (2003), unbounded (the box holds 2.5e-4 of solid: no hindrance to speak of).
* ``grain``: grain IN-coarse-anm-00005 of the shipped library (d_o 4.67 mm, 20 spheres) settling in water
  through the experiment deck (lbmdem.experiments.decks.settling_deck). Observable: terminal velocity.
* ``bed``: a resting bed of two layers of 4 mm spheres (36, held fixed) under the flume's driven flow: water
  started at 0.3 m/s over the bed, driven by the downslope gravity of slope 0.05, no-slip floor, free-slip lid,
  periodic sides. Observables: bed shear stress (hydrodynamic force on the bed / bed area) averaged over the
  second half of 0.1 s, and the mean fluid velocity (flow rate per unit width / depth) at 0.1 s.

Box lengths are whole multiples of the grain diameter so that every d/dx of the map gives the same box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from lbmdem.accuracy.settings import Settings

G = 9.81
RHO_F = 1000.0


@dataclass
class SceneDeck:
    """A written deck and what the runner and the measurement need to know about it."""

    folder: Path
    input: Path
    sim_time: float
    dt_lbm: float
    lbm_steps: int
    nodes: int
    tau: float
    extra: dict[str, object] = field(default_factory=dict)


def schiller_naumann_cd(re: float) -> float:
    """C_D = 24/Re (1 + 0.15 Re^0.687) (Schiller & Naumann 1933; Clift, Grace & Weber 1978, Re < 800)."""
    return 24.0 / re * (1.0 + 0.15 * re**0.687)


def brown_lawler_cd(re: float) -> float:
    """C_D = 24/Re (1 + 0.150 Re^0.681) + 0.407 / (1 + 8710/Re) (Brown & Lawler 2003, Re < 2e5)."""
    return 24.0 / re * (1.0 + 0.150 * re**0.681) + 0.407 / (1.0 + 8710.0 / re)


def terminal_velocity(d: float, density_ratio: float, nu: float, cd: Callable[[float], float], g: float = G) -> float:
    """Speed at which the drag cd(Re) rho_f u^2 pi d^2 / 8 balances (rho_s - rho_f) g pi d^3 / 6 (bisection
    on u^2 = 4 (s - 1) g d / (3 C_D(u d / nu)), whose right side falls with u for these correlations)."""
    lo, hi = 1e-9, 100.0
    for _ in range(200):
        u = 0.5 * (lo + hi)
        if u * u < 4.0 * (density_ratio - 1.0) * g * d / (3.0 * cd(u * d / nu)):
            lo = u
        else:
            hi = u
    return 0.5 * (lo + hi)


def di_felice_wall_factor(d: float, width: float, re: float) -> float:
    """u_wall / u_inf = ((1 - l)/(1 - 0.33 l))^alpha, l = d/W, alpha = (3.3 + 0.085 Re)/(1 + 0.1 Re) (Di Felice 1996)."""
    lam = d / width
    alpha = (3.3 + 0.085 * re) / (1.0 + 0.1 * re)
    return ((1.0 - lam) / (1.0 - 0.33 * lam)) ** alpha


def viscosity_for_reynolds(re: float, d: float, density_ratio: float, g: float = G) -> float:
    """Kinematic viscosity for which a sphere of diameter d settles at Reynolds number re by Schiller-Naumann:
    the drag balance (rho_s - rho_f) V g = C_D rho_f u^2 pi d^2 / 8 gives u^2 = 4 (s - 1) g d / (3 C_D)."""
    u = math.sqrt(4.0 * (density_ratio - 1.0) * g * d / (3.0 * schiller_naumann_cd(re)))
    return u * d / re


def _thermo_table(stdout: str) -> tuple[list[str], np.ndarray]:
    """Columns and rows of the last thermo table of a LIGGGHTS run (thermo.last_table). LIGGGHTS heads the
    columns of ``v_name`` and ``f_ID[i]`` with ``name`` and ``ID[i]``."""
    from lbmdem.analysis.thermo import last_table

    return last_table(stdout)


def dem_preamble(boundary: str, box: tuple[float, float, float], d: float, dem_dt: float) -> str:
    """The LIGGGHTS lines every scene deck starts with: SI units, a box [0, L] of one atom type, Hertz contacts
    of soft glass-like spheres (none of the scenes relies on contact physics), the DEM time step."""
    Lx, Ly, Lz = box
    return f"""units si
atom_style sphere
atom_modify map array sort 0 0
boundary {boundary}
newton off
communicate single vel yes cutoff {2 * d:g}
region box block 0 {Lx:.10g} 0 {Ly:.10g} 0 {Lz:.10g} units box
create_box 1 box
neighbor {d / 4:g} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype 5.e6
fix m2 all property/global poissonsRatio peratomtype 0.3
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5
fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dem_dt:.10g}"""


def slope_speed(t: np.ndarray, z: np.ndarray, lo: float, hi: float) -> float:
    """Mean settling speed from the slope of z(t) between fractions lo..hi of the record (the instantaneous
    velocity carries the impulses of nodes changing between solid and fluid)."""
    n = t.size
    sl = slice(int(lo * n), max(int(hi * n), int(lo * n) + 2))
    return float(-np.polyfit(t[sl], z[sl], 1)[0])


class Scene:
    """Base class: name, what it measures, its baseline settings and its correlation (if any)."""

    name = ""
    kind = ""  # "settling" or "flume": the planner's --scene
    primary = ""  # the observable whose relative error is the run's error
    description = ""
    diameter = 4e-3  # [m] the grain size that d_dx refers to
    u_max = 0.5  # [m/s] the speed that mach refers to
    baseline = Settings()
    # the knob values that the full map sweeps around the baseline (one at a time), and the resolutions
    # that are crossed with every Mach number and both precisions
    resolutions: tuple[float, ...] = (4.0, 6.0, 8.0, 12.0, 16.0)
    reference = Settings()

    def write(self, folder: Path, s: Settings) -> SceneDeck:
        raise NotImplementedError

    def measure(self, deck: SceneDeck, stdout: str) -> dict[str, float]:
        raise NotImplementedError

    def correlation(self) -> tuple[float, str] | None:
        """Value of the primary observable from an independent correlation, with its source."""
        return None

    def error(self, obs: dict[str, float], ref: dict[str, float]) -> float:
        """Relative error of a run against the scene's reference run."""
        return abs(obs[self.primary] / ref[self.primary] - 1.0)


class SphereSettling(Scene):
    kind = "settling"
    primary = "u_terminal"

    dem_boundary = "f f f"
    fluid_boundary = "boundary x noslip boundary y noslip boundary z noslip"

    def __init__(self, re: float, height_d: float, name: str, density_ratio: float = 2.5,
                 wall_gap_dx: float | None = None, width_d: float = 6.0) -> None:
        """wall_gap_dx: start the sphere this many dx from the x = 0 wall (None: on the box axis)."""
        self.re = re
        self.name = name
        self.density_ratio = density_ratio
        self.wall_gap_dx = wall_gap_dx
        self.width_d = width_d
        self.height_d = height_d
        self.nu = viscosity_for_reynolds(re, self.diameter, self.density_ratio)
        self.u_sn = re * self.nu / self.diameter
        self.u_expected = self.u_sn * di_felice_wall_factor(self.diameter, self.width_d * self.diameter, re)
        self.u_max = 1.5 * self.u_sn
        self.description = (f"sphere d = 4 mm, rho_s/rho_f = {density_ratio:g}, nu = {self.nu:.3g} m^2/s (Schiller-Naumann Re = "
                            f"{re:g}), box {self.width_d:g} d x {self.width_d:g} d x {height_d:g} d, no-slip walls")
        self.baseline = Settings(d_dx=8.0, mach=0.1, cs=0.0, bulk_tau=1.0)
        self.reference = self.baseline.with_(d_dx=16.0, mach=0.1)

    def sim_time(self) -> float:
        # from 1.5 d below the lid to 2.5 d above the floor at the unbounded Schiller-Naumann speed (the walls
        # slow the sphere, so it stays above that)
        return (self.height_d - 4.0) * self.diameter / self.u_sn

    def write(self, folder: Path, s: Settings) -> SceneDeck:
        d = self.diameter
        dx = d / s.d_dx
        nw, nh = round(self.width_d * s.d_dx), round(self.height_d * s.d_dx)
        W, H = nw * dx, nh * dx
        dt = s.dt_lbm(dx, self.u_max)
        T = self.sim_time()
        steps = int(math.ceil(T / dt))
        every = max(steps // 400, 1)
        rho_p = self.density_ratio * RHO_F
        x0 = W / 2 + 0.1 * dx if self.wall_gap_dx is None else 0.5 * d + self.wall_gap_dx * dx
        wall = ("" if self.wall_gap_dx is None else
                "fix xwall all wall/gran model hertz tangential history primitive type 1 xplane 0.0\n")
        text = f"""# Cost/accuracy map, scene {self.name}: {self.description}
{dem_preamble(self.dem_boundary, (W, W, H), d, dt / s.substeps)}
fix grav all gravity {G:g} vector 0 0 -1
{wall}create_atoms 1 single {x0:.10g} {W / 2 + 0.2 * dx:.10g} {H - 1.5 * d:.10g} units box
set atom 1 diameter {d:g} density {rho_p:g}
fix fl all lbm/fluid dx {dx:.10g} nu {self.nu:.10g} rho {RHO_F:g} {s.fluid_keywords(dx, dt)} &
    {self.fluid_boundary}
fix cpl all lbm/couple fluid fl {s.couple_keywords()}
fix nve all nve/sphere
variable t equal time
variable zz equal z[1]
variable vz equal vz[1]
thermo_style custom step v_t v_zz v_vz f_fl[6] f_fl[11]
thermo_modify format float %.12g norm no lost ignore
thermo {every * s.substeps}
run {steps * s.substeps}
"""
        folder.mkdir(parents=True, exist_ok=True)
        inp = folder / "in.scene"
        inp.write_text(text)
        return SceneDeck(folder, inp, T, dt, steps, nw * nw * nh, s.tau(self.nu, dx, dt))

    def measure(self, deck: SceneDeck, stdout: str) -> dict[str, float]:
        cols, t = _thermo_table(stdout)
        if t.shape[0] < 20:
            raise ValueError(f"{deck.folder}: only {t.shape[0]} thermo rows")
        time, z = t[:, cols.index("t")], t[:, cols.index("zz")]
        u = slope_speed(time, z, 0.7, 1.0)
        u_before = slope_speed(time, z, 0.5, 0.7)
        return {"u_terminal": u, "u_before": u_before, "re": u * self.diameter / self.nu,
                "max_mach": float(np.max(t[:, cols.index("fl[6]")])),
                "max_density_deviation": float(np.max(t[:, cols.index("fl[11]")]))}

    def correlation(self) -> tuple[float, str]:
        return self.u_expected, "Schiller & Naumann (1933) x Di Felice (1996) wall factor, W/d = 6"


class SphereInWater(SphereSettling):
    """A sphere of the paper grains' mean size and density in water: the grains' Reynolds number (~1800), which
    the viscous spheres above (Re 2-30) do not reach. Periodic sides, as the settling experiment's box."""

    dem_boundary = "p p f"
    fluid_boundary = "boundary x periodic boundary y periodic boundary z noslip"
    diameter = 4.14e-3  # the paper's mean d_o (section 2.3)
    time = 0.3  # [s] ~3 of the approach's time constants u / (g (s - 1) / (s + 1/2)) at u = 0.44 m/s

    def __init__(self, name: str = "sphere_water", width_d: float = 7.0, height_d: float = 38.0) -> None:
        from lbmdem.experiments import decks

        self.name = name
        self.density_ratio = decks.RHO_S / RHO_F
        self.wall_gap_dx = None
        self.width_d, self.height_d = width_d, height_d
        self.nu = decks.NU
        self.u_expected = terminal_velocity(self.diameter, self.density_ratio, self.nu, brown_lawler_cd)
        self.re = self.u_expected * self.diameter / self.nu
        self.u_max = 0.45  # the settling decks' u_max
        self.description = (f"sphere d = {self.diameter * 1e3:g} mm, rho_s/rho_f = {self.density_ratio:g} in water (nu = "
                            f"{self.nu:g} m^2/s; Brown & Lawler: {self.u_expected:.3f} m/s, Re {self.re:.0f}), periodic "
                            f"box {width_d:g} d x {width_d:g} d x {height_d:g} d, no-slip floor and lid, {self.time:g} s")
        self.baseline = Settings(d_dx=8.0, mach=0.1, cs=0.1, bulk_tau=1.0)  # the settling experiment's fluid
        self.reference = self.baseline.with_(d_dx=16.0)

    def sim_time(self) -> float:
        return self.time

    def correlation(self) -> tuple[float, str]:
        return self.u_expected, "Brown & Lawler (2003), unbounded"


class GrainSettling(Scene):
    kind = "settling"
    primary = "u_terminal"
    grain = "IN-coarse-anm-00005"
    box_mm = (20.0, 20.0, 70.0)
    release_height = 0.065
    time = 0.25
    u_max = 0.45

    window_from_s: float | None = None  # None: the last 30 % of the record

    def __init__(self, library: Path, grain: str | None = None, name: str = "grain", long: bool = False,
                 seed: int = 1) -> None:
        """long: a 140 mm tall box and 0.5 s, the velocity averaged from 0.15 s on (two periods of the grain's
        wobble, ~0.18 s, which the 0.25 s run cannot average). seed: the release (decks.settling_deck's seed:
        the grain's random orientation and its place in the 1 d_o release box); 1 is every map run's."""
        self.name = name
        self.library = library
        self.seed = seed
        if grain is not None:
            self.grain = grain
        if long:
            self.box_mm = (20.0, 20.0, 140.0)
            self.release_height, self.time, self.window_from_s = 0.13, 0.5, 0.15
            self.resolutions = (4.0, 6.0, 8.0, 12.0)
        self._entry: object | None = None
        self.baseline = Settings(d_dx=8.0, mach=0.1, cs=0.1, bulk_tau=1.0)
        self.reference = self.baseline.with_(d_dx=self.resolutions[-1])
        self.description = (f"grain {self.grain} of the shipped library settling in water from rest, box "
                            f"{self.box_mm[0]:g} x {self.box_mm[1]:g} x {self.box_mm[2]:g} mm, periodic sides, "
                            f"no-slip floor and lid, {self.time:g} s (the settling experiment's deck)")

    def entry(self):  # -> LibraryEntry
        if self._entry is None:
            from lbmdem.experiments.library import load_library

            found = load_library(self.library, names=[self.grain])
            if not found:
                raise FileNotFoundError(f"grain {self.grain} is not in the template library {self.library}")
            self._entry = found[0]
            self.diameter = float(found[0].template.d_o)
        return self._entry

    def write(self, folder: Path, s: Settings) -> SceneDeck:
        from lbmdem.experiments import decks

        e = self.entry()
        dx = self.diameter / s.d_dx
        box = tuple(max(round(L * 1e-3 / dx), 1) * dx for L in self.box_mm)
        dt_target = s.dt_lbm(dx, self.u_max)
        dem_dt = dt_target / s.substeps
        fl = decks.FluidSpec(dx=dx, u_max=self.u_max, mach=s.mach, smagorinsky=s.cs, shrink=s.shrink,
                             interpolation=s.interpolation, bulk_tau=s.bulk_tau, mass_conserving=s.mass_conserving,
                             precision=s.precision, geometry_tolerance=s.geometry_tolerance, collision=s.collision,
                             magic=s.magic)
        d = decks.settling_deck(folder, e, fl, box=box, release_height=self.release_height, sim_time=self.time,
                                dt=dem_dt, dump_every_s=2e-3, seed=self.seed)
        dt = fl.dt_lbm(dem_dt)
        nodes = int(np.prod([round(L / dx) for L in box]))
        return SceneDeck(folder, d.input, self.time, dt, int(math.ceil(self.time / dt)), nodes,
                         s.tau(decks.NU, dx, dt), {"deck": d})

    def measure(self, deck: SceneDeck, stdout: str) -> dict[str, float]:
        from lbmdem.experiments import pipelines

        series = pipelines.body_series(deck.extra["deck"])  # type: ignore[arg-type]
        t, z = series["t"], series["x"][:, 0, 2]
        # the record ends where the grain comes within one d_o of the floor (a grain that the fluid sees too
        # small, Sk large on a coarse grid, falls fast and lands before the end)
        low = np.nonzero(z < self.diameter)[0]
        landed = bool(low.size)
        if landed:
            t, z = t[:low[0]], z[:low[0]]
        if t.size < 20:
            raise ValueError(f"{deck.folder}: only {t.size} body frames above the floor")
        if self.window_from_s is not None:
            keep = t >= self.window_from_s
            if keep.sum() < 20:
                raise ValueError(f"{deck.folder}: the grain landed before the averaging window")
            t, z = t[keep], z[keep]
            return {"u_terminal": slope_speed(t, z, 0.0, 1.0), "u_before": slope_speed(t, z, 0.0, 0.5),
                    "z_end": float(z[-1]), "t_end": float(t[-1]), "landed": float(landed)}
        return {"u_terminal": slope_speed(t, z, 0.7, 1.0), "u_before": slope_speed(t, z, 0.5, 0.7),
                "z_end": float(z[-1]), "t_end": float(t[-1]), "landed": float(landed)}


class RestingBed(Scene):
    kind = "flume"
    primary = "bed_shear_stress"
    slope = 0.05
    u0 = 0.3
    time = 0.1
    nu = 1e-6

    def __init__(self, name: str = "bed", nu_factor: float = 1.0, u0: float | None = None, u_max: float = 0.5,
                 drop_speed: float | None = None) -> None:
        """nu_factor: viscosity in units of water's; drop_speed: a free sphere thrown down at this speed [m/s]
        from 1 d above the bed into still water (u0 = 0, no drive)."""
        self.name = name
        self.length_d, self.width_d, self.height_d = 6.0, 3.0, 8.0
        self.u_max = u_max
        self.nu = 1e-6 * nu_factor
        self.drop_speed = drop_speed
        if u0 is not None:
            self.u0 = u0
        if drop_speed is not None:
            self.u0, self.slope, self.time = 0.0, 0.0, 0.05
        self.description = (f"two layers of 4 mm spheres (36, fixed) on a no-slip floor under fluid (nu {self.nu:g}) started at "
                            f"{self.u0:g} m/s and driven by the downslope gravity of slope {self.slope:g}; box "
                            f"{self.length_d:g} d x {self.width_d:g} d x {self.height_d:g} d, periodic x and y, "
                            f"free-slip lid, {self.time:g} s")
        self.baseline = Settings(d_dx=8.0, mach=0.15, cs=0.17, bulk_tau=1.0)  # the paper flume deck's fluid
        self.reference = self.baseline.with_(d_dx=16.0)

    def bed_centres(self) -> np.ndarray:
        """Two square layers in contact: the upper one sits in the hollows of the lower one (|dc| = d)."""
        d = self.diameter
        nx, ny = int(self.length_d), int(self.width_d)
        low = [((i + 0.5) * d, (j + 0.5) * d, 0.5 * d) for i in range(nx) for j in range(ny)]
        high = [(i * d, j * d, 0.5 * d + d / math.sqrt(2.0)) for i in range(nx) for j in range(ny)]
        return np.array(low + high)

    def write(self, folder: Path, s: Settings) -> SceneDeck:
        d = self.diameter
        dx = d / s.d_dx
        n = [round(L * s.d_dx) for L in (self.length_d, self.width_d, self.height_d)]
        Lx, Ly, Lz = (k * dx for k in n)
        dt = s.dt_lbm(dx, self.u_max)
        steps = int(math.ceil(self.time / dt))
        every = max(steps // 200, 1)
        g = math.hypot(self.slope, 1.0)
        atoms = "\n".join(f"create_atoms 1 single {x:.10g} {y:.10g} {z:.10g} units box"
                          for x, y, z in self.bed_centres())
        atoms += "\nset group all diameter {d:g} density 2500".format(d=d)
        free = ""
        if self.drop_speed is not None:
            z_top = 0.5 * d + d / math.sqrt(2.0) + 0.5 * d
            atoms += (f"\nregion top block INF INF INF INF {z_top:.10g} INF units box"
                      f"\ncreate_atoms 1 single {Lx / 2 + 0.25 * d:.10g} {Ly / 2 + 0.1 * d:.10g} {z_top + 1.5 * d:.10g} units box"
                      f"\ngroup drop region top\nset group drop diameter {d:g} density 2500"
                      f"\nvelocity drop set 0 0 {-self.drop_speed:g} units box")
            free = "fix nve drop nve/sphere\n"
        text = f"""# Cost/accuracy map, scene {self.name}: {self.description}
{dem_preamble("p p f", (Lx, Ly, Lz), d, dt / s.substeps)}
fix grav all gravity {G * g:.10g} vector {self.slope / g:.10g} 0 {-1.0 / g:.10g}
{atoms}
# the bed is held: no integrator, the spheres keep their places
fix fl all lbm/fluid dx {dx:.10g} nu {self.nu:g} rho {RHO_F:g} {s.fluid_keywords(dx, dt)} &
    gravity_from grav downslope x init_velocity {self.u0:g} 0 0 &
    boundary x periodic boundary y periodic boundary zlo noslip boundary zhi freeslip
fix cpl all lbm/couple fluid fl {s.couple_keywords()}
{free}variable t equal time
thermo_style custom step v_t f_cpl[1] f_fl[8] f_fl[6] f_fl[11]
thermo_modify format float %.12g norm no lost ignore
thermo {every * s.substeps}
run {steps * s.substeps}
"""
        folder.mkdir(parents=True, exist_ok=True)
        inp = folder / "in.scene"
        inp.write_text(text)
        return SceneDeck(folder, inp, self.time, dt, steps, n[0] * n[1] * n[2], s.tau(self.nu, dx, dt),
                         {"bed_area": Lx * Ly})

    def measure(self, deck: SceneDeck, stdout: str) -> dict[str, float]:
        cols, t = _thermo_table(stdout)
        if t.shape[0] < 20:
            raise ValueError(f"{deck.folder}: only {t.shape[0]} thermo rows")
        time = t[:, cols.index("t")]
        late = time >= 0.5 * self.time
        fx = t[late, cols.index("cpl[1]")]
        area = float(deck.extra["bed_area"])  # type: ignore[arg-type]
        return {"bed_shear_stress": float(np.mean(fx)) / area, "u_mean": float(t[-1, cols.index("fl[8]")]),
                "max_mach": float(np.max(t[:, cols.index("fl[6]")])),
                "max_density_deviation": float(np.max(t[:, cols.index("fl[11]")]))}

    def error(self, obs: dict[str, float], ref: dict[str, float]) -> float:
        """Bed shear stress and flow rate: the larger of the two relative errors."""
        return max(abs(obs["bed_shear_stress"] / ref["bed_shear_stress"] - 1.0),
                   abs(obs["u_mean"] / ref["u_mean"] - 1.0))


def all_scenes(library: Path) -> dict[str, Scene]:
    # heights: long enough for the velocity to level off (third and fourth fifth of the record within 1 %)
    scenes: list[Scene] = [SphereSettling(2.0, 8.0, "sphere_re2"), SphereSettling(10.0, 12.0, "sphere_re10"),
                           SphereSettling(30.0, 18.0, "sphere_re30"), SphereInWater(), GrainSettling(library), RestingBed(),
                           GrainSettling(library, name="grain_long", long=True)]
    return {s.name: s for s in scenes}

