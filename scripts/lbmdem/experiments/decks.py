"""LIGGGHTS deck generators for the paper's experiments (SI units throughout).

Each ``*_deck`` function writes a folder with ``in.<name>``, which reads its
multisphere templates from the library folder (deck variable ``lib``, relative
to the deck folder; ``templates/`` holds copies only of templates that are not
files of the library), and returns a ``Deck`` (path, number of DEM steps, dump files) used by the runner and the
analysis.  Contact model as in the paper: linear spring-dashpot
(``hooke/stiffness``, kn = 2000 N/m, kt = 571.4 N/m, absolute damping
0.03 kg/s), friction 0.8 (particle-particle and wall-particle), rho_s =
2471 kg/m^3.  The fluid decks use the project's ``fix lbm/fluid`` and
``fix lbm/couple`` (docs/fix_lbm_fluid.md, docs/coupling.md).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from lbmdem.experiments.library import LibraryEntry, choose, primes_above, read_template_file, write_template

RHO_S = 2471.0
RHO_F = 1000.0
NU = 1e-6
G = 9.81
LIBRARY_VARIABLE = "lib"  # deck variable naming the template library folder


@dataclass
class Contact:
    kn: float = 2000.0
    kt: float = 571.4
    damping: float = 0.03  # kg/s, absolute (gamman_abs = gammat_abs)
    friction: float = 0.8
    wall_friction: float = 0.8
    rolling: float = 0.0


@dataclass
class Deck:
    folder: Path
    input: Path
    steps: int
    dt: float
    dumps: dict[str, str] = field(default_factory=dict)  # role -> glob relative to folder
    meta: dict[str, object] = field(default_factory=dict)

    def write_meta(self) -> Path:
        p = self.folder / "deck.json"
        d = asdict(self)
        d["folder"] = "."  # the deck folder itself (relocatable)
        d["input"] = str(self.input.name)
        templates = d["meta"].get("templates")
        if not (isinstance(templates, list) and templates):
            p.write_text(json.dumps(d, indent=2, default=str))
            return p
        # one line per template: a paper deck lists ~530 of them
        d["meta"]["templates"] = "@templates@"
        rows = ",\n".join("      " + json.dumps(t, default=str) for t in templates)
        p.write_text(json.dumps(d, indent=2, default=str).replace('"@templates@"', "[\n" + rows + "\n    ]"))
        return p

    @classmethod
    def load(cls, folder: str | Path) -> "Deck":
        folder = Path(folder)
        d = json.loads((folder / "deck.json").read_text())
        return cls(folder, folder / d["input"], int(d["steps"]), float(d["dt"]), d.get("dumps", {}), d.get("meta", {}))


def run_seeds(base: int, seed: int, n: int) -> list[int]:
    """n prime LIGGGHTS seeds of realization `seed` (1, 2, ...). Seed 1 gives the primes above base + 1;
    each further seed starts one prime later, so two seeds never give the same list (base + seed alone
    gave the same primes for neighbouring seeds)."""
    if seed < 1:
        raise ValueError(f"seed must be >= 1, got {seed}")
    return primes_above(base + 1, n + seed - 1)[seed - 1:]


def _materials(n_types: int, c: Contact) -> str:
    def pairs(v: float, vw: float | None = None) -> str:
        vals = []
        for i in range(n_types):
            for j in range(n_types):
                vals.append(vw if vw is not None and (i == n_types - 1 or j == n_types - 1) and n_types > 1 else v)
        return " ".join(f"{x:g}" for x in vals)

    return "\n".join([
        f"fix m_kn all property/global kn peratomtypepair {n_types} {pairs(c.kn)}",
        f"fix m_kt all property/global kt peratomtypepair {n_types} {pairs(c.kt)}",
        f"fix m_gn all property/global gamman_abs peratomtypepair {n_types} {pairs(c.damping)}",
        f"fix m_gt all property/global gammat_abs peratomtypepair {n_types} {pairs(c.damping)}",
        f"fix m_mu all property/global coefficientFriction peratomtypepair {n_types} {pairs(c.friction, c.wall_friction)}",
        "pair_style gran model hooke/stiffness tangential history absolute_damping on",
        "pair_coeff * *",
    ])


def contact_time(mass: float, kn: float) -> float:
    """Duration of a linear-spring collision between two bodies of the given mass (reduced mass m/2)."""
    return math.pi * math.sqrt(0.5 * mass / kn)


def _library_root(library: Sequence[LibraryEntry]) -> Path | None:
    """The folder holding all of the library's template files (None for a library without files)."""
    parents = [str(e.path.resolve().parent) for e in library if e.path.is_file()]
    return Path(os.path.commonpath(parents)) if parents else None


def _template_file(folder: Path, e: LibraryEntry, root: Path | None) -> str:
    """The ``spheres file`` argument for entry ``e``: the library's own file through the deck variable
    ``${lib}`` when it holds exactly the entry's spheres, else a copy written to ``templates/``."""
    if root is not None and e.path.is_file():
        c, r = read_template_file(e.path)
        if np.array_equal(c, e.template.centers) and np.array_equal(r, e.template.radii):
            return "${" + LIBRARY_VARIABLE + "}/" + e.path.resolve().relative_to(root).as_posix()
    tdir = folder / "templates"
    tdir.mkdir(parents=True, exist_ok=True)
    dst = tdir / f"{e.name}.txt"
    if not dst.exists():
        write_template(dst, e.template.centers, e.template.radii)
    return f"templates/{e.name}.txt"


def _templates_block(folder: Path, library: Sequence[LibraryEntry], picks: Sequence[tuple[int, int]],
                     seed0: int = 15485863, ntry: int = 200000, atom_type: int = 1, rho_s: float = RHO_S,
                     type_offset: int = 0, suffix: str = "") -> tuple[str, list[dict[str, object]]]:
    """particletemplate/multisphere lines + particledistribution/discrete ``pdd{suffix}`` with mass fractions
    giving the counts. Template files are read from the library folder through the deck variable ``lib``
    (an ``index`` variable: ``-var lib DIR`` on the command line points the deck at another copy), relative
    to the deck folder. Templates with metadata inertia get LIGGGHTS' exact-mass form (``mass ...
    inertia_tensor ... use_density``: our union volume and inertia, no Monte Carlo at set-up). Fix ids
    ``pt{suffix}{k}``, LIGGGHTS types 1..K; the info's "type" is ``type_offset + k`` (the deck-wide
    template number), "batch_type" the LIGGGHTS type and "file" the template file relative to the deck."""
    seeds = primes_above(seed0 % 1_000_000 + 10007, len(picks) + 1)
    root = _library_root(library)  # of the whole library: every batch of a deck names the same folder
    files = [_template_file(folder, library[idx], root) for idx, _ in picks]
    lib_dir = os.path.relpath(root, folder.resolve()) if root is not None else ""  # as the deck names it
    lines = []
    if any(f.startswith("${") for f in files):  # an index variable is defined once: a later identical line is a no-op
        lines.append(f"variable {LIBRARY_VARIABLE} index {lib_dir}")
    info = []
    masses = []
    for k, ((idx, count), spheres_file) in enumerate(zip(picks, files), start=1):
        e = library[idx]
        t = e.template
        exact = ""
        if e.inertia is not None:
            tensor = " ".join(f"{rho_s * v:.9e}" for v in e.inertia)
            exact = f" mass {rho_s * float(t.volume):.9e} inertia_tensor {tensor} use_density"
        lines.append(f"fix pt{suffix}{k} all particletemplate/multisphere {seeds[k - 1]} atom_type {atom_type} "
                     f"density constant {rho_s:g} nspheres {t.n} ntry {ntry} spheres file {spheres_file} "
                     f"scale 1.0 type {k}{exact}")
        masses.append(count * float(t.volume) * rho_s)
        file_in_deck = spheres_file.replace("${" + LIBRARY_VARIABLE + "}", lib_dir)
        info.append({"type": type_offset + k, "batch_type": k, "name": e.name, "count": count, "volume": t.volume,
                     "mass": float(t.volume) * rho_s, "d_o": t.d_o, "S_f": e.S_f, "n_spheres": t.n,
                     "file": file_in_deck})
    tot = sum(masses)
    dist = " ".join(f"pt{suffix}{k} {m / tot:.10f}" for k, m in enumerate(masses, start=1))
    lines.append(f"fix pdd{suffix} all particledistribution/discrete {seeds[-1]} {len(picks)} {dist}")
    return "\n".join(lines), info


# Templates defined at a time: LIGGGHTS' FixTemplateMultisphere::init() costs ~K^3 at every run for K
# templates (docs/templates.md, "Init cost"): 100 templates ~1 s, 500 ~100 s.
TEMPLATE_BATCH = 100


def _template_batches(folder: Path, library: Sequence[LibraryEntry], picks: Sequence[tuple[int, int]],
                      batch: int | None = None, ntry: int = 200000, rho_s: float = RHO_S
                      ) -> list[tuple[str, list[str], int, list[dict[str, object]]]]:
    """The picks in batches of at most ``batch`` (default TEMPLATE_BATCH) templates: (block, fix ids to
    unfix after the batch's insertion, grains in the batch, template info) per batch."""
    batch = TEMPLATE_BATCH if batch is None else batch
    out = []
    for b, lo in enumerate(range(0, len(picks), batch)):
        part = picks[lo:lo + batch]
        block, info = _templates_block(folder, library, part, seed0=15485863 + 7919 * b, ntry=ntry, rho_s=rho_s,
                                       type_offset=lo)
        for i in info:
            i["batch"] = b + 1
        ids = ["pdd"] + [f"pt{k}" for k in range(1, len(part) + 1)]
        out.append((block, ids, sum(n for _, n in part), info))
    return out


def _sphere_block(diameter: float, rho_s: float, count: int) -> tuple[str, list[dict[str, object]]]:
    """particletemplate/sphere + particledistribution/discrete for plain glass spheres (LIGGGHTS'
    particletemplate/multisphere refuses a single sphere), with the template info of _templates_block."""
    v_sph = math.pi / 6 * diameter**3
    seeds = primes_above(15485863 % 1_000_000 + 10007, 2)
    block = (f"fix pts1 all particletemplate/sphere {seeds[0]} atom_type 1 density constant {rho_s:g} "
             f"radius constant {diameter / 2:g}\n"
             f"fix pdd all particledistribution/discrete {seeds[1]} 1 pts1 1.0")
    info = [{"type": 1, "name": "sphere", "count": count, "volume": v_sph, "d_o": diameter, "S_f": 1.0,
             "n_spheres": 1}]
    return block, info


Batch = tuple[str, list[str], int]  # block, fix ids to unfix once its grains are in, grains


def _particles(folder: Path, library: Sequence[LibraryEntry], n_grains: int, max_uses: int, seed: int,
               sphere_diameter: float | None, rho_s: float, ntry: int
               ) -> tuple[list[Batch], list[dict[str, object]], float, float, int]:
    """Template batches of a deck's particles (library grains in batches of at most TEMPLATE_BATCH
    templates, or glass spheres when ``sphere_diameter`` is given): (batches, template info, smallest
    particle mass, mean d_o, constituent spheres in total). Each batch's block defines fixes
    ``pt1..ptK`` and the distribution ``pdd``."""
    if sphere_diameter is not None:
        block, info = _sphere_block(sphere_diameter, rho_s, n_grains)
        return [(block, ["pdd", "pts1"], n_grains)], info, float(info[0]["volume"]) * rho_s, float(sphere_diameter), \
            n_grains
    picks = choose(library, n_grains, max_uses, seed)
    batches = _template_batches(folder, library, picks, ntry=ntry, rho_s=rho_s)
    info = [i for _, _, _, inf in batches for i in inf]
    m_small = min(float(library[i].template.volume) for i, _ in picks) * rho_s
    d_mean = sum(float(library[i].template.d_o) * n for i, n in picks) / n_grains
    return [(b, ids, n) for b, ids, n, _ in batches], info, m_small, d_mean, \
        sum(int(library[i].template.n) * n for i, n in picks)


def _unfix(ids: Sequence[str]) -> str:
    return "\n".join(f"unfix {i}" for i in ids)


# Per-atom computes named like the multisphere body properties of the flume's
# body dump, so that plain spheres give a dump that body_series reads unchanged.
SPHERE_BODY_PROPS = [("cid", "id"), ("ctype", "type"), ("cx", "x y z"), ("cv", "vx vy vz"),
                     ("cw", "omegax omegay omegaz"), ("cf", "fx fy fz")]


def _body_dumps(every: int, prefix: str = "post") -> str:
    props = [("cid", "id_multisphere", 1), ("ctype", "clumptype", 1), ("cx", "xcm", 3), ("cv", "vcm", 3),
             ("cq", "quat", 4), ("cw", "omega", 3), ("cf", "fcm", 3), ("cm", "masstotal", 1)]
    lines = [f"compute {c} all multisphere property {p}" for c, p, _ in props]
    cols = []
    for c, _, n in props:
        cols += [f"c_{c}"] if n == 1 else [f"c_{c}[{i}]" for i in range(1, n + 1)]
    lines.append(f"dump dbody all local {every} {prefix}/bodies.*.dump {' '.join(cols)}")
    lines.append(f"dump datom all custom {every} {prefix}/atoms.*.dump id type mol x y z vx vy vz fx fy fz radius")
    lines.append("dump_modify datom sort id")
    return "\n".join(lines)


def table_roughness(d_mean: float) -> float:
    """Radius of the repose table's roughness spheres: hollows about a grain radius wide."""
    return float(f"{0.4 * d_mean:.2g}")


def grain_pile(library: Sequence[LibraryEntry], n_grains: int, max_uses: int = 3, seed: int = 1) -> dict[str, float]:
    """Solid volume (m^3) and mean d_o (m) of the grains ``repose_deck`` would pour with these arguments."""
    picks = choose(library, n_grains, max_uses, seed)
    vol = sum(float(library[i].template.volume) * n for i, n in picks)
    d_mean = sum(float(library[i].template.d_o) * n for i, n in picks) / n_grains
    return {"solid_volume": vol, "d_mean": d_mean, "n_grains": float(n_grains)}


def spheres_for_volume(volume: float, diameter: float) -> int:
    """Number of spheres of ``diameter`` with (to the nearest sphere) the given total solid volume."""
    return max(int(round(volume / (math.pi / 6 * diameter**3))), 1)


def repose_deck(folder: str | Path, library: Sequence[LibraryEntry], n_grains: int = 150, table_radius: float = 0.02,
                max_uses: int = 3, contact: Contact | None = None, dt: float | None = None,
                pour_time: float | None = None, settle_time: float = 1.0, table_sphere_r: float | None = None,
                seed: int = 1, dump_every_s: float = 0.05, ntry: int = 100000, n_stages: int = 6,
                sphere_diameter: float | None = None, rho_s: float = RHO_S) -> Deck:
    """Dry pouring onto a rough circular table (paper 2.3): no fluid, stock LIGGGHTS suffices.

    The table is a square lattice of frozen spheres on a disk of ``table_radius``
    (roughness); grains falling off its edge leave the box and are deleted.
    Grains are poured from a narrow cylinder above the table's centre at a rate
    that keeps the apex fed without building a jet.

    ``sphere_diameter`` pours ``n_grains`` plain spheres of that diameter and
    density ``rho_s`` instead (glass spheres, mu_o of eq. 4): single-sphere
    atoms integrated by ``fix nve/sphere`` (no fix multisphere, no body dumps;
    the library is not used), same contact model, table and pouring.
    """
    folder = Path(folder)
    (folder / "post").mkdir(parents=True, exist_ok=True)
    c = contact or Contact()
    spheres = sphere_diameter is not None
    batches, info, m_small, d_mean, _ = _particles(folder, library, n_grains, max_uses, seed, sphere_diameter,
                                                   rho_s, ntry)
    if len(batches) > 1:  # one pouring stage per template batch (its templates live only during their stage)
        n_stages = len(batches)
    tc = contact_time(m_small, c.kn)
    if dt is None:
        dt = float(f"{tc / 25:.2g}")
    if table_sphere_r is None:
        table_sphere_r = table_roughness(d_mean)
    # expected pile: cone of base table_radius at ~37 degrees
    h_pile = table_radius * math.tan(math.radians(40))
    if pour_time is None:
        pour_time = max(0.01 * n_grains, 0.5)
    rate = n_grains / pour_time
    z_ins_hi = h_pile + 7 * d_mean
    r_ins = 0.75 * d_mean  # narrow funnel (grain centres): the pile grows from its apex
    L = table_radius + 0.01
    steps_settle = int(math.ceil(settle_time / dt))
    every = max(int(round(dump_every_s / dt)), 1)
    thermo_every = max(every // 5, 1)
    s = run_seeds(32452843, seed, n_stages)
    # pour in stages, the funnel following the growing apex (drop height ~ 2 d_o)
    stage_lines = []
    orient = "" if spheres else " orientation random"
    ins_group = "grains" if spheres else "all"
    if len(batches) > 1:
        per = [n for _, _, n in batches]
    else:
        per = [n_grains // n_stages + (1 if k < n_grains % n_stages else 0) for k in range(n_stages)]
    steps_per = [max(int(math.ceil(p / rate / dt)), 1) for p in per]
    for k in range(n_stages):
        zlo = h_pile * (k / n_stages) + 2.0 * d_mean
        zhi = zlo + 4.0 * d_mean
        batch = batches[k][0] + "\n" if len(batches) > 1 and k > 0 else ""  # batch 1: before the first run
        done = "\n" + _unfix(batches[k][1]) if len(batches) > 1 else ""
        stage_lines.append(
            f"{batch}region funnel{k} cylinder z 0 0 {r_ins:g} {zlo:g} {zhi:g} units box\n"
            f"fix ins{k} {ins_group} insert/rate/region seed {s[k]} distributiontemplate pdd nparticles {per[k]} "
            f"particlerate {rate:g} insert_every {max(int(round(0.02 / dt)), 1)} overlapcheck yes all_in no "
            f"vel constant 0. 0. -0.05{orient} region funnel{k} ntry_mc 10000\n"
            f"run {steps_per[k]}\nunfix ins{k}{done}")
    stages = "\n".join(stage_lines)
    tblock = batches[0][0] if len(batches) == 1 else (
        f"# {len(info)} templates in {len(batches)} batches, one per pouring stage (LIGGGHTS' template init grows "
        f"like K^3); batch 1:\n{batches[0][0]}")
    steps_pour = sum(steps_per)
    if spheres:
        title = "glass spheres (reference mu_o of eq. 4)"
        what = (f"{n_grains} plain spheres, d = {d_mean * 1e3:g} mm, rho = {rho_s:g} kg/m^3 "
                "(fix nve/sphere, no fix multisphere)")
        integr = ("# the poured spheres join group grains (insertion fixes act on it); the table stays frozen\n"
                  "fix integr grains nve/sphere")
        dumps = (f"dump datom all custom {every} post/atoms.*.dump id type x y z vx vy vz fx fy fz radius\n"
                 "dump_modify datom sort id")
        final_cols = "id type x y z radius"
        group_line = "group grains type 1\n"
    else:
        title = "dry multisphere gravel"
        what = f"{n_grains} grains of {len(info)} shapes (<= {max_uses} uses each)"
        integr = "fix integr all multisphere"
        dumps = _body_dumps(every)
        final_cols = "id type mol x y z radius"
        group_line = ""
    deck = f"""# Angle of repose, {title} (Zhang et al. 2023, section 2.3)
# generated by lbmdem.experiments.decks.repose_deck: {what}
shell mkdir post
atom_style sphere
atom_modify map array sort 0 0
boundary f f f
newton off
communicate single vel yes
processors * * 1
units si

region domain block {-L:g} {L:g} {-L:g} {L:g} {-0.01:g} {z_ins_hi + 0.005:g} units box
create_box 2 domain
neighbor {0.5 * d_mean:g} bin
neigh_modify delay 0

# type 1 grains, type 2 the table's roughness spheres (frozen: no integrator acts on them)
{_materials(2, c)}
timestep {dt:g}
fix gravi all gravity {G:g} vector 0.0 0.0 -1.0

# rough table: square lattice of spheres (spacing = diameter) on a disk
lattice sc {2 * table_sphere_r:g}
region table cylinder z 0 0 {table_radius:g} {-table_sphere_r * 1.01:g} {table_sphere_r * 0.99:g} units box
create_atoms 2 region table
set type 2 diameter {2 * table_sphere_r:g}
set type 2 density {RHO_S:g}
group table type 2
{group_line}
{tblock}

{integr}
thermo_style custom step atoms ke cpu
thermo {thermo_every}
thermo_modify lost ignore norm no
run 1
{dumps}
{stages}
run {steps_settle}
write_dump all custom post/final.dump {final_cols}
"""
    inp = folder / "in.repose"
    inp.write_text(deck)
    dump_globs = {"atoms": "post/atoms.*.dump", "final": "post/final.dump"}
    if not spheres:
        dump_globs["bodies"] = "post/bodies.*.dump"
    meta: dict[str, object] = {"experiment": "repose", "n_grains": n_grains, "table_radius": table_radius,
                               "templates": info, "contact_time": tc, "pour_time": pour_time,
                               "settle_time": settle_time, "table_sphere_r": table_sphere_r, "d_mean": d_mean,
                               "spheres": spheres, "rho_s": rho_s,
                               "solid_volume": sum(float(t["volume"]) * int(t["count"])  # type: ignore[arg-type]
                                                   for t in info)}
    d = Deck(folder, inp, 1 + steps_pour + steps_settle, dt, dump_globs, meta)
    d.write_meta()
    return d


# fix lbm/fluid's default TRT magic parameter (Ginzburg et al. 2008: bounce-back exact for Poiseuille); decks
# write `magic` only when it differs
TRT_MAGIC = 3.0 / 16.0


@dataclass
class FluidSpec:
    """Keywords of ``fix lbm/fluid`` and ``fix lbm/couple`` (see docs/fix_lbm_fluid.md, docs/coupling.md)."""

    dx: float = 0.5e-3
    nu: float = NU
    rho: float = RHO_F
    u_max: float = 0.5  # expected largest speed (m/s), sets dt_lbm through the Mach number
    mach: float = 0.1
    smagorinsky: float = 0.1  # Smagorinsky Cs (the paper uses LES; 0 = off)
    shrink: float = 0.0  # Sk
    interpolation: str = "bouzidi"  # lbm/couple link rule: "bouzidi" (the paper) or "simple" (half-way bounce-back)
    # bulk relaxation time (lattice units) of Dellar (2001); 0 = the collision's own bulk viscosity (2/3) nu.
    # 1.0 damps the sound waves that otherwise feed the contact instability of light particles (docs/coupling.md)
    bulk_tau: float = 0.0
    # lbm/couple mass_conserving: Bouzidi links that conserve mass (docs/coupling.md, "Limitations"): False / "no",
    # True / "yes" (each link node's rest population takes its excess) or "global" (the whole fluid takes it)
    mass_conserving: bool | str = False
    # population storage of fix lbm/fluid: "double" (the fix's default) or "single" (float storage and
    # arithmetic, 1.7-2.2x faster; settling and drag equal to 1e-5, docs/lbm_core.md "Precision")
    precision: str = "double"
    # fix lbm/fluid collision: "trt" (the fix's default, Lambda 3/16) or "bgk"
    collision: str = "trt"
    # TRT magic parameter of fix lbm/fluid (TRT_MAGIC = the fix's default)
    magic: float = TRT_MAGIC
    # lbm/couple geometry_tolerance (dx): bodies keep their solid nodes and links until they move this far
    # (docs/coupling.md, "Geometry cache"); None = the fix's default (0.1), 0 = rebuild every body every step
    geometry_tolerance: float | None = None
    vtk_every: int = 0
    profile_every: int = 0

    def dt_lbm(self, dem_dt: float) -> float:
        """dt_lbm as fix lbm/fluid derives it from ``u_max ... ma``: the largest whole number of DEM steps
        not above the target (docs/fix_lbm_fluid.md, "Time step and sub-cycling")."""
        target = self.mach * (1.0 / 3.0) ** 0.5 * self.dx / self.u_max
        return max(int(math.floor(target / dem_dt * (1.0 + 1e-12))), 1) * dem_dt

    def bulk_viscosity(self, dem_dt: float) -> float:
        """Kinematic bulk viscosity [m^2/s] that gives ``bulk_tau``: nu_b = (2/9)(bulk_tau - 1/2) dx^2 / dt_lbm."""
        return 2.0 / 9.0 * (self.bulk_tau - 0.5) * self.dx**2 / self.dt_lbm(dem_dt)

    def fluid_fix(self, boundaries: str, gravity: str = "", dem_dt: float | None = None) -> str:
        parts = [f"fix lbm all lbm/fluid dx {self.dx:.10g} nu {self.nu:g} rho {self.rho:g}",
                 f"u_max {self.u_max:g} ma {self.mach:g}", boundaries]
        if self.smagorinsky > 0:
            parts.append(f"Cs {self.smagorinsky:g}")
        if self.bulk_tau > 0:
            if dem_dt is None:
                raise ValueError("FluidSpec.fluid_fix: bulk_tau needs the DEM time step (dem_dt)")
            parts.append(f"bulk_viscosity {self.bulk_viscosity(dem_dt):.6g}")
        if gravity:
            parts.append(gravity)
        if self.precision != "double":
            parts.append(f"precision {self.precision}")
        if self.collision != "trt":
            parts.append(f"collision {self.collision}")
        elif self.magic != TRT_MAGIC:
            parts.append(f"magic {self.magic:g}")
        if self.vtk_every:
            parts.append(f"vtk {self.vtk_every} post/fluid")
        if self.profile_every:
            parts.append(f"profile {self.profile_every} post/profile.txt z")
        return " &\n    ".join(parts)

    def couple_fix(self) -> str:
        extra = "" if self.interpolation == "bouzidi" else f" interpolation {self.interpolation}"
        mode = mass_conserving_keyword(self.mass_conserving)
        if mode != "no" and self.interpolation == "bouzidi":
            extra += f" mass_conserving {mode}"
        if self.geometry_tolerance is not None:
            extra += f" geometry_tolerance {self.geometry_tolerance:g}"
        return f"fix couple all lbm/couple fluid lbm shrink {self.shrink:g} buoyancy yes{extra}"


def mass_conserving_keyword(value: bool | str) -> str:
    """lbm/couple's ``mass_conserving`` word for a FluidSpec / scales.py value: False / "no", True / "yes",
    "global"."""
    return {True: "yes", False: "no", "yes": "yes", "no": "no", "global": "global"}[value]


def check_lattice(lengths: Sequence[float], dx: float, what: str) -> None:
    """fix lbm/fluid needs every box length to be a whole number of dx."""
    for name, L in zip("xyz", lengths):
        r = L / dx
        if abs(r - round(r)) > 1e-6 * max(r, 1.0):
            raise ValueError(f"{what}: box length in {name} ({L:g} m) is not a whole number of dx = {dx:g} m "
                             f"(ratio {r:.4f})")


def _dem_header(box: Sequence[float], boundary: str, n_types: int, contact: Contact, dt: float, neighbor: float,
                gravity: Sequence[float], restart: str | None = None, processors: str | None = None) -> str:
    """Header of a deck: atom style, processor grid (LIGGGHTS' choice unless given), box (or ``read_restart
    {restart}``), materials, time step, gravity."""
    x0, x1, y0, y1, z0, z1 = box
    g = math.sqrt(sum(v * v for v in gravity))
    gv = " ".join(f"{v / g:.10g}" for v in gravity)
    box_lines = (f"read_restart {restart}" if restart is not None else
                 f"region domain block {x0:.10g} {x1:.10g} {y0:.10g} {y1:.10g} {z0:.10g} {z1:.10g} units box\n"
                 f"create_box {n_types} domain")
    grid = f"processors {processors}\n" if processors else ""
    return f"""shell mkdir post
atom_style sphere
atom_modify map array sort 0 0
boundary {boundary}
newton off
communicate single vel yes
units si
{grid}{box_lines}
neighbor {neighbor:g} bin
neigh_modify delay 0
{_materials(n_types, contact)}
timestep {dt:g}
fix grav all gravity {g:g} vector {gv}"""


def settling_deck(folder: str | Path, entry: LibraryEntry, fluid: FluidSpec, box: Sequence[float] = (0.03, 0.03, 0.18),
                  release_height: float = 0.16, sim_time: float | None = None, dt: float | None = None,
                  dump_every_s: float = 1e-3, contact: Contact | None = None, seed: int = 1) -> Deck:
    """One grain released from rest in still water (paper 2.3): periodic sides, no-slip top and bottom."""
    folder = Path(folder)
    (folder / "post").mkdir(parents=True, exist_ok=True)
    c = contact or Contact()
    Lx, Ly, Lz = box
    check_lattice(box, fluid.dx, "settling deck")
    t = entry.template
    mass = float(t.volume) * RHO_S
    if dt is None:
        dt = float(f"{min(contact_time(mass, c.kn) / 25, 2e-5):.2g}")
    if sim_time is None:
        sim_time = (release_height - 0.02) / 0.2  # slower than any grain of interest
    steps = int(math.ceil(sim_time / dt))
    every = max(int(round(dump_every_s / dt)), 1)
    tblock, info = _templates_block(folder, [entry], [(0, 1)], ntry=200000)
    s = run_seeds(49979687, seed, 1)
    r = 0.25 * float(t.d_o)
    deck = f"""# Settling of one multisphere grain in still water (Zhang et al. 2023, section 2.3)
# grain {entry.name}: d_o = {float(t.d_o) * 1e3:.3f} mm, S_f = {entry.S_f:.3f}; dx = {fluid.dx * 1e3:g} mm, Sk = {fluid.shrink:g}
{_dem_header((-Lx / 2, Lx / 2, -Ly / 2, Ly / 2, 0.0, Lz), "p p f", 1, c, dt, 0.25 * float(t.d_o), (0, 0, -G))}
fix floor all wall/gran model hooke/stiffness tangential history primitive type 1 zplane 0.0 absolute_damping on
fix lid all wall/gran model hooke/stiffness tangential history primitive type 1 zplane {Lz:g} absolute_damping on

{fluid.fluid_fix("boundary x periodic boundary y periodic boundary z noslip", dem_dt=dt)}

{tblock}
region release block {-r:g} {r:g} {-r:g} {r:g} {release_height - r:g} {release_height + r:g} units box
fix ins all insert/pack seed {s[0]} distributiontemplate pdd vel constant 0. 0. 0. orientation random &
    insert_every once overlapcheck yes all_in no region release particles_in_region 1 ntry_mc 10000
fix integr all multisphere
{fluid.couple_fix()}
thermo_style custom step atoms ke cpu
thermo {every * 10}
run 1
{_body_dumps(every)}
run {steps}
"""
    inp = folder / "in.settling"
    inp.write_text(deck)
    d = Deck(folder, inp, steps + 1, dt, {"atoms": "post/atoms.*.dump", "bodies": "post/bodies.*.dump"},
             {"experiment": "settling", "grain": entry.name, "d_o": t.d_o, "S_f": entry.S_f, "volume": t.volume,
              "dx": fluid.dx, "Sk": fluid.shrink, "box": list(box), "release_height": release_height,
              "templates": info, "lattice_nodes": int(round(Lx / fluid.dx) * round(Ly / fluid.dx) * round(Lz / fluid.dx)),
              "sim_time": sim_time})
    d.write_meta()
    return d


def flume_walls(W: float, H: float) -> str:
    """The flume's four granular walls: side walls at y = 0 and W, floor, lid at z = H."""
    return "\n".join(f"fix {name} all wall/gran model hooke/stiffness tangential history primitive type 1 {plane} "
                      "absolute_damping on" for name, plane in (("side0", "yplane 0.0"), ("side1", f"yplane {W:g}"),
                                                                ("floor", "zplane 0.0"), ("lid", f"zplane {H:g}")))


# Ranks split the flume along its length only: LIGGGHTS' own choice for 2 ranks cuts the height
# (the smaller cut), which puts the whole bed, its grains and links on one rank.
FLUME_PROCESSORS = "* 1 1"
# DEM neighbour skin of the flume decks, in mean grain diameters. LIGGGHTS rebuilds the lists when an
# atom has moved half of it (neigh_modify delay 0, check yes), so it changes no contact, only the cost:
# on the bench bed of 1000 grains (20 000 spheres, 2 ranks) 0.25 d kept 7.2 neighbours per sphere and
# cost 1.01 s per 1000 DEM steps, 0.1 d 1.8 and 0.67 s (docs/performance.md, "The coupled flume step").
FLUME_SKIN = 0.1
# Slip length of the side walls' Navier rule, in lattice spacings: the paper's wall rule (Zhang et al. 2022)
# gives no value. 1.0 and 1.5 dx gave the S = 0.073 bed the same share of the drive (13 %; eq. 7 assumes
# 17 %) and the clear water the same speed, as the rule's slip velocity saturates in b (lbm_boundary.h:
# b / (3 + 8 b) of 9 u1 - u2); docs/experiments.md, "Where the drive goes". So 0.5 dx stays.
FLUME_NAVIER_SLIP_DX = 0.5


def check_navier_slip(b: float, W: float) -> None:
    """The side walls' slip length b [m] must lie in [0, W/2] (ValueError naming the range otherwise)."""
    if not 0.0 <= b <= 0.5 * W:
        raise ValueError(f"navier_slip {b:g} m: the side walls' slip length must lie in [0, W/2 = {0.5 * W:g}] m")


def flume_deck(folder: str | Path, library: Sequence[LibraryEntry], fluid: FluidSpec, slope: float,
               n_grains: int = 1000, L: float = 0.12, W: float = 10.5e-3, H: float = 0.15, max_uses: int = 2,
               sim_time: float = 40.0, dt: float | None = None, navier_slip: float | None = None,
               dump_body_every_s: float = 0.01, dump_atom_every_s: float = 1.0, contact: Contact | None = None,
               seed: int = 1, sphere_diameter: float | None = None, rho_s: float = RHO_S,
               checkpoint_every_s: float = 0.5) -> Deck:
    """Narrow periodic flume (paper 3.1) driven by the downslope component of the tilted gravity.

    slope S = tan(theta): gravity = g (sin theta, 0, -cos theta).  Grains start
    spread through the domain at rest in still water.  ``sphere_diameter``
    replaces the library by glass spheres of that diameter (reference flume).

    Once the grains are in, the main run writes a restart file (fluid and coupling included) every
    ``checkpoint_every_s`` of simulated time into ``restart/flume.<step>.restart``; ``in.resume``
    continues the run from one of them (``-var restart_file FILE -var resume_tag STEP``;
    ``lbmdem experiments flume --resume FOLDER`` picks the newest complete one).
    """
    folder = Path(folder)
    (folder / "post").mkdir(parents=True, exist_ok=True)
    c = contact or Contact()
    check_lattice((L, W, H), fluid.dx, "flume deck")
    theta = math.atan(slope)
    gvec = (G * math.sin(theta), 0.0, -G * math.cos(theta))
    spheres = sphere_diameter is not None
    batches, info, mass, d_mean, n_spheres_total = _particles(folder, library, n_grains, max_uses, seed,
                                                              sphere_diameter, rho_s, 200000)
    if dt is None:
        dt = float(f"{min(contact_time(mass, c.kn) / 25, 2e-5):.2g}")
    steps = int(math.ceil(sim_time / dt))
    b = navier_slip if navier_slip is not None else float(f"{FLUME_NAVIER_SLIP_DX * fluid.dx:.6g}")
    check_navier_slip(b, W)
    s = run_seeds(67867967, seed, max(len(batches), 1))
    eb = max(int(round(dump_body_every_s / dt)), 1)
    ea = eb * max(int(round(dump_atom_every_s / dump_body_every_s)), 1)  # sphere dumps coincide with body dumps
    props = [("cid", "id_multisphere", 1), ("ctype", "clumptype", 1), ("cx", "xcm", 3), ("cv", "vcm", 3),
             ("cq", "quat", 4), ("cw", "omega", 3), ("cf", "fcm", 3), ("cm", "masstotal", 1)]
    cols = []
    for cc, _, n in props:
        cols += [f"c_{cc}"] if n == 1 else [f"c_{cc}[{i}]" for i in range(1, n + 1)]
    if spheres:  # per-atom computes with the body dump's column names (no orientation)
        scols = [c_ for c_ in cols if not c_.startswith(("c_cq", "c_cm"))]
        dumps = "\n".join([f"compute {cc} all property/atom {p}" for cc, p in SPHERE_BODY_PROPS] + [
            f"dump dbody all custom {eb} post/bodies.*.dump {' '.join(scols)}",
            f"dump datom all custom {ea} post/atoms.*.dump id type x y z vx vy vz fx fy fz radius",
            "dump_modify datom sort id"])
    else:
        dumps = "\n".join([f"compute {cc} all multisphere property {p}" for cc, p, _ in props] + [
            f"dump dbody all local {eb} post/bodies.*.dump {' '.join(cols)}",
            f"dump datom all custom {ea} post/atoms.*.dump id type mol x y z vx vy vz fx fy fz radius",
            "dump_modify datom sort id"])
    orient = "" if spheres else " orientation random"
    integrate = "fix integr all nve/sphere" if spheres else "fix integr all multisphere"
    fl = FluidSpec(**{**asdict(fluid)})
    if not fl.profile_every:  # in LBM steps: about every 0.1 s
        fl.profile_every = max(int(round(0.1 / fl.dt_lbm(dt))), 1)
    fill_every = max(int(round(0.05 / dt)), 1)
    fill_passes = steps // fill_every - 1  # the fill loops never run past the end of the run
    nb = len(batches)

    def insert(b: int) -> str:
        cum = sum(n for _, _, n in batches[:b + 1])  # particles_in_region counts the grains already in
        return (f"fix ins all insert/pack seed {s[b]} distributiontemplate pdd vel constant 0. 0. 0.{orient} &\n"
                f"    insert_every {fill_every} overlapcheck yes all_in yes region fill particles_in_region {cum} &\n"
                f"    ntry_mc 100000")

    def fill_loop(b: int) -> str:
        """Refill every fill_every steps until batch b's grains are in, then its insertion fix, its
        distribution and templates go (left in place, insert/pack tops the region up whenever a body's
        centre is momentarily outside it, e.g. across the periodic seam; the templates would cost their
        init at every run)."""
        tag = "" if nb == 1 else str(b + 1)
        passes = fill_passes // nb if nb == 1 else max(fill_passes // nb, 1)
        done = _unfix(["ins"] + (batches[b][1] if nb > 1 else []))
        if passes < 1:
            return f"{done}\n"
        return f"""variable fill_pass{tag} loop {passes}
label fill_loop{tag}
if "${{n_inserted}} >= {batches[b][2]}" then "jump SELF fill_done{tag}"
run {fill_every}
next fill_pass{tag}
jump SELF fill_loop{tag}
label fill_done{tag}
{done}
"""

    fill = ("# insert/pack refills the domain every 0.05 s while the first grains settle (a narrow channel does not\n"
            "# take 1000 bounding spheres at once); then it goes\nvariable n_inserted equal f_ins[1]\n" + fill_loop(0))
    for k in range(1, nb):
        fill += f"# template batch {k + 1} of {nb}\n{batches[k][0]}\n{insert(k)}\n{fill_loop(k)}"
    what = f"glass spheres (d = {d_mean:g} m)" if spheres else "multisphere gravel"
    walls = flume_walls(W, H)
    fluid_fix = fl.fluid_fix(f"boundary x periodic boundary y navier {b:g} boundary zlo noslip boundary zhi freeslip",
                             "gravity_from grav downslope x", dem_dt=dt)
    checkpoint = ""
    ck = 0
    if checkpoint_every_s > 0:
        every_lbm = max(int(round(fl.dt_lbm(dt) / dt)), 1)  # a restart at an LBM step
        ck = max(int(round(checkpoint_every_s / dt / every_lbm)), 1) * every_lbm
        checkpoint = (f"# a restart file every {ck} steps ({ck * dt:g} s): in.resume continues from any of them\n"
                      f"shell mkdir restart\nrestart {ck} restart/flume.*.restart\n")
    deck = f"""# Flume: bedload transport of {what} (Zhang et al. 2023, section 3.1)
# S = {slope:g}, {n_grains} grains, L = {L:g} m, W = {W:g} m, H = {H:g} m, dx = {fluid.dx:g} m, Sk = {fluid.shrink:g}
{_dem_header((0.0, L, 0.0, W, 0.0, H), "p f f", 1, c, dt, FLUME_SKIN * d_mean, gvec, processors=FLUME_PROCESSORS)}
{walls}

{fluid_fix}

{"# template batch 1 of " + str(nb) + chr(10) if nb > 1 else ""}{batches[0][0]}
region fill block 0 {L:g} 0 {W:g} 0 {H:g} units box
{insert(0)}
{integrate}
{fl.couple_fix()}
# largest fluid speed [m/s] and Mach number (docs/fix_lbm_fluid.md, "Output info"): the guard stops at 0.3
thermo_style custom step atoms ke cpu f_lbm[5] f_lbm[6]
thermo {max(eb * 10, 1)}
run 1
{dumps}
{fill}{checkpoint}run {steps + 1} upto
"""
    inp = folder / "in.flume"
    inp.write_text(deck)
    # the same run continued from a restart file of its main part (every fix with its ID, so that
    # LIGGGHTS hands each its restart state; new profile file, the dumps carry their step)
    fluid_resume = fluid_fix.replace("post/profile.txt", "post/profile.${resume_tag}.txt")
    resume = f"""# Continues in.flume from one of its restart files:
#   liggghts_lbm -in in.resume -var restart_file restart/flume.STEP.restart -var resume_tag STEP
# (lbmdem experiments flume --resume FOLDER picks the newest complete one)
{_dem_header((0.0, L, 0.0, W, 0.0, H), "p f f", 1, c, dt, FLUME_SKIN * d_mean, gvec, restart="${restart_file}",
             processors=FLUME_PROCESSORS)}
{walls}

{fluid_resume}

{integrate}
{fl.couple_fix()}
# largest fluid speed [m/s] and Mach number (docs/fix_lbm_fluid.md, "Output info"): the guard stops at 0.3
thermo_style custom step atoms ke cpu f_lbm[5] f_lbm[6]
thermo {max(eb * 10, 1)}
{dumps}
{checkpoint}run {steps + 1} upto
"""
    (folder / "in.resume").write_text(resume)
    nodes = int(round(L / fluid.dx) * round(W / fluid.dx) * round(H / fluid.dx))  # fix lbm/fluid: box / dx per axis
    d = Deck(folder, inp, steps + 1, dt, {"atoms": "post/atoms.*.dump", "bodies": "post/bodies.*.dump",
                                          "profile": "post/profile.txt"},
             {"experiment": "flume", "slope": slope, "n_grains": n_grains, "L": L, "W": W, "H": H, "dx": fluid.dx,
              "Sk": fluid.shrink, "templates": info, "d_mean": d_mean, "sim_time": sim_time, "lattice_nodes": nodes,
              "navier_slip": b, "rho_s": rho_s, "spheres": sphere_diameter is not None,
              "n_spheres_total": n_spheres_total, "resume": "in.resume",
              "checkpoint_every_steps": ck})
    d.write_meta()
    return d
