#!/usr/bin/env python3
"""Benchmark of fix lbm/couple: time per LBM step split into fluid (kernel),
coupling (flagging, refill, links + momentum exchange) and DEM, on the
flume-like scene of benchmarks/bench_coupling.in (240 x 22 x 300 lattice,
dx = 0.5 mm, fix multisphere bodies of 20 spheres, DEM sub-cycled 10:1), for
several numbers of bodies (how the coupling cost grows with N).

    python3 benchmarks/bench_coupling.py [--exe build/liggghts_lbm] [--bodies 250 500 1000] [--lbm-steps 20]

Prints one table; the figures are recorded in docs/coupling.md.
"""

from __future__ import annotations

import argparse
import os
import re
import string
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "scripts"))

from lbmdem.analysis.thermo import last_table  # noqa: E402
EVERY = 10

FLUID = ("fix fl all lbm/fluid dx 0.0005 nu 1e-6 rho 1000 dt_lbm 5e-5 gravity_from grav downslope x "
         "Cs 0.1 boundary x periodic boundary y navier 0.0002 boundary zlo noslip boundary zhi freeslip check_every 1000\n"
         "fix cpl all lbm/couple fluid fl shrink $shrink buoyancy yes")
COLS = "f_cpl[7] f_cpl[8] f_cpl[9] f_cpl[10] f_cpl[17] f_cpl[18] f_cpl[19] f_cpl[20] f_cpl[21]"


def template(path: Path, seed: int = 7) -> None:
    """A 20-sphere grain: overlapping spheres of radius 0.45-0.7 mm along a
    bent, flattened chain (about 4 x 2.5 x 1.5 mm)."""
    rng = np.random.default_rng(seed)
    lines = []
    for k in range(20):
        s = k / 19.0 - 0.5
        x = 3.6e-3 * s
        y = 0.8e-3 * np.sin(np.pi * s) + rng.uniform(-2e-4, 2e-4)
        z = rng.uniform(-2.5e-4, 2.5e-4)
        r = rng.uniform(4.5e-4, 7e-4)
        lines.append(f"{x:.6e} {y:.6e} {z:.6e} {r:.6e}")
    path.write_text("\n".join(lines) + "\n")


def run_case(exe: str, work: Path, nbodies: int, lbm_steps: int, coupled: bool, shrink: float = 0.0) -> dict:
    subs = dict(template="grain.txt", nbodies=str(nbodies),
                fluid_and_coupling=FLUID.replace("$shrink", str(shrink)) if coupled else "",
                thermo_cols=COLS if coupled else "", thermo=str(lbm_steps * EVERY), run=str(lbm_steps * EVERY))
    deck = work / f"bench_{nbodies}_{int(coupled)}.in"
    deck.write_text(string.Template((HERE / "bench_coupling.in").read_text()).substitute(subs))
    proc = subprocess.run([exe, "-in", deck.name, "-log", "none"], cwd=work, capture_output=True, text=True,
                          errors="replace", timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(proc.stdout[-3000:] + proc.stderr[-2000:])
    loops = [float(m) for m in re.findall(r"Loop time of ([0-9.eE+-]+)", proc.stdout)]
    out = dict(loop=loops[-1], atoms=None)
    rows = last_table(proc.stdout)[1].tolist()  # the last run's rows as wide as its header
    if coupled:
        first, last = rows[0], rows[-1]
        out.update(atoms=last[1], links=last[2], fallbacks=last[3], solid=last[4], bodies=last[6],
                   flag=last[7] - first[7], refill=last[8] - first[8], links_t=last[9] - first[9],
                   kernel=last[10] - first[10])
    else:
        out.update(atoms=rows[-1][1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", default=os.environ.get("LBM_EXE", str(REPO / "build" / "liggghts_lbm")))

    ap.add_argument("--bodies", type=int, nargs="+", default=[250, 500, 1000])
    ap.add_argument("--lbm-steps", type=int, default=20)
    ap.add_argument("--shrink", type=float, default=0.0, help="Sk of lbm/couple (the paper's flume: 0.7)")
    args = ap.parse_args()
    args.exe = str(Path(args.exe).resolve())
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        template(work / "grain.txt")
        print(f"lattice 240 x 22 x 300 (dx 0.5 mm), DEM sub-cycling {EVERY}:1, {args.lbm_steps} LBM steps, serial, "
              f"shrink Sk = {args.shrink}")
        print(f"{'bodies':>7} {'spheres':>8} {'links':>8} {'fluid ms':>9} {'coupl ms':>9} {'flag':>6} {'refill':>6} "
              f"{'links':>6} {'DEM ms':>8} {'other ms':>8} {'coupl/fluid':>11}")
        for nb in args.bodies:
            c = run_case(args.exe, work, nb, args.lbm_steps, True, args.shrink)
            d = run_case(args.exe, work, nb, args.lbm_steps, False)
            n = args.lbm_steps
            fluid = 1e3 * c["kernel"] / n
            cpl = 1e3 * (c["flag"] + c["refill"] + c["links_t"]) / n
            dem = 1e3 * d["loop"] / n  # DEM alone, per LBM step (10 DEM steps)
            other = 1e3 * c["loop"] / n - fluid - cpl - dem
            print(f"{int(c['bodies']):>7} {int(c['atoms']):>8} {int(c['links']):>8} {fluid:>9.1f} {cpl:>9.1f} "
                  f"{1e3*c['flag']/n:>6.1f} {1e3*c['refill']/n:>6.1f} {1e3*c['links_t']/n:>6.1f} {dem:>8.1f} "
                  f"{other:>8.1f} {cpl/fluid:>10.1%}")
        print("fluid = stream+collide kernel; coupling = flag + refill + links/momentum exchange (incl. Bouzidi "
              "writes); DEM = the same deck without lbm/fluid and lbm/couple; other = halo/box walls, particle "
              "gather + MPI reductions, force application, output.")


if __name__ == "__main__":
    main()
