#!/usr/bin/env python3
"""Error and cost of lbm/couple's geometry cache (keyword geometry_tolerance) on a settling natural grain.

One grain of the shipped library (multisphere_templates/, IN-coarse-anm-00005: d_o 4.67 mm, 20 spheres)
released from rest in still water in a 20 x 20 x 70 mm box (dx = 0.5 mm, Sk = 0.7, the paper flume's
fluid settings: TRT + LES Cs 0.17, u_max 0.5 m/s at Mach 0.15), run for 0.25 s with each tolerance.
The grain moves about 0.02 dx per LBM step, so a tolerance D rebuilds it every ~D/0.02 steps: the
settling velocity measures what a geometry lagging by up to D dx costs a moving grain. Error against
the uncached run (tolerance 0); cost = wall time of the run and the link-phase time per LBM step.
The force on a resting bed under flow is measured by benchmarks/bench_coupled_flume.py (mean force).

    python3 benchmarks/bench_geometry_cache.py [--tol 0 0.05 0.1 0.25] [--sim-time 0.25]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(REPO / "scripts"))
sys.path.insert(0, str(HERE))

from lbmdem.experiments import decks, pipelines  # noqa: E402
from lbmdem.experiments.library import load_library  # noqa: E402
from lbmdem.machine import cpu_model, isa  # noqa: E402

GRAIN = "IN-coarse-anm-00005"


def run(exe: str, folder: Path, tol: float, sim_time: float) -> dict[str, float]:
    entry = next(e for e in load_library(REPO / "multisphere_templates", limit=40) if e.name == GRAIN)
    fl = decks.FluidSpec(dx=5e-4, shrink=0.7, u_max=0.5, mach=0.15, smagorinsky=0.17, mass_conserving=True,
                         geometry_tolerance=tol)
    d = decks.settling_deck(folder, entry, fl, box=(0.02, 0.02, 0.07), release_height=0.06, sim_time=sim_time,
                            dump_every_s=2e-3)
    text = d.input.read_text().replace("thermo_style custom step atoms ke cpu",
                                       "thermo_style custom step atoms ke cpu f_couple[20] f_couple[25] f_lbm[7]")
    d.input.write_text(text)
    t0 = time.time()
    p = subprocess.run([exe, "-in", d.input.name, "-log", "log.liggghts"], cwd=folder, capture_output=True,
                       text=True, errors="replace")
    wall = time.time() - t0
    if p.returncode != 0:
        raise RuntimeError(p.stdout[-3000:])
    s = pipelines.body_series(d)
    t, vz = s["t"], s["v"][:, 0, 2]
    late = t >= t[0] + 0.6 * (t[-1] - t[0])
    rows = [l.split() for l in p.stdout.split("Step")[-1].splitlines()[1:] if re.match(r"^\s*\d+\s", l)]
    last = [float(v) for v in rows[-1]]
    lbm_steps = last[6]
    return {"tol": tol, "u_settle": float(-vz[late].mean()), "wall_s": wall, "links_ms": 1e3 * last[4] / lbm_steps,
            "rebuilds_per_step": last[5] / lbm_steps, "lbm_steps": lbm_steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", default=os.environ.get("LBM_EXE", str(REPO / "build" / "liggghts_lbm")))
    ap.add_argument("--tol", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.25])
    ap.add_argument("--sim-time", type=float, default=0.25)
    args = ap.parse_args()
    exe = str(Path(args.exe).resolve())
    print(f"CPU: {cpu_model()} ({isa()}); grain {GRAIN} settling, dx 0.5 mm, Sk 0.7, {args.sim_time} s, serial")
    print(f"command: python3 benchmarks/bench_geometry_cache.py --tol {' '.join(f'{x:g}' for x in args.tol)} "
          f"--sim-time {args.sim_time:g}")
    res = []
    with tempfile.TemporaryDirectory() as tmp:
        for tol in args.tol:
            res.append(run(exe, Path(tmp) / f"tol{tol:g}", tol, args.sim_time))
    ref = next((r for r in res if r["tol"] == 0.0), res[0])
    print(f"{'tol':>5} {'u_settle m/s':>13} {'error':>8} {'rebuilds/step':>13} {'links ms/step':>13} {'run s':>7}")
    for r in res:
        r["error"] = r["u_settle"] / ref["u_settle"] - 1.0
        print(f"{r['tol']:>5g} {r['u_settle']:>13.6f} {r['error']:>8.2%} {r['rebuilds_per_step']:>13.3f} "
              f"{r['links_ms']:>13.3f} {r['wall_s']:>7.1f}")
        print("BENCH " + json.dumps({"kind": "geometry_cache_settling", **{k: (round(v, 6) if isinstance(v, float)
                                                                              else v) for k, v in r.items()},
                                     "cpu": cpu_model(), "isa": isa()}))


if __name__ == "__main__":
    main()
