"""End-to-end tests of `fix lbm/couple` through the built liggghts_lbm executable.

Deck: tests/decks/coupling/settle.in (string.Template), one body settling from
rest in a closed box of viscous fluid (Re ~ 0.3). Covers: force balance at
terminal velocity with the analytic buoyancy, a fix multisphere body whose
union equals one sphere against that sphere, MPI 1/2/4 equality with the body
straddling the ranks (plain sphere and multisphere), shrink Sk (fluid view
only, DEM volume/buoyancy unchanged), buoyancy no, per-atom dump output and the
input guards. The settling tests against drag correlations are in
test_coupling_settling.py (slow).
"""

from __future__ import annotations

import math
import os
import shutil
import string
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lbmdem.analysis.thermo import last_table

pytestmark = pytest.mark.liggghts

DECKS = Path(__file__).resolve().parents[1] / "decks" / "coupling"
MPIRUN = shutil.which("mpirun")

RHO_F, RHO_P, NU, G = 1000.0, 1100.0, 1e-4, 9.81
R = 0.0025  # sphere radius [m]
CENTRE = (0.008, 0.008, 0.024)
VOL = 4.0 / 3.0 * math.pi * R**3

FLUID = "dx 0.0005 nu 1e-4 rho 1000 dt_lbm 2.5e-4 boundary x noslip boundary y noslip boundary z noslip"

# Thermo columns of settle.in: step time z vz, then f_cpl[1..12], f_cpl[14..17].
COL = dict(step=0, t=1, z=2, vz=3, fx=4, fy=5, fz=6, tx=7, ty=8, tz=9, links=10, fallbacks=11, solid=12,
           uncovered=13, covered=14, dmass=15, bx=16, by=17, bz=18, bodies=19)


def sphere_body(diameter=2 * R, density=RHO_P):
    return (f"create_atoms 1 single {CENTRE[0]} {CENTRE[1]} {CENTRE[2]} units box\n"
            f"set atom 1 diameter {diameter} density {density}")


def multisphere_body(spheres: str, n: int, density=RHO_P, half_width=1e-8):
    """One fix multisphere body inserted (at DEM step 1) with its insertion
    point within half_width [m] of CENTRE; spheres = 'x y z r ...' in the body frame."""
    c = CENTRE
    e = half_width
    return (f"fix pts all particletemplate/multisphere 15485863 atom_type 1 density constant {density} "
            f"nspheres {n} ntry 1000000 spheres {spheres} type 1\n"
            "fix pdd all particledistribution/discrete 15485867 1 pts 1.0\n"
            f"region ins block {c[0]-e} {c[0]+e} {c[1]-e} {c[1]+e} {c[2]-e} {c[2]+e} units box volume_limit 1e-30\n"
            "fix ins all insert/pack seed 32452843 distributiontemplate pdd insert_every once overlapcheck no "
            "all_in no particles_in_region 1 region ins")


# A sphere of radius R written as the union of itself and two spheres nested inside it.
NESTED_UNION = f"0 0 0 {R}  0.001 0 0 0.0015  -0.0005 0.0005 0 0.0017"


def write_deck(tmp_path: Path, name: str, multisphere=False, body=None, couple="shrink 0 buoyancy yes",
               run=4000, thermo=200, processors="* * *", post="", fluid=FLUID) -> Path:
    if body is None:
        body = multisphere_body(NESTED_UNION, 3) if multisphere else sphere_body()
    # multisphere: the body is inserted at DEM step 1; run one step before the
    # thermo variables refer to its atoms.
    integrate = ("fix ms all multisphere allow_group_and_set yes\nrun 1" if multisphere
                 else "fix nve all nve/sphere")
    subs = dict(boundary="f f f", commcut="0.004", processors=processors, box="0 0.016 0 0.016 0 0.032",
                skin="0.001", timestep="2.5e-5", g=str(G), body=body, fluid=fluid, couple=couple,
                integrate=integrate, track="variable vz equal vz[1]\nvariable zz equal z[1]",
                thermo_cols="v_zz v_vz", thermo=str(thermo), run=str(run))
    text = string.Template((DECKS / "settle.in").read_text()).substitute(subs) + post
    path = tmp_path / name
    path.write_text(text)
    return path


def run(exe: Path, deck: Path, np_: int = 1, check: bool = True, timeout: float = 300):
    cmd = [str(exe), "-in", deck.name, "-log", deck.stem + ".log"]
    env = dict(os.environ)
    if np_ > 1:
        if MPIRUN is None:
            pytest.skip("mpirun not installed")
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   OMPI_MCA_rmaps_base_oversubscribe="1")
        cmd = [MPIRUN, "-np", str(np_), "--oversubscribe"] + cmd
    proc = subprocess.run(cmd, cwd=deck.parent, capture_output=True, text=True, errors="replace",
                          timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n"
                             f"{proc.stderr[-2000:]}")
    return proc


def thermo(text: str) -> np.ndarray:
    """The last run's thermo rows (lbmdem.analysis.thermo.last_table: rows as wide as the header; warnings
    and the line of freed memory LIGGGHTS 3.8's error handler may print after an ERROR line are skipped)."""
    return last_table(text)[1]


def run_thermo(exe, deck, np_=1, timeout: float = 300):
    proc = run(exe, deck, np_, timeout=timeout)
    t = thermo(proc.stdout)
    assert t.size, proc.stdout[-3000:]
    return t


# --------------------------------------------------------------------------


def settling_speed(t: np.ndarray, lo: float, hi: float) -> float:
    """Mean settling speed from the slope of z(t) between fractions lo..hi of
    the run (the instantaneous velocity carries the node-conversion impulses)."""
    n = len(t)
    sl = slice(int(lo * n), int(hi * n))
    return -np.polyfit(t[sl, COL["t"]], t[sl, COL["z"]], 1)[0]


def test_settling_sphere_force_balance_and_buoyancy(liggghts_lbm, tmp_path):
    t = run_thermo(liggghts_lbm, write_deck(tmp_path, "sphere.in", thermo=10))
    last = t[-1]
    n = len(t)
    weight_minus_buoyancy = (RHO_P - RHO_F) * VOL * G
    # analytic buoyancy: -rho_f V (g - g_fluid), g_fluid = 0 (still water), full buoyancy
    assert last[COL["bz"]] == pytest.approx(RHO_F * VOL * G, rel=1e-9)
    assert last[COL["bx"]] == 0 and last[COL["by"]] == 0
    # near terminal velocity: the hydrodynamic force, averaged over the last
    # quarter (one value per LBM step), balances the submerged weight
    fz = t[3 * n // 4:, COL["fz"]]
    assert np.mean(fz) == pytest.approx(weight_minus_buoyancy, rel=0.03)
    assert abs(np.mean(t[3 * n // 4:, COL["fx"]])) < 1e-3 * np.mean(fz)
    # close to terminal: third and fourth quarter within 6 % (the sphere starts
    # 1.6 d below the lid and still speeds up slightly as it leaves it)
    u3, u4 = settling_speed(t, 0.5, 0.75), settling_speed(t, 0.75, 1.0)
    assert u4 > 0 and u4 == pytest.approx(u3, rel=0.06)
    assert last[COL["links"]] > 1000 and last[COL["bodies"]] == 1
    # solid nodes ~ volume of the sphere in lattice cells (r = 5 dx)
    assert last[COL["solid"]] == pytest.approx(4 / 3 * math.pi * 5**3, rel=0.1)


def test_multisphere_union_equal_to_sphere_settles_like_the_sphere(liggghts_lbm, tmp_path):
    ts = run_thermo(liggghts_lbm, write_deck(tmp_path, "sphere.in", run=3000, thermo=50))
    tm = run_thermo(liggghts_lbm, write_deck(tmp_path, "ms.in", multisphere=True, run=3000, thermo=50))
    vs, vm = settling_speed(ts, 0.6, 1.0), settling_speed(tm, 0.6, 1.0)
    assert vm == pytest.approx(vs, rel=0.01)
    # buoyancy from the body's DEM volume (Monte Carlo volume of the template)
    assert tm[-1, COL["bz"]] == pytest.approx(ts[-1, COL["bz"]], rel=2e-3)
    # the union is a sphere: no lateral force or torque beyond round-off level
    assert abs(tm[-1, COL["fx"]]) < 1e-3 * tm[-1, COL["fz"]]
    assert abs(tm[-1, COL["tx"]]) < 1e-3 * tm[-1, COL["fz"]] * R


# An asymmetric three-sphere body (force and torque in all components).
ASYMMETRIC_BODY = "0 0 0 0.002  0.0018 0.0006 0 0.0014  -0.0012 -0.0008 0.0008 0.0012"


def restart_deck(tmp_path: Path, name: str, restart: Path, processors: str, run: int, thermo: int,
                 couple: str = "shrink 0 buoyancy yes") -> Path:
    """Continue a written restart (body already inserted) with fluid + coupling."""
    text = "\n".join([
        "units si", "atom_style sphere", "atom_modify map array sort 0 0", "boundary f f f", "newton off",
        "communicate single vel yes cutoff 0.004", f"processors {processors}", f"read_restart {restart}",
        "neighbor 0.001 bin", "neigh_modify delay 0",
        "fix m1 all property/global youngsModulus peratomtype 5.e6",
        "fix m2 all property/global poissonsRatio peratomtype 0.3",
        "fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5",
        "fix m4 all property/global coefficientFriction peratomtypepair 1 0.5",
        "pair_style gran model hertz tangential history", "pair_coeff * *", "timestep 2.5e-5",
        f"fix grav all gravity {G} vector 0 0 -1", f"fix fl all lbm/fluid {FLUID}",
        f"fix cpl all lbm/couple fluid fl {couple}",
        "fix ms all multisphere allow_group_and_set yes", "variable t equal time",
        "variable vz equal vz[1]", "variable zz equal z[1]",
        "thermo_style custom step v_t v_zz v_vz " + " ".join(f"f_cpl[{k}]" for k in list(range(1, 13)) + [14, 15, 16, 17]),
        "thermo_modify format float %.12g norm no lost ignore", f"thermo {thermo}", f"run {run}", ""])
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("multisphere,precision,couple",
                         [(False, "double", None), (True, "double", None), (False, "single", None),
                          (True, "double", "shrink 0 buoyancy yes mass_conserving global")],
                         ids=["sphere", "multisphere", "sphere_single_precision", "multisphere_mass_global"])
def test_mpi_1_2_4_ranks_agree_with_body_straddling_ranks(liggghts_lbm, tmp_path, multisphere, precision, couple):
    # the body sits on the centre of the box: it straddles the x split (2 ranks)
    # and the x and y splits (4 ranks).
    restart = None
    if multisphere:
        # LIGGGHTS inserts a multisphere body at a position (< 1e-8 m apart) that
        # depends on the rank count (per-rank random candidates), so the body is
        # inserted once on 1 rank and every rank count continues that restart.
        d = tmp_path / "insert"
        d.mkdir()
        run(liggghts_lbm, write_deck(d, "insert.in", multisphere=True,
                                     body=multisphere_body(ASYMMETRIC_BODY, 3, half_width=2e-4), run=0,
                                     thermo=1, post="write_restart body.restart\n"))
        restart = d / "body.restart"
    res = {}
    for np_, procs in [(1, "1 1 1"), (2, "2 1 1"), (4, "2 2 1")]:
        d = tmp_path / f"np{np_}"
        d.mkdir()
        deck = (restart_deck(d, "deck.in", restart, procs, run=1000, thermo=250,
                             **({"couple": couple} if couple else {})) if multisphere else
                write_deck(d, "deck.in", run=1000, thermo=250, processors=procs,
                           fluid=FLUID + ("" if precision == "double" else f" precision {precision}")))
        res[np_] = run_thermo(liggghts_lbm, deck, np_)
    # Refill acts on owned nodes only and a second halo exchange copies the
    # refilled values into the ghost layers, so 2 and 4 ranks agree with 1 rank
    # to round-off (measured at 1000 steps, plain sphere: z 3e-16, vz 2e-13,
    # fz 2e-12 relative; multisphere body from the common restart: z, vz equal
    # to the 12 printed digits, fz 1e-12; the force differs by the order of the
    # reductions over ranks; the thermo prints 12 digits).
    tol = 1e-10
    keys = ("z", "vz", "fx", "fy", "fz", "tx", "ty", "tz") if multisphere else ("z", "vz", "fz")
    for np_ in (2, 4):
        for key in keys:
            a, b = res[1][:, COL[key]], res[np_][:, COL[key]]
            # force and torque components: relative to the largest force resp. torque
            scale = {"f": max(np.max(np.abs(res[1][:, COL[k]])) for k in ("fx", "fy", "fz")),
                     "t": max(np.max(np.abs(res[1][:, COL[k]])) for k in ("tx", "ty", "tz"))}.get(
                         key[0], np.max(np.abs(a)))
            np.testing.assert_allclose(b, a, rtol=tol, atol=tol * scale, err_msg=f"{key} np={np_}")
        # each link counted once
        np.testing.assert_array_equal(res[np_][:, COL["links"]], res[1][:, COL["links"]])
    if multisphere:  # the asymmetric body does feel a torque
        assert np.max(np.abs(res[1][1:, COL["tx"]])) + np.max(np.abs(res[1][1:, COL["ty"]])) > 0


@pytest.mark.parametrize("tolerance", [0.0, 0.1])
def test_restart_continues_the_coupled_run(liggghts_lbm, tmp_path, tolerance):
    """400 LBM steps straight == 200 steps, write_restart, read_restart, 200
    steps (on 2 ranks): the fluid populations (fix lbm/fluid), the held and
    previous-step forces, the solid nodes as last flagged and the geometry
    cache (which bodies hold cached links, built at which xcm; fix lbm/couple)
    are in the restart file, so the continued run repeats the straight one
    bitwise (to the 12 printed digits) with and without the cache
    (docs/coupling.md, "Restart")."""
    couple = f"shrink 0 buoyancy yes geometry_tolerance {tolerance:g}"
    d = tmp_path / "insert"
    d.mkdir()
    run(liggghts_lbm, write_deck(d, "insert.in", multisphere=True,
                                 body=multisphere_body(ASYMMETRIC_BODY, 3, half_width=2e-4), run=0,
                                 thermo=1, post="write_restart body.restart\n"))
    straight = run_thermo(liggghts_lbm, restart_deck(d, "straight.in", d / "body.restart", "1 1 1", 4000, 500,
                                                     couple))
    first = restart_deck(d, "first.in", d / "body.restart", "1 1 1", 2000, 500, couple)
    first.write_text(first.read_text() + "write_restart mid.restart\n")
    run(liggghts_lbm, first)
    cont = run_thermo(liggghts_lbm, restart_deck(d, "cont.in", d / "mid.restart", "2 1 1", 2000, 500, couple),
                      np_=2)
    rows = {int(r[0]): r for r in straight}
    common = [r for r in cont if int(r[0]) in rows]  # steps 2500, 3000, 3500, 4000, 4001
    assert len(common) >= 5 and int(common[-1][0]) == int(straight[-1, 0])
    for r in common:  # every printed row after the restart equals the straight run's
        ref = rows[int(r[0])]
        for key in ("z", "vz", "fx", "fy", "fz", "tx", "ty", "tz", "links", "uncovered", "covered"):
            # force/torque components relative to the largest one (2 ranks sum in another order)
            group = {"f": ("fx", "fy", "fz"), "t": ("tx", "ty", "tz")}.get(key[0], (key,))
            scale = max(max(abs(ref[COL[k]]) for k in group), 1e-30)
            bound = 1e-10 * scale
            assert abs(r[COL[key]] - ref[COL[key]]) <= bound, (key, int(r[0]), r[COL[key]], ref[COL[key]])


def test_shrink_only_changes_the_fluid_view(liggghts_lbm, tmp_path):
    t0 = run_thermo(liggghts_lbm, write_deck(tmp_path, "sk0.in", run=2000, thermo=50))
    t1 = run_thermo(liggghts_lbm, write_deck(tmp_path, "sk1.in", run=2000, thermo=50,
                                             couple="shrink 0.5 buoyancy yes"))
    # DEM volume (buoyancy) untouched by Sk
    assert t1[-1, COL["bz"]] == pytest.approx(t0[-1, COL["bz"]], rel=1e-12)
    # smaller solid seen by the fluid: fewer solid nodes, faster settling
    assert t1[-1, COL["solid"]] < t0[-1, COL["solid"]]
    assert t1[-1, COL["solid"]] == pytest.approx(4 / 3 * math.pi * 4.5**3, rel=0.1)
    assert settling_speed(t1, 0.5, 1.0) > 1.05 * settling_speed(t0, 0.5, 1.0)


def test_buoyancy_no_drops_the_analytic_term(liggghts_lbm, tmp_path):
    t0 = run_thermo(liggghts_lbm, write_deck(tmp_path, "b.in", run=1000, thermo=50))
    t1 = run_thermo(liggghts_lbm, write_deck(tmp_path, "nob.in", run=1000, thermo=50, couple="buoyancy no"))
    assert np.all(t1[:, COL["bz"]] == 0)
    # without buoyancy the sphere falls with its full weight: 11x the net force
    assert settling_speed(t1, 0.5, 1.0) > 3 * settling_speed(t0, 0.5, 1.0)


def test_per_atom_dump_has_force_and_torque(liggghts_lbm, tmp_path):
    post = ("dump d all custom 100 atoms.dump id f_cpl[1] f_cpl[2] f_cpl[3] f_cpl[4] f_cpl[5] f_cpl[6] "
            "f_cpl[7] f_cpl[8] f_cpl[9] f_cpl[10] f_cpl[11] f_cpl[12]\nrun 200\n")
    deck = write_deck(tmp_path, "dump.in", run=400, post=post)
    proc = run(liggghts_lbm, deck)
    lines = (tmp_path / "atoms.dump").read_text().splitlines()
    rows = [ln.split() for ln in lines if len(ln.split()) == 13 and ln.split()[0] == "1"]
    assert rows
    v = np.array(rows[-1], dtype=float)
    # column 3: total force added = hydrodynamic + buoyancy; column 9: hydrodynamic only
    assert v[3] == pytest.approx(v[9] + RHO_F * VOL * G, rel=1e-5)  # dump prints 6 digits
    assert v[9] > 0
    t = thermo(proc.stdout)
    assert t[-1, COL["fz"]] == pytest.approx(v[9], rel=1e-6)


@pytest.mark.parametrize("couple,msg", [
    ("shrink -1", "shrink expects a number >= 0"),
    ("refill foo", "refill expects eq or eq+neq"),
    ("bogus 1", "unknown keyword bogus"),
    ("buoyancy maybe", "expected yes or no"),
    ("mass_conserving local", "mass_conserving expects yes, no or global"),
])
def test_input_guards(liggghts_lbm, tmp_path, couple, msg):
    deck = write_deck(tmp_path, "bad.in", run=10, couple=couple)
    proc = run(liggghts_lbm, deck, check=False)
    assert proc.returncode != 0
    assert msg in proc.stdout + proc.stderr
