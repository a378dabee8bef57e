#!/usr/bin/env python3
"""Before/after comparison of two builds of ``bench_lbm_kernel``, interleaved in one run.

A measurement script (prints figures; not a test). Runs the two drivers alternately (round by
round, rank count by rank count) on the same cases and variants and prints the median MLUPS of
the full step per (build, variant, precision, ranks), and the ms per step by phase (kernel, walls,
halo) of the fastest round, the least disturbed one on a noisy host. Drivers without a "precision"
field in their BENCH lines (before single-precision storage) count as double.

Usage (from the repository root; the "before" build from an older commit in its own tree):

    git worktree add /tmp/before 948f79f && cmake -S /tmp/before -B /tmp/before-build \\
        -DCMAKE_BUILD_TYPE=Release && cmake --build /tmp/before-build -j2 --target bench_lbm_kernel
    python3 benchmarks/bench_before_after.py --before /tmp/before-build/benchmarks/bench_lbm_kernel \\
        --after build/benchmarks/bench_lbm_kernel --cases flume --variants trt,trt_les_bulk
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys


def run(exe: str, ranks: int, args: argparse.Namespace) -> list[dict]:
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    cmd = ["mpirun", "-np", str(ranks), "--oversubscribe", "--bind-to", "core", exe, "--cases", args.cases,
           "--variants", args.variants, "--repeats", str(args.repeats), "--seconds", str(args.seconds)]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
    return [json.loads(line[6:]) for line in out.splitlines() if line.startswith("BENCH ")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", required=True, help="bench_lbm_kernel of the old build")
    ap.add_argument("--after", required=True, help="bench_lbm_kernel of the new build")
    ap.add_argument("--cases", default="flume")
    ap.add_argument("--variants", default="trt,trt_les_bulk")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=0.4)
    args = ap.parse_args()
    drivers = {"before": args.before, "after": args.after}
    res: dict[tuple, list[dict]] = {}
    for rnd in range(args.rounds):
        for ranks in (int(r) for r in args.ranks.split(",")):
            for name, exe in drivers.items():
                for b in run(exe, ranks, args):
                    if b["kind"] == "lbm":
                        key = (b["case"], b["variant"], ranks, name, b.get("precision", "double"))
                        res.setdefault(key, []).append(b)
                print(f"round {rnd + 1}/{args.rounds}: {name}, {ranks} rank(s) done", file=sys.stderr, flush=True)
    print(f"{'case':<18} {'variant':<13} {'ranks':>5} {'build':<7} {'prec':<7} {'MLUPS':>8}  (median of {args.rounds} rounds)"
          "  | ms per step, fastest round: step kernel walls halo")
    for k in sorted(res):
        rows = res[k]
        # ms per step of a round by phase (the driver's shares of its median repeat); on a noisy host the
        # fastest round is the least disturbed one
        best = min(rows, key=lambda b: b["nodes"] / b["mlups"])
        step = best["nodes"] / best["mlups"] / 1e3
        phases = " ".join(f"{step * best.get(f'{ph}_share', float('nan')):6.2f}" for ph in ("kernel", "walls", "halo"))
        print(f"{k[0]:<18} {k[1]:<13} {k[2]:>5} {k[3]:<7} {k[4]:<7} {statistics.median(b['mlups'] for b in rows):>8.2f}"
              f"  | {step:6.2f} {phases}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
