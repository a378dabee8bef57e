#!/usr/bin/env python3
"""Benchmark of the coupled LBM step on the paper's flume (Zhang et al. 2023, section 3.1).

The paper flume (240 x 21 x 300 nodes at dx = 0.5 mm, periodic in x, Navier side walls, no-slip
floor, free-slip lid, tilted gravity S = 0.05, TRT + LES + bulk viscosity, single precision, as the shipped
decks run; --precision double for the other)
with a packed bed of grains of the shipped library (multisphere_templates/) at rest on its floor.
The bed is prepared once by a dry DEM run until it is at rest (about 5 minutes for 1000 grains on 2
cores) and cached as a LIGGGHTS restart file; every configuration then reads it, adds fix lbm/fluid and
fix lbm/couple and times a few hundred LBM steps (the decks' DEM sub-steps each: 6 at u_max 1.2 m/s, ma 0.2) after a spin-up, against
the fluid alone on the same lattice in the same run (no lbm/couple, the bed still in the DEM).

    python3 benchmarks/bench_coupled_flume.py [--ranks 1 2] [--sk 0.7 0] [--cache-tol 0 0.5]
        [--grains 1000] [--steps 200] [--warmup 20] [--cache-dir build/bench_cache]

Prints a phase table (ms per LBM step) and one line per configuration:

    BENCH {"kind": "coupled_flume", "ranks": R, "grains": G, "sk": S, "links": L,
           "ms_per_lbm_step": T, "fluid_ms_per_lbm_step": F, "ratio": T/F, ...}
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "scripts"))

from lbmdem.experiments.decks import (FLUME_SKIN, Contact, FluidSpec, _dem_header, _templates_block,  # noqa: E402
                                      flume_walls, mass_conserving_keyword)
from lbmdem.experiments.scales import flume_u_max, params  # noqa: E402
from lbmdem.experiments.library import choose, filter_sizes, load_library, primes_above  # noqa: E402
from lbmdem.machine import cpu_model, isa  # noqa: E402

L, W, H = 0.12, 10.5e-3, 0.15  # the paper flume [m]
DX = 0.5e-3
SLOPE = 0.05
DT = 7.9e-6  # the shipped paper deck's DEM step
# the paper flume decks' fluid at this slope (scales.py): u_max, ma and the bulk viscosity of bulk_tau 1
_SPEC = FluidSpec(dx=DX, u_max=flume_u_max(params("paper", "flume"), SLOPE), mach=params("paper", "flume")["mach"],
                  bulk_tau=params("paper", "flume")["bulk_tau"])
EVERY = round(_SPEC.dt_lbm(DT) / DT)  # DEM steps per LBM step (6 at u_max 1.2 m/s, ma 0.2)
MASS_MODE = mass_conserving_keyword(params("paper", "flume")["mass_conserving"])  # the decks'

PREP_DT = 1e-5  # the dry bed preparation's DEM step (contact time of the smallest grain / 29)
BATCH = 60  # templates defined at a time (LIGGGHTS' template init grows like K^3, docs/templates.md)
SETTLED_TOP = 0.14  # m: the highest sphere centre (grains jam between the side walls), below the 0.15 m lid
SETTLED_KE = 1e-6  # J: the whole bed's kinetic energy at rest (grains slower than ~5 mm/s)


def gravity() -> tuple[float, float, float]:
    th = math.atan(SLOPE)
    return (9.81 * math.sin(th), 0.0, -9.81 * math.cos(th))


def bed_deck(folder: Path, n_grains: int, ranks: int, seed: int = 1) -> str:
    """Dry preparation of the bed: the grains are inserted at rest in stacked slabs of a tall box
    (one slab per batch of templates, so that LIGGGHTS' template init stays small), fall and
    settle under the flume's tilted gravity until the highest sphere is below SETTLED_TOP and the
    kinetic energy below SETTLED_KE, then the box is cut to the flume's height, the bed calms
    again and the state is written as a restart file. The ranks split the box along x."""
    lib = filter_sizes(load_library(REPO / "multisphere_templates"))  # as lbmdem experiments: sieved sizes
    picks = choose(lib, n_grains, 2, seed)
    n_batches = math.ceil(len(picks) / BATCH)
    slab = 0.07
    top = 0.07 + slab * n_batches
    seeds = primes_above(32452843 + seed, n_batches)
    blocks = []
    for b in range(n_batches):
        part = picks[b * BATCH:(b + 1) * BATCH]
        block, _ = _templates_block(folder, lib, part, seed0=15485863 + 7919 * b, ntry=100000)
        n_b = sum(n for _, n in part)
        z0 = 0.07 + slab * b
        blocks.append(f"""{block}
region slab{b} block 0 {L:g} 0 {W:g} {z0:g} {z0 + slab:g} units box
fix ins all insert/pack seed {seeds[b]} &
    distributiontemplate pdd vel constant 0. 0. 0. orientation random insert_every once overlapcheck yes &
    all_in yes region slab{b} particles_in_region {n_b} ntry_mc 100000
run 1
unfix ins
unfix pdd
""" + "\n".join(f"unfix pt{k}" for k in range(1, len(part) + 1)))
    return f"""# Dry bed preparation for benchmarks/bench_coupled_flume.py: {n_grains} grains of the shipped library
{_dem_header((0.0, L, 0.0, W, 0.0, top), "p f f", 1, Contact(), PREP_DT, 1.0e-3, gravity(),
             processors=f"{ranks} 1 1")}
{flume_walls(W, top)}
fix integr all multisphere allow_group_and_set yes
thermo_style custom step atoms ke cpu
thermo 5000
{chr(10).join(blocks)}
variable zmax equal bound(all,zmax)
variable kin equal ke
# fall and settle: in blocks of 10 000 steps until the bed lies below the flume's lid and is at rest
variable block loop 60
label settle
run 10000
print "bed top sphere z ${{zmax}}, kinetic energy ${{kin}} J"
if "${{zmax}} < {SETTLED_TOP:g} && ${{kin}} < {SETTLED_KE:g}" then "jump SELF settled"
next block
jump SELF settle
label settled
unfix lid
change_box all z final 0 {H:g} units box
{flume_walls(W, H).splitlines()[-1]}
run 20000
print "bed top sphere z ${{zmax}}, kinetic energy ${{kin}} J"
write_restart bed.restart
"""


def mpi_env() -> dict[str, str]:
    return dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                OMPI_MCA_rmaps_base_oversubscribe="1")


def prepare_bed(exe: str, cache: Path, n_grains: int, ranks: int) -> Path:
    recipe = f"{n_grains} {BATCH} {SLOPE} {PREP_DT} {SETTLED_TOP} {SETTLED_KE} v2"
    key = hashlib.sha1(recipe.encode()).hexdigest()[:10]
    folder = cache / f"bed_{n_grains}_{key}"
    restart = folder / "bed.restart"
    if restart.is_file():
        return restart
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "in.bed").write_text(bed_deck(folder, n_grains, ranks))
    print(f"preparing the bed ({n_grains} grains, dry DEM, {ranks} ranks) in {folder} ...", flush=True)
    t0 = time.time()
    cmd = ["mpirun", "-np", str(ranks), exe, "-in", "in.bed", "-log", "log.bed"]
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, errors="replace", env=mpi_env())
    if proc.returncode != 0 or not restart.is_file():
        raise RuntimeError(f"bed preparation failed (see {folder}/log.bed):\n" + proc.stdout[-3000:] + proc.stderr[-2000:])
    print(f"bed ready after {time.time() - t0:.0f} s", flush=True)
    return restart


FLUID = (f"fix lbm all lbm/fluid dx 0.0005 nu 1e-06 rho 1000 u_max {_SPEC.u_max:g} ma {_SPEC.mach:g} "
         "boundary x periodic boundary y navier 0.00025 boundary zlo noslip boundary zhi freeslip "
         f"Cs 0.17 bulk_viscosity {_SPEC.bulk_viscosity(DT):.6g} gravity_from grav downslope x "
         "init_velocity {u0:g} 0 0")
FLUID_COLS = [f"f_lbm[{k}]" for k in range(12, 19)]  # kernel halo walls geometry links after checks
COUPLE_COLS = ["f_couple[7]", "f_couple[17]", "f_couple[18]", "f_couple[19]", "f_couple[20]", "f_couple[22]",
               "f_couple[23]", "f_couple[24]", "f_couple[25]"]


def case_deck(restart: Path | None, ranks: int, fluid: bool, sk: float | None, tol: float | None, warmup: int,
              steps: int, u0: float, grid: str = "x", precision: str = "double") -> str:
    """One benchmark run: the bed from `restart` (None: an empty box), the fluid if asked, lbm/couple at
    shrink sk (None: not coupled) and geometry_tolerance tol (None: the keyword left out and only the
    thermo columns of the solver before the geometry cache, for --before-exe); `warmup` then `steps`
    LBM steps of EVERY DEM steps each, thermo output every LBM step of the timed run. grid "x": the ranks
    split the flume along x (the decks' processors line), "y" across its width, "z" across its height,
    "auto": LIGGGHTS' own choice (2 ranks: along z).
    precision: fix lbm/fluid's population precision."""
    # the paper flume decks' neighbour skin: FLUME_SKIN x their mean grain diameter 4.01793 mm
    mats = _dem_header((0.0, L, 0.0, W, 0.0, H), "p f f", 1, Contact(), DT, FLUME_SKIN * 4.01793e-3, gravity())
    split = {"x": [f"processors {ranks} 1 1"], "y": [f"processors 1 {ranks} 1"], "z": [f"processors 1 1 {ranks}"]}
    head = split.get(grid, []) + [
        "atom_style sphere", "atom_modify map array sort 0 0", "boundary p f f",
        "newton off", "communicate single vel yes", "units si"]
    body = []
    if restart is None:
        head += [f"region domain block 0 {L:g} 0 {W:g} 0 {H:g} units box", "create_box 1 domain"]
    else:
        head += [f"read_restart {restart}"]
    # materials, pair style, timestep, gravity (everything of the header after create_box)
    body += mats.split("create_box 1 domain\n", 1)[1].splitlines()
    body += flume_walls(W, H).splitlines()
    if fluid:
        body.append(FLUID.format(u0=u0) + ("" if precision == "double" else f" precision {precision}"))
    if restart is not None:
        body.append("fix integr all multisphere allow_group_and_set yes")
    cols = ["step", "atoms", "cpu"]
    if fluid and tol is not None:
        cols += FLUID_COLS
    if sk is not None:
        body.append(f"fix couple all lbm/couple fluid lbm shrink {sk:g} buoyancy yes mass_conserving {MASS_MODE}"
                    + ("" if tol is None else f" geometry_tolerance {tol:g}"))
        cols += ["f_couple[1]", "f_couple[3]"] + (COUPLE_COLS if tol is not None else [])
    body += [f"thermo_style custom {' '.join(cols)}", "thermo_modify format float %.10g norm no lost ignore",
             f"thermo {warmup * EVERY}", f"run {warmup * EVERY}", f"thermo {EVERY}", f"run {steps * EVERY}"]
    return "\n".join(head + body) + "\n"


def last_table(text: str) -> tuple[list[str], list[list[float]], float]:
    """Header, rows and loop time of the last thermo table of a LIGGGHTS log."""
    tables = []
    rows: list[list[float]] = []
    header: list[str] = []
    for line in text.splitlines():
        sline = line.strip()
        if sline.startswith("Step"):
            header, rows = sline.split(), []
            tables.append((header, rows))
            continue
        m = re.match(r"Loop time of ([0-9.eE+-]+)", sline)
        if m and tables:
            tables[-1] = (tables[-1][0], tables[-1][1], float(m.group(1)))  # type: ignore[assignment]
            continue
        try:
            vals = [float(v) for v in sline.split()]
        except ValueError:
            continue
        if tables and len(vals) == len(header):
            rows.append(vals)
    h, r, loop = tables[-1]  # type: ignore[misc]
    return h, r, loop


def run_case(exe: str, work: Path, name: str, deck: str, ranks: int) -> tuple[dict[str, float], float, float]:
    (work / f"in.{name}").write_text(deck)
    cmd = ["mpirun", "-np", str(ranks), exe, "-in", f"in.{name}", "-log", f"log.{name}"]
    t0 = time.time()
    proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True, errors="replace", env=mpi_env())
    wall = time.time() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{name} failed:\n" + proc.stdout[-3000:] + proc.stderr[-2000:])
    _, rows, loop = last_table(proc.stdout)
    # LIGGGHTS abbreviates the column names: use the deck's own list
    h = next(l for l in deck.splitlines() if l.startswith("thermo_style")).split()[2:]
    first, last = dict(zip(h, rows[0])), dict(zip(h, rows[-1]))
    delta = {k: last[k] - first[k] for k in h}
    delta["atoms"] = last["atoms"]
    for k in ("f_couple[1]", "f_couple[3]"):  # mean hydrodynamic force on the bed over the timed steps
        if k in last:
            delta["mean " + k] = sum(r[h.index(k)] for r in rows[1:]) / max(len(rows) - 1, 1)
    for k in ("f_couple[7]", "f_couple[17]", "f_couple[22]", "f_couple[23]"):  # per step: the last value
        if k in last:
            delta[k] = last[k]
    return delta, loop, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", default=os.environ.get("LBM_EXE", str(REPO / "build" / "liggghts_lbm")))
    ap.add_argument("--grains", type=int, default=1000)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--sk", type=float, nargs="+", default=[0.7, 0.0])
    ap.add_argument("--cache-tol", type=float, nargs="+", default=[0.0, 0.1],
                    help="geometry_tolerance values of lbm/couple (dx); 0 = the uncached algorithm")
    ap.add_argument("--steps", type=int, default=100, help="LBM steps timed per configuration")
    ap.add_argument("--warmup", type=int, default=20, help="LBM steps before the timing")
    ap.add_argument("--u0", type=float, default=0.0,
                    help="initial uniform fluid velocity [m/s] (0: still water, the flow starts from rest under the "
                         "tilted gravity; 0.3 jolts the bed)")
    ap.add_argument("--before-exe", default=None,
                    help="also time this executable (a build before the geometry cache) on the uncached deck")
    ap.add_argument("--cache-dir", type=Path, default=REPO / "build" / "bench_cache")
    ap.add_argument("--prepare-only", action="store_true", help="prepare (or find) the cached bed and stop")
    ap.add_argument("--prep-ranks", type=int, default=2)
    ap.add_argument("--grid", nargs="+", choices=("x", "y", "z", "auto"), default=["x"],
                    help="processor grid: x = split along the flume (the decks' choice), y = across its width, "
                         "z = across its height, auto = LIGGGHTS' default (for 2 ranks a cut across the height: "
                         "the bed on one rank)")
    ap.add_argument("--precision", nargs="+", choices=("double", "single"), default=["single"],
                    help="fix lbm/fluid's population precision (each with its own fluid-alone run; default "
                         "single, as the shipped flume decks)")
    args = ap.parse_args()
    exe = str(Path(args.exe).resolve())
    restart = prepare_bed(exe, args.cache_dir.resolve(), args.grains, args.prep_ranks)
    print(f"bed: {restart}")
    if args.prepare_only:
        return
    print(f"CPU: {cpu_model()} ({isa()}), {os.cpu_count()} logical CPUs; lattice 240 x 21 x 300 (dx 0.5 mm), "
          f"{EVERY} DEM steps per LBM step, {args.warmup} + {args.steps} LBM steps per run")
    print(f"command: python3 benchmarks/bench_coupled_flume.py --ranks {' '.join(map(str, args.ranks))} "
          f"--sk {' '.join(f'{x:g}' for x in args.sk)} --cache-tol {' '.join(f'{x:g}' for x in args.cache_tol)} "
          f"--steps {args.steps} --u0 {args.u0:g} --grid {' '.join(args.grid)} --precision {' '.join(args.precision)}"
          + (f" --before-exe {args.before_exe}" if args.before_exe else ""))
    work = args.cache_dir.resolve() / "runs"
    work.mkdir(parents=True, exist_ok=True)
    n = args.steps
    phases = ["kernel", "halo", "walls", "geometry", "links", "after", "checks"]
    print(f"{'ranks':>5} {'Sk':>4} {'tol':>5} {'links':>8} {'step ms':>8} {'fluid':>6} {'ratio':>6} {'DEM':>6} "
          + " ".join(f"{p:>8}" for p in phases) + f" {'flag':>6} {'refill':>6} {'search':>6} {'rebuilt':>7}")
    dem_runs: dict[tuple[int, str], tuple[dict[str, float], float, float]] = {}
    for ranks, grid, prec in ((r, g, pr) for r in args.ranks for g in (args.grid if r > 1 else ["x"])
                              for pr in args.precision):
        pt = "" if prec == "double" else "_single"
        fl, fl_loop, _ = run_case(exe, work, f"fluid_np{ranks}{grid}{pt}",
                                  case_deck(None, ranks, True, None, 0, args.warmup, n, args.u0, grid, prec), ranks)
        fluid_ms = 1e3 * fl_loop / n
        if (ranks, grid) not in dem_runs:  # the DEM alone has no fluid: once per rank count and grid
            dem_runs[(ranks, grid)] = run_case(exe, work, f"dem_np{ranks}{grid}", case_deck(
                restart, ranks, False, None, 0, args.warmup, n, args.u0, grid), ranks)
        dem, dem_loop, _ = dem_runs[(ranks, grid)]
        dem_ms = 1e3 * dem_loop / n
        nodes = 240 * 21 * 300
        print(f"{ranks:>5} grid {grid} {prec}: fluid alone {fluid_ms:8.2f} ms/step ({nodes / (fluid_ms * 1e3):.1f} MLUPS), "
              f"DEM alone {dem_ms:.2f} ms per LBM step ({int(dem['atoms'])} spheres)")
        for sk in args.sk:
            if args.before_exe:
                b, bloop, _ = run_case(str(Path(args.before_exe).resolve()), work, f"before_np{ranks}_sk{sk:g}",
                                       case_deck(restart, ranks, True, sk, None, args.warmup, n, args.u0), ranks)
                bms = 1e3 * bloop / n
                print(f"{ranks:>5} {sk:>4g} before: {bms:8.2f} ms/step ({bms / fluid_ms:.2f} x fluid) with "
                      f"{args.before_exe}")
                print("BENCH " + json.dumps({"kind": "coupled_flume_before", "ranks": ranks, "sk": sk,
                                             "ms_per_lbm_step": round(bms, 3), "fluid_ms_per_lbm_step":
                                             round(fluid_ms, 3), "ratio": round(bms / fluid_ms, 3),
                                             "exe": args.before_exe, "cpu": cpu_model(), "isa": isa()}), flush=True)
            for tol in args.cache_tol:
                name = f"np{ranks}{grid}_sk{sk:g}_tol{tol:g}{pt}"
                c, loop, wall = run_case(exe, work, name, case_deck(restart, ranks, True, sk, tol, args.warmup, n,
                                                                    args.u0, grid, prec), ranks)
                ms = 1e3 * loop / n
                ph = {p: 1e3 * c[col] / n for p, col in zip(phases, FLUID_COLS)}
                flag, refill, links_t, search = (1e3 * c[f"f_couple[{k}]"] / n for k in (18, 19, 20, 24))
                rebuilt_mean = c["f_couple[25]"] / n
                rec = {"kind": "coupled_flume", "ranks": ranks, "grid": grid, "grains": int(c["f_couple[17]"]),
                       "sk": sk, "precision": prec,
                       "geometry_tolerance": tol, "links": int(c["f_couple[7]"]), "ms_per_lbm_step": round(ms, 3),
                       "fluid_ms_per_lbm_step": round(fluid_ms, 3), "ratio": round(ms / fluid_ms, 3),
                       "dem_ms_per_lbm_step": round(dem_ms, 3),
                       "coupling_ms_per_lbm_step": round(flag + refill + links_t, 3),
                       "coupling_over_fluid": round((flag + refill + links_t) / fluid_ms, 3),
                       "phases_ms": {k: round(v, 3) for k, v in ph.items()},
                       "flag_ms": round(flag, 3), "refill_ms": round(refill, 3), "links_ms": round(links_t, 3),
                       "link_search_ms": round(search, 3), "bodies_rebuilt_per_step": round(rebuilt_mean, 1),
                       "mean_force_x_N": c["mean f_couple[1]"], "mean_force_z_N": c["mean f_couple[3]"],
                       "spheres": int(c["atoms"]),
                       "cpu": cpu_model(), "isa": isa(), "wall_s": round(wall, 1)}
                print(f"{ranks:>5} {sk:>4g} {tol:>5g} {rec['links']:>8} {ms:8.2f} {fluid_ms:6.2f} {ms / fluid_ms:6.2f} "
                      f"{dem_ms:6.2f} " + " ".join(f"{ph[p]:8.2f}" for p in phases)
                      + f" {flag:6.2f} {refill:6.2f} {search:6.2f} {rebuilt_mean:7.1f}", flush=True)
                print("BENCH " + json.dumps(rec), flush=True)
    print(f"step ms = LIGGGHTS loop time per LBM step ({EVERY} DEM sub-steps included); fluid = the same fluid fix on the "
          "same lattice without grains; DEM = the bed without fluid; phases = fix lbm/fluid's timers (slowest rank): "
          "geometry = lbm/couple's gather + flagging + refill, links = Bouzidi links + momentum exchange; flag, refill "
          "= lbm/couple's own timers, search = the link search (q, lever arms) within links; rebuilt = bodies rebuilt per "
          "LBM step (mean over the timed steps).")


if __name__ == "__main__":
    main()
