#!/usr/bin/env python3
"""Before/after comparison of the coupled flume step: two (or more) builds alternated in one run.

A measurement script (prints figures; not a test). The deck is the coupled configuration of
bench_coupled_flume.py (the cached packed bed of 1000 library grains at rest on the paper flume's
floor, 240 x 21 x 300 nodes, fix lbm/fluid + fix lbm/couple), timed round by round for each build in
turn, so that the host's load drifts over all of them alike. Prints each run's phases (fix lbm/fluid's
timers, ms per LBM step, slowest rank) and the medians per build:

    python3 benchmarks/bench_coupled_before_after.py --build before=/tmp/old/liggghts_lbm \\
        --build after=build/liggghts_lbm [--rounds 3] [--ranks 2] [--sk 0.7] [--cache-tol 0.1] \\
        [--precision single] [--steps 100]

The bed is prepared (or found) as bench_coupled_flume.py does it (build/bench_cache/), with the last
build's executable.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_coupled_flume as bcf  # noqa: E402

PHASES = ["kernel", "halo", "walls", "geometry", "links", "after", "checks"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", action="append", required=True, metavar="NAME=EXE",
                    help="a liggghts_lbm executable to time, with its label (give two or more)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--sk", type=float, default=0.7)
    ap.add_argument("--cache-tol", type=float, default=0.1)
    ap.add_argument("--precision", choices=("double", "single"), default="single")
    ap.add_argument("--steps", type=int, default=100, help="LBM steps timed per run")
    ap.add_argument("--warmup", type=int, default=20, help="LBM steps before the timing")
    ap.add_argument("--cache-dir", type=Path, default=bcf.REPO / "build" / "bench_cache")
    args = ap.parse_args()
    builds = []
    for b in args.build:
        name, sep, exe = b.partition("=")
        if not sep or not exe:
            ap.error(f"--build expects NAME=EXE, got {b!r}")
        builds.append((name, str(Path(exe).resolve())))
    restart = bcf.prepare_bed(builds[-1][1], args.cache_dir.resolve(), 1000, 2)
    work = args.cache_dir.resolve() / "runs"
    work.mkdir(parents=True, exist_ok=True)
    deck = bcf.case_deck(restart, args.ranks, True, args.sk, args.cache_tol, args.warmup, args.steps, 0.0, "x",
                         args.precision)
    print(f"CPU: {bcf.cpu_model()} ({bcf.isa()}); bed {restart}; {args.ranks} ranks, Sk {args.sk:g}, "
          f"geometry_tolerance {args.cache_tol:g}, {args.precision}, {args.warmup} + {args.steps} LBM steps")
    print("command: python3 benchmarks/bench_coupled_before_after.py " + " ".join(f"--build {b}" for b in args.build)
          + f" --rounds {args.rounds} --ranks {args.ranks} --sk {args.sk:g} --cache-tol {args.cache_tol:g} "
          f"--precision {args.precision} --steps {args.steps}")
    res: dict[str, list[dict[str, float]]] = {name: [] for name, _ in builds}
    for r in range(args.rounds):
        for name, exe in builds:
            d, loop, _ = bcf.run_case(exe, work, f"ba_{name}", deck, args.ranks)
            rec = {"step": 1e3 * loop / args.steps}
            rec.update({p: 1e3 * d[c] / args.steps for p, c in zip(PHASES, bcf.FLUID_COLS)})
            rec["force_x_N"] = d.get("mean f_couple[1]", float("nan"))
            res[name].append(rec)
            print(f"round {r} {name:>10}: " + " ".join(f"{k} {v:.2f}" if k != "force_x_N" else f"{k} {v:.6g}"
                                                        for k, v in rec.items()), flush=True)
    print("medians, ms per LBM step:")
    print(f"{'build':>10} {'step':>7} " + " ".join(f"{p:>8}" for p in PHASES))
    for name, _ in builds:
        med = {k: statistics.median(x[k] for x in res[name]) for k in ["step"] + PHASES}
        print(f"{name:>10} {med['step']:7.2f} " + " ".join(f"{med[p]:8.2f}" for p in PHASES))
        print("BENCH " + json.dumps({"kind": "coupled_flume_before_after", "build": name, "ranks": args.ranks,
                                     "sk": args.sk, "precision": args.precision, "rounds": args.rounds,
                                     "medians_ms": {k: round(v, 3) for k, v in med.items()},
                                     "cpu": bcf.cpu_model(), "isa": bcf.isa()}), flush=True)


if __name__ == "__main__":
    main()
