"""``lbmdem accuracy map|plot|table|stability|claim`` and ``lbmdem plan`` (docs/accuracy_map.md).

  lbmdem accuracy map   [--quick] [--scenes NAME...] [--store FILE] [--jobs N] [--reference-ranks R]
  lbmdem accuracy plot  [--store FILE] [--figures DIR]
  lbmdem accuracy table [--store FILE]
  lbmdem accuracy stability [--quick] [--store FILE]
  lbmdem accuracy claim [--quick] [--refine 2] [--n-cal 3 --n-test 3] [--releases 1 [--releases-fine N]]
  lbmdem accuracy walls [--d-dx 6]
  lbmdem plan --scene settling|flume --target-error E [--budget-core-hours H] [--box LX LY LZ --sim-time T]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[3]
DEFAULT_STORE = REPO / "docs" / "results" / "accuracy_map.json"
DEFAULT_STABILITY = REPO / "docs" / "results" / "stability_map.json"
DEFAULT_STABILITY_SINGLE = REPO / "docs" / "results" / "stability_map_single.json"
DEFAULT_FIGURES = REPO / "docs" / "figures"
DEFAULT_LIBRARY = REPO / "multisphere_templates"


def _exe(args: argparse.Namespace) -> Path:
    from lbmdem.experiments.runner import find_executable

    return Path(args.exe).resolve() if args.exe else find_executable("auto")


def _scenes(args: argparse.Namespace) -> dict[str, Any]:
    from lbmdem.accuracy.scenes import all_scenes

    scenes = all_scenes(Path(args.library))
    if getattr(args, "scenes", None):
        unknown = [n for n in args.scenes if n not in scenes]
        if unknown:
            raise SystemExit(f"unknown scene(s) {', '.join(unknown)}; scenes: {', '.join(scenes)}")
        scenes = {n: scenes[n] for n in args.scenes}
    return scenes


def cmd_map(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from lbmdem.accuracy import sweep

    scenes = _scenes(args)
    if args.quick:
        plans = {n: sweep.quick_plan(s) for n, s in scenes.items()}
        refs = {n: sweep.quick_reference(s) for n, s in scenes.items()}
    else:
        plans = {n: sweep.full_plan(s) for n, s in scenes.items()}
        refs = {n: s.reference for n, s in scenes.items()}
    store = Path(args.store)
    total = sum(len(p) for p in plans.values())
    bar = tqdm(total=total, desc="accuracy map", unit="run", disable=not sys.stderr.isatty())
    before = len(sweep.load(store)) if not args.force else 0

    def progress(line: str) -> None:
        bar.update(1)
        tqdm.write(line)

    bar.update(min(before, total))
    cmd = ("python3 -m lbmdem accuracy map" + (" --quick" if args.quick else "")
           + (f" --scenes {' '.join(args.scenes)}" if args.scenes else "")
           + f" --jobs {args.jobs} --reference-ranks {args.reference_ranks}")
    records = sweep.run_map(scenes, plans, refs, store, _exe(args), Path(args.workdir), jobs=args.jobs,
                            reference_ranks=args.reference_ranks, timeout=args.timeout, force=args.force,
                            progress=progress, meta={"command": cmd, "quick": args.quick,
                                                     "scenes": {n: s.description for n, s in scenes.items()}})
    bar.close()
    print(f"{len(records)} records in {store}")
    if not args.no_plots:
        _plots(records, scenes, Path(args.figures), "accuracy_map_quick" if args.quick else "accuracy_map")
    return 0


def _plots(records: list[dict[str, Any]], scenes: dict[str, Any], figures: Path, prefix: str) -> None:
    from lbmdem.accuracy import pareto

    for name, scene in scenes.items():
        out = pareto.plot_scene(records, name, f"{name}: {scene.description}", figures / f"{prefix}_{name}.png")
        if out is not None:
            print(f"figure {out}")


def cmd_plot(args: argparse.Namespace) -> int:
    from lbmdem.accuracy import sweep

    records = sweep.load(Path(args.store))
    names = sorted({r["scene"] for r in records})
    _plots(records, {n: s for n, s in _scenes(args).items() if n in names}, Path(args.figures), args.prefix)
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    """Markdown tables of the map, one per scene (the docs' tables)."""
    from lbmdem.accuracy import pareto, sweep

    records = sweep.load(Path(args.store))
    for name in sorted({r["scene"] for r in records}):
        rs = sorted((r for r in records if r["scene"] == name), key=lambda r: r["cost"]["core_s_per_sim_s"])
        planned = pareto.as_planned(rs, name)  # the front by the planner's error (sphere_water: the correlation)
        on_front = {id(r) for r, p in zip(rs, planned) if any(p is f for f in pareto.front(pareto.measured(planned, name)))}
        print(f"\n{name}\n")
        print("| settings (vs baseline) | tau | error vs reference | vs correlation | core-s per sim. s | "
              "ns per node-step | front |")
        print("|---|---|---|---|---|---|---|")
        for r in rs:
            err = "-" if r.get("error") is None else f"{100 * r['error']:.2f} %"
            corr = "-" if r.get("error_vs_correlation") is None else f"{100 * r['error_vs_correlation']:+.1f} %"
            state = "" if r["stable"] else f" **stopped: {r['stop_reason'][:90]}**"
            print(f"| {r['label']}{state} | {r['tau']:.4f} | {err} | {corr} | {r['cost']['core_s_per_sim_s']:.4g} | "
                  f"{r['cost']['ns_per_node_step']:.0f} | {'*' if id(r) in on_front else ''} |")
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    from lbmdem.accuracy import stability

    cases = stability.quick_cases() if args.quick else stability.full_cases()
    try:
        cases = stability.select(cases, args.cases, args.precision)
    except ValueError as e:
        print(f"lbmdem accuracy stability: {e}", file=sys.stderr)
        return 2
    store = args.store or str(DEFAULT_STABILITY if args.precision != "single" else DEFAULT_STABILITY_SINGLE)
    results = stability.run_cases(cases, _exe(args), Path(args.workdir), Path(store), timeout=args.timeout)
    for line in stability.summary(results):
        print(line)
    return 0


def cmd_claim(args: argparse.Namespace) -> int:
    from lbmdem.accuracy import claim

    if args.quick:
        kw = dict(n_cal=2, n_test=1, refine=1.5, sk_ladder=(0.0, 0.7, 1.0), dx0=1.0e-3, long=False)
    else:
        kw = dict(n_cal=args.n_cal, n_test=args.n_test, refine=args.refine, sk_ladder=tuple(args.sk), dx0=args.dx0)
    from lbmdem.accuracy.settings import Settings

    base = Settings(mach=0.1, cs=0.1, bulk_tau=1.0, precision=args.precision)
    v = claim.run_claim(Path(args.library), _exe(args), Path(args.workdir), Path(args.store),
                        ranks_fine=args.ranks_fine, timeout=args.timeout, jobs=args.jobs, base=base,
                        releases=args.releases, releases_fine=args.releases_fine, **kw)
    if v["sk_in_ladder"]:
        print(f"Sk calibrated on {', '.join(v['calibration_grains'])}: {v['sk_calibrated']:.3f} "
              f"+/- {v['sk_stderr']:.3f}")
    else:
        print(f"no Sk of the ladder {v['sk_ladder']} brings {', '.join(v['calibration_grains'])} to the fine grid: "
              f"it would need Sk = {v['sk_needed']:.3f} (fix lbm/couple: Sk >= 0); tested at Sk {v['sk_calibrated']:g}")
    for g, e in v["test_errors"].items():
        se = v["test_error_stderr"][g]
        print(f"  test grain {g}: dx0 at Sk {v['sk_calibrated']:.3f} vs dx0/{v['refine']:g}: {100 * e:+.2f} %"
              + ("" if se != se else f" +/- {100 * se:.2f} % (releases: {v['releases']} on dx0, "
                                      f"{v['releases_fine']} on the fine grid)"))
    print(f"cost: {v['core_s_fine']:.0f} core-s (fine) vs {v['core_s_coarse']:.0f} (dx0), ratio {v['cost_ratio']:.1f}; "
          f"claim (<= 3 % at >= 16x) {'met' if v['meets_claim'] else 'NOT met'}")
    return 0


def cmd_walls(args: argparse.Namespace) -> int:
    from lbmdem.accuracy import walls

    walls.run_walls(_exe(args), Path(args.workdir), Path(args.store), d_dx=args.d_dx, jobs=args.jobs)
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    from lbmdem.accuracy import planner, sweep
    from lbmdem.accuracy.scenes import all_scenes

    records = sweep.load(Path(args.map))
    if not records:
        raise SystemExit(f"{args.map}: no map records; run `lbmdem accuracy map` first")
    scenes = all_scenes(Path(args.library))
    u_max = args.u_max or planner.DEFAULT_U_MAX[args.scene]
    re = None
    if args.map_scenes:
        unknown = [n for n in args.map_scenes if n not in scenes]
        if unknown:
            raise SystemExit(f"--map-scenes: unknown scene(s) {', '.join(unknown)} (the map's: {', '.join(scenes)})")
        names = tuple(args.map_scenes)
    elif args.scene == "settling":
        d_user = args.diameter or scenes[planner.SETTLING_SCENES[0]].diameter
        re = args.reynolds or planner.reynolds(u_max, d_user, args.nu)
        names = planner.plan_scenes("settling", re, {n: float(scenes[n].re) for n in planner.SETTLING_SCENES})
    else:
        names = planner.plan_scenes(args.scene)
    diameter = args.diameter or scenes[names[0]].diameter
    box = args.box
    if box is not None and args.sim_time is None:
        raise SystemExit("--box needs --sim-time (the simulated time of your run)")
    p = planner.choose(records, names, args.target_error, args.budget_core_hours, args.d_dx, diameter, u_max,
                       box, args.sim_time)
    r = p.record
    verdict = "meets" if p.meets_target else "CANNOT meet"
    if re is not None:
        print(f"# settling at Re {re:.3g} ({'--reynolds' if args.reynolds else 'u_max d / nu'}): the map's sphere "
              f"scene nearest in Re is {names[0]} (Re {scenes[names[0]].re:.3g}; the others: "
              + ", ".join(f"{n} Re {scenes[n].re:.3g}" for n in planner.SETTLING_SCENES if n != names[0])
              + "; --map-scenes chooses)")
    print(f"# map {args.map} ({r['cpu']}, {r['isa']}), scene(s) {', '.join(names)}:")
    for n in names:
        print(f"#   {n}: {scenes[n].description}")
    per = r.get("errors", {names[0]: r["error"]})
    basis = ("the correlation (the scene's finest runs are not converged)" if r.get("error_basis") == "correlation"
             else "the reference")
    print(f"# {verdict} the target error {100 * args.target_error:g} %: expected error {100 * r['error']:.2f} % "
          f"against {basis} ({', '.join(f'{n} {100 * e:.2f} %' for n, e in per.items())}); settings: {r['label']}")
    print(f"# measured cost {r['cost']['core_s_per_sim_s']:.4g} core-s per simulated second of the map scene "
          f"({r['cost']['ns_per_node_step']:.0f} core-ns per node and LBM step)")
    if p.user_core_hours is not None:
        print(f"# your run ({' x '.join(f'{L:g}' for L in box)} m, {args.sim_time:g} s): "
              f"{p.user_core_hours:.3g} core-hours at that rate"
              + (f" (budget {args.budget_core_hours:g})" if args.budget_core_hours else ""))
    if not p.meets_target:
        print("# no measured setting meets the target within the budget; this is the most accurate one")
    taus = sorted({round(float(r2["tau"]), 4) for r2 in records if r2["scene"] in names and r2["settings"] == r["settings"]})
    dx = diameter / p.settings.d_dx
    tau_user = p.settings.tau(args.nu, dx, p.settings.dt_lbm(dx, u_max))
    print(f"# the map measured these settings at tau {', '.join(f'{t:g}' for t in taus)}; with nu {args.nu:g} m^2/s, "
          f"d {diameter:g} m and u_max {u_max:g} m/s they give tau {tau_user:.4f}"
          + (" (outside the measured range: the error may differ)" if taus and not
             (min(taus) - 0.01 <= tau_user <= max(taus) + 0.01) else ""))
    if tau_user < 0.51 and p.settings.cs == 0:
        print("# WARNING: at tau < 0.51 without LES the stability map's bed flow stops (tau 0.5016); add Cs 0.1-0.17 "
              "(docs/accuracy_map.md, \"Stability map\")")
    lines = planner.keyword_lines(p.settings, diameter, u_max, nu=args.nu)
    if args.scene == "flume" and "mass_conserving yes" in lines[-1]:
        # the map measured the node-local form; a flume with a resting bed needs the global one
        print("# mass_conserving global as the flume decks (the map's runs used yes: the node-local form can pump a "
              "bed pore node to the Mach guard, docs/coupling.md \"Limitations\")")
        lines[-1] = lines[-1].replace("mass_conserving yes", "mass_conserving global")
    for line in lines:
        print(line)
    return 0 if p.meets_target else 3


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--exe", help="liggghts_lbm executable (default: build/liggghts_lbm)")
    p.add_argument("--library", default=str(DEFAULT_LIBRARY), help="template library (the grain scene)")
    p.add_argument("--workdir", default="/tmp/lbmdem-accuracy", help="scratch folder of the runs")
    p.add_argument("--timeout", type=float, default=3600.0, help="seconds before a run counts as stopped")


def register(subparsers: argparse._SubParsersAction) -> None:
    acc = subparsers.add_parser("accuracy", help="run time against error: the cost/accuracy and stability maps",
                                description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = acc.add_subparsers(dest="accuracy_command", required=True)

    m = sub.add_parser("map", help="run the cost/accuracy map (records not in the store yet)")
    _common(m)
    m.add_argument("--quick", action="store_true", help="tiny lattices (d/dx 3-6), minutes; what the tests run")
    m.add_argument("--scenes", nargs="+", help="scene names (default: all): sphere_re2 sphere_re10 sphere_re30 sphere_water "
                                                "grain bed")
    m.add_argument("--store", default=str(DEFAULT_STORE), help="JSON store of the records")
    m.add_argument("--jobs", type=int, default=1, help="serial runs at a time")
    m.add_argument("--reference-ranks", type=int, default=1, help="MPI ranks of the reference runs")
    m.add_argument("--force", action="store_true", help="run everything again (default: keep stored records)")
    m.add_argument("--figures", default=str(DEFAULT_FIGURES))
    m.add_argument("--no-plots", action="store_true")
    m.set_defaults(func=cmd_map)

    pl = sub.add_parser("plot", help="error-against-cost figures with the Pareto front, one per scene")
    _common(pl)
    pl.add_argument("--store", default=str(DEFAULT_STORE))
    pl.add_argument("--figures", default=str(DEFAULT_FIGURES))
    pl.add_argument("--prefix", default="accuracy_map")
    pl.set_defaults(func=cmd_plot)

    t = sub.add_parser("table", help="markdown tables of the stored map")
    t.add_argument("--store", default=str(DEFAULT_STORE))
    t.set_defaults(func=cmd_table)

    st = sub.add_parser("stability", help="stress tests: the last stable setting and the guard message")
    _common(st)
    st.add_argument("--quick", action="store_true")
    st.add_argument("--cases", nargs="+", help="run only these cases (e.g. tau_half_cs0.17_bulk1); the store keeps "
                                               "the others")
    st.add_argument("--precision", choices=("double", "single"), default=None,
                    help="population precision of every rung (default: the scenes' double); single writes "
                         "docs/results/stability_map_single.json unless --store is given")
    st.add_argument("--store", default=None, help="JSON store (default: docs/results/stability_map.json)")
    st.set_defaults(func=cmd_stability)

    c = sub.add_parser("claim", help="the paper's claim: dx0 + calibrated Sk against a finer grid")
    _common(c)
    c.add_argument("--quick", action="store_true", help="dx0 = 1 mm against 0.67 mm, 3 grains (the tests)")
    c.add_argument("--refine", type=float, default=2.0, help="reference grid: dx0 / REFINE")
    c.add_argument("--dx0", type=float, default=0.5e-3)
    c.add_argument("--n-cal", type=int, default=3)
    c.add_argument("--n-test", type=int, default=3)
    c.add_argument("--sk", type=float, nargs="+", default=[0.0, 0.35, 0.7, 1.0], help="Sk ladder on dx0")
    c.add_argument("--ranks-fine", type=int, default=1, help="MPI ranks of the reference runs")
    c.add_argument("--precision", choices=("double", "single"), default="double",
                   help="population precision of every run (single: about 1.5x cheaper, settling equal to double "
                        "to 1e-4 in the map)")
    c.add_argument("--jobs", type=int, default=1, help="coarse runs at a time")
    c.add_argument("--releases", type=int, default=1,
                   help="releases per grain, grid and Sk (random orientations: insertion seeds 1..N); each grain's "
                        "velocity is their mean (stored one-release runs are release 1)")
    c.add_argument("--releases-fine", type=int, default=None,
                   help="releases per grain on the fine grid (default: --releases; the fine runs cost 16-80x more)")
    c.add_argument("--store", default=str(REPO / "docs" / "results" / "sk_claim.json"))
    c.set_defaults(func=cmd_claim)

    w = sub.add_parser("walls", help="the sphere scenes in wider and taller boxes (the box's confinement)")
    _common(w)
    w.add_argument("--d-dx", type=float, default=6.0)
    w.add_argument("--jobs", type=int, default=2)
    w.add_argument("--store", default=str(REPO / "docs" / "results" / "sphere_walls.json"))
    w.set_defaults(func=cmd_walls)

    plan = subparsers.add_parser("plan", help="cheapest settings of the accuracy map that meet a target error",
                                 description="Reads the cost/accuracy map and prints the cheapest fix lbm/fluid and "
                                             "fix lbm/couple settings whose measured error meets the target "
                                             "(docs/accuracy_map.md). Exit code 3 when none does.")
    plan.add_argument("--scene", choices=("settling", "flume"), required=True)
    plan.add_argument("--target-error", type=float, required=True, help="relative error, e.g. 0.02")
    plan.add_argument("--budget-core-hours", type=float, help="largest cost of your run (needs --box, --sim-time)")
    plan.add_argument("--box", type=float, nargs=3, metavar=("LX", "LY", "LZ"), help="your box [m]")
    plan.add_argument("--sim-time", type=float, help="simulated time of your run [s]")
    plan.add_argument("--diameter", type=float, help="your grain diameter [m] (default: the map scenes' 4 mm)")
    plan.add_argument("--u-max", type=float, help="largest fluid speed of your run [m/s] (default: the experiments' "
                                                  "0.45 for settling, 0.5 for the flume)")
    plan.add_argument("--nu", type=float, default=1e-6, help="kinematic viscosity of your fluid [m^2/s]")
    plan.add_argument("--reynolds", type=float,
                      help="settling: your particle Reynolds number (default u_max d / nu); the plan reads the map's "
                           "sphere scene nearest to it")
    plan.add_argument("--map-scenes", nargs="+", metavar="SCENE",
                      help="the map scenes the setting must meet (all of them), instead of the kind's")
    plan.add_argument("--d-dx", type=float, help="only settings at this resolution (grain diameter / dx)")
    plan.add_argument("--map", default=str(DEFAULT_STORE))
    plan.add_argument("--library", default=str(DEFAULT_LIBRARY))
    plan.set_defaults(func=cmd_plan)
