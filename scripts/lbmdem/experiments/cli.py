"""``lbmdem experiments ...``: one sub-command per experiment, at the quick or paper scale.

  experiments repose      --scale quick|medium|paper [--spheres] [--library DIR] [--out DIR] [--run] [--np N]
  experiments settling    --scale ... [--study resolution|sk|both] [--grains N] [--run]
  experiments calibrate-sk --target 0.286 [--target-err E] RESULTS.json | --runs DIR...
  experiments flume       --scale ... [--slope S | --sweep] [--sk SK] [--spheres] [--run]
  experiments orientation FLUME_RUN_DIR
  experiments transport   --runs DIR... [--sphere-runs DIR...] --c-star C --repose-deg A --sphere-repose-deg B
  experiments analyse     repose|settling|flume DIR...
  experiments pipeline    SCANS_DIR [--scale quick] [--run]
  experiments status      RUN_DIR...
  experiments cost        [--mlups X] [--us-per-sphere-step Y | --log LOG]

Decks go to inputs/<experiment>/<scale>/ unless --out is given (glass spheres:
inputs/repose/<scale>_spheres/, inputs/flume_spheres/<scale>/).  With --run,
the decks are run (progress bar and ETA from LIGGGHTS' thermo output) and
analysed; without it they are only written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from lbmdem.experiments.library import DEFAULT_LIBRARY

REPO = Path(__file__).resolve().parents[3]
MEAN_D_O = 3.9e-3  # mean volume-equivalent diameter of the paper's gravel (Zhang et al. 2023, section 2.1)


def _library(args: argparse.Namespace, n_needed: int) -> list[Any]:
    from lbmdem.experiments.library import filter_sizes, load_library, synthetic_library

    lib_dir = Path(args.library) if args.library else DEFAULT_LIBRARY
    try:
        full = load_library(lib_dir)
        lib = filter_sizes(full)
        print(f"template library {lib_dir}: {len(lib)} of {len(full)} templates within 0.6-1.6 x the median d_o")
        return lib
    except FileNotFoundError as exc:
        if args.library:
            raise
        print(f"note: {exc}; using {n_needed} synthetic gravel templates (lbmdem.experiments.library.synthetic_library)")
        return synthetic_library(n_needed, seed=args.seed)


def _max_uses(lib: list[Any], n: int, wanted: int) -> int:
    """The paper's cap on uses per shape, raised (with a warning) when the library is too small for n grains."""
    need = -(-n // max(len(lib), 1))
    if need > wanted:
        print(f"warning: {n} grains from {len(lib)} shapes need up to {need} uses per shape "
              f"(the paper allows {wanted}); a larger library reproduces the paper's variety")
        return need
    return wanted


def _out(args: argparse.Namespace, experiment: str) -> Path:
    return Path(args.out) if args.out else REPO / "inputs" / experiment / args.scale


def _run(deck: Any, args: argparse.Namespace, kind: str) -> int:
    from lbmdem.experiments.runner import find_executable, run_deck

    exe = Path(args.exe) if args.exe else find_executable(kind)
    res = run_deck(deck, exe, args.np)
    print(f"{deck.folder}: exit {res.returncode} after {res.wall_s:.0f} s (log {res.log})")
    return res.returncode


def _sphere_pile(args: argparse.Namespace, p: dict[str, Any]) -> tuple[int, float | None, str]:
    """Number of glass spheres (same solid volume as the scale's grain pile, or --grains), table roughness, note."""
    from lbmdem.experiments.decks import grain_pile, spheres_for_volume, table_roughness

    if args.grains:
        return args.grains, None, f"{args.grains} spheres (--grains)"
    n_g = p["n_grains"]
    lib = _library(args, max(p["n_templates"], -(-n_g // p["max_uses"])))
    g = grain_pile(lib, n_g, _max_uses(lib, n_g, p["max_uses"]), args.seed)
    n = spheres_for_volume(g["solid_volume"], p["sphere_diameter"])
    note = (f"{n} spheres of {p['sphere_diameter'] * 1e3:g} mm = the solid volume of the {n_g}-grain pile "
            f"({g['solid_volume'] * 1e6:.3f} cm^3)")
    return n, table_roughness(g["d_mean"]), note


def _check_kind(folder: Path, spheres: bool) -> str | None:
    """A folder holding a deck of the other kind (grains vs spheres) is not written over."""
    meta = folder / "deck.json"
    if not meta.exists():
        return None
    try:
        had = bool(json.loads(meta.read_text()).get("meta", {}).get("spheres", False))
    except (OSError, ValueError):
        return None
    if had != spheres:
        kinds = ("grain", "glass-sphere")
        return (f"{folder} holds a {kinds[had]} repose deck; not writing a {kinds[spheres]} deck over it "
                f"(choose another --out)")
    return None


def cmd_repose(args: argparse.Namespace) -> int:
    from lbmdem.experiments.decks import Contact, repose_deck
    from lbmdem.experiments.pipelines import analyse_repose
    from lbmdem.experiments.scales import params

    p = params(args.scale, "repose")
    spheres = bool(getattr(args, "spheres", False))
    default = REPO / "inputs" / "repose" / (f"{args.scale}_spheres" if spheres else args.scale)
    out = Path(args.out) if args.out else default
    clash = _check_kind(out, spheres)
    if clash:
        print(clash, file=sys.stderr)
        return 2
    contact = Contact(damping=args.damping) if args.damping else None
    common = dict(contact=contact, table_radius=p["table_radius"], pour_time=p["pour_time"],
                  settle_time=p["settle_time"], n_stages=p["n_stages"], seed=args.seed)
    if spheres:
        n, rough, note = _sphere_pile(args, p)
        print(f"glass spheres: {note}, rho = {p['sphere_rho']:g} kg/m^3")
        deck = repose_deck(out, [], n_grains=n, sphere_diameter=p["sphere_diameter"], rho_s=p["sphere_rho"],
                           table_sphere_r=rough, **common)  # type: ignore[arg-type]
    else:
        n = args.grains or p["n_grains"]
        lib = _library(args, max(p["n_templates"], -(-n // p["max_uses"])))
        deck = repose_deck(out, lib, n_grains=n, max_uses=_max_uses(lib, n, p["max_uses"]),
                           **common)  # type: ignore[arg-type]
    print(f"wrote {deck.input} ({deck.steps} steps of {deck.dt:g} s)")
    if not args.run:
        return 0
    rc = _run(deck, args, "stock")
    if rc:
        return rc
    try:
        res = analyse_repose(deck.folder)
    except ValueError as exc:
        n_left = "spheres" if spheres else "grains"
        print(f"no repose angle: {exc}. Too few {n_left} stayed on the table to build a pile "
              "(a larger --scale gives a larger table)", file=sys.stderr)
        return 1
    ref = ("mu_o = tan = {:.3f}; the paper gives no glass-sphere angle".format(res["mu_s"]) if spheres
           else "paper: 37 simulated, 38 measured")
    print(f"repose angle {res['angle_deg']:.1f} +/- {res['stderr_deg']:.1f} deg ({ref})")
    return 0


def _settling_decks(args: argparse.Namespace) -> list[Any]:
    from lbmdem.experiments.decks import FluidSpec, settling_deck
    from lbmdem.experiments.scales import params

    p = params(args.scale, "settling")
    studies = ("resolution", "sk") if args.study == "both" else (args.study,)
    n_needed = max(p["resolution_grains"], p["sk_grains"])
    lib = _library(args, args.grains or n_needed)
    out = _out(args, "settling")
    decks = []
    for study in studies:
        n = args.grains or p[f"{study}_grains"]
        grains = lib[:n]
        combos = [(dx, 0.0) for dx in p["resolutions"]] if study == "resolution" else \
            [(p["dx0"], sk) for sk in (args.sk or p["sk_values"])]
        for dx, sk in combos:
            for e in grains:
                folder = out / study / f"dx{dx * 1e3:g}mm_sk{sk:g}" / e.name
                fl = _planned(args, "settling",
                              FluidSpec(dx=dx, shrink=sk, u_max=p["u_max"], bulk_tau=_bulk_tau(args, p),
                                        mass_conserving=p.get("mass_conserving", False),
                                        precision=_precision(args), **_collision(args)), float(e.template.d_o))
                decks.append(settling_deck(folder, e, fl, box=p["box"], release_height=p["release_height"],
                                           sim_time=p["sim_time"], seed=args.seed))
    print(f"wrote {len(decks)} settling decks under {out}")
    return decks


def _bulk_tau(args: argparse.Namespace, p: dict) -> float:
    """--bulk-tau if given (also absent in the pipeline's namespace), else the scale's value (scales.py)."""
    v = getattr(args, "bulk_tau", None)
    return float(p.get("bulk_tau", 0.0) if v is None else v)


def _precision(args: argparse.Namespace, p: dict | None = None) -> str:
    """--precision if given (absent in the pipeline's namespace), else the scale's (scales.py: single for the
    flume), else fix lbm/fluid's default, double."""
    return str(getattr(args, "precision", None) or (p or {}).get("precision", "double"))


def _planned(args: argparse.Namespace, kind: str, fl: Any, grain_d: float) -> Any:
    """With --target-error: the fluid knobs of the cheapest setting of the cost/accuracy map that meets it at
    this deck's resolution (lbmdem plan; docs/accuracy_map.md): for settling the map's sphere scene nearest the
    deck's Reynolds number, for the flume the resting bed. Explicit --precision, --bulk-tau, --interpolation,
    --collision and --magic win over the map; dx and Sk stay the experiment's."""
    target = getattr(args, "target_error", None)
    if target is None:
        return fl
    from dataclasses import replace

    from lbmdem.accuracy import planner, sweep
    from lbmdem.accuracy.settings import Settings

    # the knobs as the map measured them at Sk 0: the deck keeps its own Sk (a record at another shrink, which
    # the sphere-in-water scene has, would credit the deck with Sk's effect)
    records = [r for r in sweep.load(Path(args.accuracy_map)) if Settings.from_dict(r["settings"]).shrink == 0.0]
    # settling: the map's sphere nearest this deck's Reynolds number (u_max d / nu; planner.plan_scenes)
    re = planner.reynolds(fl.u_max, grain_d, fl.nu) if kind == "settling" else None
    scene = planner.plan_scenes(kind, re)
    levels = sorted({r["settings"]["d_dx"] for r in planner.candidates(records, scene)})
    if not levels:
        raise SystemExit(f"{args.accuracy_map}: no measured {' + '.join(scene)} runs; run `lbmdem accuracy map`")
    d_dx = min(levels, key=lambda v: abs(v - grain_d / fl.dx))
    plan = planner.choose(records, scene, target, d_dx=d_dx)
    s = plan.settings
    changes: dict[str, Any] = {"mach": s.mach, "geometry_tolerance": s.geometry_tolerance}
    if getattr(args, "collision", None) is None and getattr(args, "magic", None) is None:
        changes.update(collision=s.collision, magic=s.magic)
    # the stability knobs (LES, bulk viscosity) carry over only when the deck runs at a tau the map measured:
    # below it (water grains: tau ~ 0.501) the stability map stops without LES, so the scale's values stay
    tau_deck = s.tau(fl.nu, fl.dx, s.dt_lbm(fl.dx, fl.u_max))
    taus = [float(r["tau"]) for r in records if r["scene"] in scene and Settings.same(r["settings"], s)]
    near = bool(taus) and tau_deck >= min(taus) - 0.01
    if near:
        changes["smagorinsky"] = s.cs
    if getattr(args, "precision", None) is None:
        changes["precision"] = s.precision
    if getattr(args, "bulk_tau", None) is None and near:
        changes["bulk_tau"] = s.bulk_tau
    if getattr(args, "interpolation", None) is None:
        changes["interpolation"] = s.interpolation
    verdict = "meets" if plan.meets_target else "does NOT meet (the most accurate measured)"
    at_re = f", Re {re:.3g}" if re is not None else ""
    print(f"accuracy map ({' + '.join(scene)} at d/dx {d_dx:g}, this deck {grain_d / fl.dx:.1f}{at_re}): {plan.record['label']} "
          f"{verdict} the target {100 * target:g} %, expected error {100 * plan.expected_error():.2f} %")
    if not near:
        print(f"  this deck runs at tau {tau_deck:.4f}, below the map's tau for it ({min(taus, default=0):.4f}): "
              f"Cs {fl.smagorinsky:g} and bulk_tau {fl.bulk_tau:g} of the scale kept (docs/accuracy_map.md)")
    return replace(fl, **changes)


def cmd_settling(args: argparse.Namespace) -> int:
    from lbmdem.experiments.pipelines import analyse_settling

    decks = _settling_decks(args)
    if not args.run:
        return 0
    from tqdm import tqdm

    for d in tqdm(decks, desc="settling runs", unit="run"):
        rc = _run(d, args, "lbm")
        if rc:
            print(f"run failed: {d.folder}", file=sys.stderr)
    res = analyse_settling([d.folder for d in decks], _out(args, "settling") / "analysis", target=args.target)
    for row in res["table"]:
        print(f"dx = {row['dx'] * 1e3:g} mm, Sk = {row['Sk']:g}: w_s = {row['w_s_mean']:.4f} m/s (n = {row['n']}), "
              f"C* = {row['C_star']:.2f}")
    if "calibration" in res:
        print("calibration:", res["calibration"])
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from lbmdem.analysis.calibration import calibrate_sk_table
    from lbmdem.experiments.pipelines import analyse_settling, is_dietrich_target, resolve_target, sweep_resolution

    if args.runs:
        res = analyse_settling(args.runs, Path(args.out or "calibration"), target=args.target)
    else:
        res = json.loads(Path(args.results).read_text())
    runs = [r for r in res["runs"] if "error" not in r]
    if not runs:
        print("no successful settling runs", file=sys.stderr)
        return 1
    dx0 = sweep_resolution(runs)
    sks = sorted({float(r["Sk"]) for r in runs if float(r["dx"]) == dx0})
    grains = sorted({str(r["grain"]) for r in runs if float(r["dx"]) == dx0})
    ws = np.full((len(sks), len(grains)), np.nan)
    for r in runs:
        if float(r["dx"]) == dx0:
            ws[sks.index(float(r["Sk"])), grains.index(str(r["grain"]))] = float(r["w_s"])
    target = resolve_target(args.target, runs)
    if is_dietrich_target(args.target):
        print(f"target: Dietrich (1982) natural-grain velocity of these {len(grains)} grains, {target:.4f} m/s")
    cal = calibrate_sk_table(sks, ws, target, args.target_err, n_boot=args.n_boot)
    print(cal.summary())
    return 0


def _flume_decks(args: argparse.Namespace) -> list[Any]:
    from lbmdem.experiments.decks import FluidSpec, check_navier_slip, flume_deck
    from lbmdem.experiments.scales import flume_u_max, params

    p = params(args.scale, "flume")
    slopes = p["slopes"] if args.sweep else (args.slope,)
    out = _out(args, "flume_spheres" if args.spheres else "flume")
    n = args.grains or p["n_grains"]
    if args.navier_slip is not None:
        try:
            check_navier_slip(args.navier_slip, p["W"])
        except ValueError as exc:
            sys.exit(f"--navier-slip {args.navier_slip:g}: {exc}")
    lib = None if args.spheres else _library(args, max(-(-n // p["max_uses"]), 1))
    decks = []
    for S in slopes:
        sk = p["sk"] if args.sk is None else args.sk
        fl = FluidSpec(dx=p["dx"], shrink=0.0 if args.spheres else sk, u_max=flume_u_max(p, S), mach=p["mach"],
                       smagorinsky=p["cs"], interpolation=args.interpolation or p.get("interpolation", "bouzidi"),
                       bulk_tau=_bulk_tau(args, p), mass_conserving=p.get("mass_conserving", False),
                       precision=_precision(args, p), **_collision(args))
        fl = _planned(args, "flume", fl, p["sphere_diameter"] if args.spheres else MEAN_D_O)
        folder = out / f"S{S:g}_sk{fl.shrink:g}"
        decks.append(flume_deck(folder, lib or [], fl, S, n_grains=n, L=p["L"], W=p["W"], H=p["H"],
                                max_uses=_max_uses(lib or [None], n, p["max_uses"]) if lib else p["max_uses"],
                                sim_time=p["sim_time"], seed=args.seed,
                                sphere_diameter=p["sphere_diameter"] if args.spheres else None,
                                rho_s=p["sphere_rho"] if args.spheres else 2471.0,
                                navier_slip=args.navier_slip))
    print(f"wrote {len(decks)} flume deck(s) under {out}")
    return decks


def cmd_status(args: argparse.Namespace) -> int:
    from lbmdem.experiments.status import format_status, run_status

    worst = 0
    for d in args.dirs:
        try:
            st = run_status(d)
        except FileNotFoundError as e:
            print(f"{d}: not a deck folder ({e})", file=sys.stderr)
            worst = 2
            continue
        print(format_status(st, args.np))
        worst = max(worst, 1 if st.errors else 0)
    return worst


def cmd_flume(args: argparse.Namespace) -> int:
    from lbmdem.experiments.pipelines import analyse_flume
    from lbmdem.experiments.scales import params, scale_of

    if args.resume:
        from lbmdem.experiments.decks import Deck
        from lbmdem.experiments.runner import find_executable, resume_deck

        d = Deck.load(args.resume)
        res = resume_deck(d, Path(args.exe) if args.exe else find_executable("lbm"), args.np)
        print(f"{d.folder}: exit {res.returncode} after {res.wall_s:.0f} s (log {res.log})")
        if res.returncode:
            return res.returncode
        # the averaging window of the scale the deck was written at, not of --scale's default
        scale = scale_of(d.meta, "flume") or args.scale
        r = analyse_flume(d.folder, t_average_from=params(scale, "flume")["t_average_from"])
        print(f"S = {r['slope']}: tau* = {r['tau_star']:.4f}, q* = {r['q_star']:.4g} (averaged from "
              f"t = {r['t_average_from']:g} s, the {scale} scale's window)")
        return 0
    decks = _flume_decks(args)
    if not args.run:
        return 0
    p = params(args.scale, "flume")
    for d in decks:
        if _run(d, args, "lbm"):
            continue
        r = analyse_flume(d.folder, t_average_from=p["t_average_from"])
        print(f"S = {r['slope']}: tau* = {r['tau_star']:.4f}, q* = {r['q_star']:.4g}")
    return 0


def cmd_orientation(args: argparse.Namespace) -> int:
    from lbmdem.experiments.pipelines import analyse_flume

    r = analyse_flume(args.folder, t_average_from=args.t_from)
    print(json.dumps(r.get("orientation", {}), indent=2, default=str)[:4000])
    return 0


def cmd_transport(args: argparse.Namespace) -> int:
    from lbmdem.analysis.flume import friction_from_repose
    from lbmdem.experiments.pipelines import transport_relation

    def load(dirs: list[str]) -> list[dict[str, Any]]:
        return [json.loads((Path(d) / "analysis" / "results.json").read_text()) for d in dirs]

    res = transport_relation(load(args.runs), Path(args.out or "transport"), args.c_star,
                             float(friction_from_repose(args.repose_deg)), float(friction_from_repose(args.sphere_repose_deg)),
                             load(args.sphere_runs or []))
    print(json.dumps({k: v for k, v in res.items() if k != "figures"}, indent=2, default=lambda o: o.tolist()))
    return 0


def cmd_analyse(args: argparse.Namespace) -> int:
    from lbmdem.experiments import pipelines

    if args.experiment == "settling":
        r = pipelines.analyse_settling(args.dirs, Path(args.out or "settling_analysis"), target=args.target)
        print(json.dumps(r["table"], indent=2))
        return 0
    for d in args.dirs:
        out = _run_analysis_folder(args.out, d, len(args.dirs))
        if args.experiment == "repose":
            r = pipelines.analyse_repose(d, out)
            print(f"{d}: repose angle {r['angle_deg']:.1f} +/- {r['stderr_deg']:.1f} deg")
        else:
            r = pipelines.analyse_flume(d, out, t_average_from=args.t_from, library=args.library)
            print(f"{d}: tau* = {r['tau_star']:.4f}, q* = {r['q_star']:.4g}")
    return 0


def _velocity_or_dietrich(text: str) -> float | str:
    from lbmdem.experiments.pipelines import is_dietrich_target

    if is_dietrich_target(text):
        return "dietrich"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a settling velocity in m/s or 'dietrich', got {text!r}") from None
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"target settling velocity must be > 0 m/s, got {text}")
    return v


def _run_analysis_folder(out: str | None, run: str, n_runs: int) -> Path | None:
    """Where one run's analysis goes: RUN/analysis by default; --out itself for one run,
    --out/<run folder name> for several."""
    if out is None:
        return None
    return Path(out) if n_runs == 1 else Path(out) / Path(run).resolve().name


def cmd_pipeline(args: argparse.Namespace) -> int:
    """Scans -> templates (lbmdem templates) -> repose, settling, flume decks -> runs -> plots."""
    import subprocess

    lib_dir = Path(args.out or "pipeline").resolve() / "templates"
    scans = Path(args.scans).resolve()
    files = [p for p in scans.rglob("*") if p.is_file()]
    exts = {p.suffix.lower() for p in files}
    if exts & {".stl", ".obj", ".ply"}:
        kind, extra = "from-mesh", []
    elif exts & {".tif", ".tiff", ".npy", ".raw"}:
        if args.voxel_size is None:
            print("CT stacks need --voxel-size (m)", file=sys.stderr)
            return 2
        kind, extra = "from-voxels", ["--voxel-size", str(args.voxel_size)]
    else:  # spherical-harmonic coefficient files (n m Re Im)
        kind, extra = "from-sh", []
    cmd = [sys.executable, "-m", "lbmdem", "templates", kind, str(scans), *extra, "--out", str(lib_dir),
           "--mean-deq", str(args.mean_deq)]
    print("templates:", " ".join(cmd))
    rc = subprocess.call(cmd, cwd=REPO / "scripts")
    if rc:
        print("template generation failed (see `lbmdem templates --help`)", file=sys.stderr)
        return rc
    base = Path(args.out or "pipeline")
    common = ["--scale", args.scale, "--library", str(lib_dir), "--np", str(args.np)] + (["--run"] if args.run else [])
    steps = [["repose", "--out", str(base / "repose")] + common,
             ["settling", "--out", str(base / "settling"), "--study", "sk"] + common,
             ["flume", "--out", str(base / "flume"), "--sweep"] + common]
    for s in steps:
        ns = build_parser_for_pipeline().parse_args(s)
        rc = ns.func(ns)
        if rc:
            return rc
    return 0


def cmd_cost(args: argparse.Namespace) -> int:
    """Paper-scale cost of every experiment from measured (or given) speeds."""
    import math

    from lbmdem.experiments.runner import (coupled_bench, estimate_cost, lbm_time_step, measure_lbm_speed,
                                           measure_step_time, mlups_from_docs)
    from lbmdem.experiments.scales import params

    bench = None if (args.mlups or args.lbm_log) else coupled_bench(Path(args.bench_results))
    if args.mlups:
        mlups, msrc = args.mlups, "given"
    elif args.lbm_log:
        mlups, msrc = measure_lbm_speed(args.lbm_log)["mlups_per_core"], f"measured from {args.lbm_log}"
    elif bench is not None and bench.fluid_mlups_per_core:
        mlups, msrc = bench.fluid_mlups_per_core, (f"the flume's fluid alone in {bench.source.name}, {bench.cpu}, "
                                                   "single precision: the settling decks run double, 1.7-2.2x "
                                                   "slower (docs/fix_lbm_fluid.md), so read their figures as "
                                                   "lower bounds or pass --mlups")
    elif mlups_from_docs(REPO / "docs" / "performance.md"):
        mlups, msrc = mlups_from_docs(REPO / "docs" / "performance.md"), "docs/performance.md"
    else:
        mlups, msrc = 5.0, "default guess"
    if args.us_per_sphere_step:
        us, usrc = args.us_per_sphere_step, "given"
    elif args.log:
        us, usrc = measure_step_time(args.log)["us_per_sphere_step"], f"measured from {args.log}"
    else:
        us, usrc = 1.0, "default guess"
    print(f"LBM {mlups:.3g} MLUPS per core ({msrc}); DEM {us:.3g} us per sphere-step ({usrc})")
    total = 0.0
    p = params("paper", "flume")
    nodes = int(round(p["L"] / p["dx"]) * round(p["W"] / p["dx"]) * round(p["H"] / p["dx"]))  # lattice_extent()
    deck_json = REPO / "inputs" / "flume" / "paper" / "S0.05_sk0.7" / "deck.json"
    dem_dt = args.dem_dt or (float(json.loads(deck_json.read_text())["dt"]) if deck_json.is_file() else 1e-5)
    every = max(1, math.floor(lbm_time_step(p["dx"], p["u_max"], p.get("mach", 0.1)) / dem_dt * (1 + 1e-9)))
    n_lbm = int(round(p["sim_time"] / (every * dem_dt)))
    n_flume = len(p["slopes"]) * 4  # Sk 0.70, 0.55, 0.00 and the sphere flume
    if bench is not None:  # the whole coupled step, measured: DEM and coupling included
        core_h = n_lbm * nodes * bench.core_s_per_node_update / 3600
        print(f"flume run (3.1, {p['sim_time']:g} s): {core_h:.1f} core-hours = {n_lbm:,} LBM steps x "
              f"{bench.ms_per_lbm_step:.1f} ms on {bench.ranks} ranks (the coupled step at Sk {bench.sk:g}, "
              f"{bench.source.name}, {bench.cpu}; {every} DEM steps of {dem_dt:.3g} s per LBM step), "
              f"{core_h / bench.ranks:.1f} h on {bench.ranks} cores")
    else:
        c1 = estimate_cost(nodes, p["sim_time"], p["dx"], dem_dt, p["n_grains"] * 20, mlups, us, p["u_max"],
                           p.get("mach", 0.1))
        core_h = c1.core_h
        print(f"flume run (3.1, {p['sim_time']:g} s): {c1.summary()}")
    print(f"  slope sweep {len(p['slopes'])} slopes x (Sk 0.70, 0.55, 0.00, spheres) = {n_flume} runs: "
          f"{n_flume * core_h:,.0f} core-hours")
    total += n_flume * core_h
    s = params("paper", "settling")
    for k, dx in enumerate(s["resolutions"]):
        nodes_s = int(round(s["box"][0] / dx) * round(s["box"][1] / dx) * round(s["box"][2] / dx))
        cs = estimate_cost(nodes_s, s["sim_time"], dx, dem_dt, 20, mlups, us, s["u_max"])
        n_runs = s["resolution_grains"] + (s["sk_grains"] * len(s["sk_values"]) if k == 0 else 0)
        print(f"settling run dx = {dx * 1e3:g} mm: {cs.summary()}; x {n_runs} runs = {n_runs * cs.core_h:,.0f} core-hours")
        total += n_runs * cs.core_h
    r = params("paper", "repose")
    steps = (r["pour_time"] + r["settle_time"]) / dem_dt
    rep = r["n_grains"] * 20 * 0.6 * steps * us * 1e-6 / 3600  # ~60 % of the grains in the box on average
    print(f"repose (dry, {r['n_grains']} grains, {r['pour_time'] + r['settle_time']:g} s): {rep:,.1f} core-hours")
    total += rep
    print(f"paper total: {total:,.0f} core-hours")
    return 0


def _common(p: argparse.ArgumentParser, scale: bool = True) -> None:
    if scale:
        p.add_argument("--scale", choices=("quick", "paper"), default="quick", help="experiment size (default quick)")
    p.add_argument("--library", help="template library folder (default multisphere_templates/; synthetic if empty)")
    p.add_argument("--out", help="output folder (default inputs/<experiment>/<scale>)")
    p.add_argument("--run", action="store_true", help="run the decks after writing them, then analyse")
    p.add_argument("--np", type=int, default=1, help="MPI ranks (mpirun -np N)")
    p.add_argument("--exe", help="LIGGGHTS executable (default build/liggghts_lbm, or stock liggghts for repose)")
    p.add_argument("--seed", type=int, default=1, help="random seed (template choice, insertion)")
    p.add_argument("--grains", type=int, help="override the number of grains")
    p.add_argument("--damping", type=float, help="contact damping (kg/s), default the paper's 0.03 (sensitivity runs)")


def _collision_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--collision", choices=("trt", "bgk"),
                   help="fix lbm/fluid collision (default trt); at the grains' Reynolds number BGK's odd rate settles "
                        "a sphere 17 %% below Brown & Lawler where TRT's 3/16 gives 27 %% (docs/accuracy_map.md, "
                        "sphere_water)")
    p.add_argument("--magic", type=_positive_float,
                   help="TRT magic parameter of fix lbm/fluid (default 3/16; small values give the odd moments "
                        "BGK's rate)")


def _collision(args: argparse.Namespace) -> dict[str, Any]:
    """FluidSpec fields of --collision / --magic (absent from the pipelines' namespaces: the defaults)."""
    collision, magic = getattr(args, "collision", None) or "trt", getattr(args, "magic", None)
    if magic is not None and collision != "trt":
        sys.exit("--magic applies to --collision trt only")
    from lbmdem.experiments.decks import TRT_MAGIC

    return {"collision": collision, "magic": TRT_MAGIC if magic is None else magic}


def _positive_float(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _target_error(p: argparse.ArgumentParser) -> None:
    p.add_argument("--target-error", type=float,
                   help="take the fluid knobs (Mach, LES, bulk viscosity, precision, link rule, geometry tolerance) "
                        "from the cheapest setting of the cost/accuracy map that meets this relative error at the "
                        "deck's resolution (lbmdem plan, docs/accuracy_map.md); default: the scale's settings")
    p.add_argument("--accuracy-map", default=str(REPO / "docs" / "results" / "accuracy_map.json"),
                   help="the map that --target-error reads")


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    top = subparsers.add_parser("experiments", help="the paper's experiments: decks, runs, analysis, plots",
                                description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_subcommands(top)


def _add_subcommands(top: argparse.ArgumentParser) -> None:
    sub = top.add_subparsers(dest="experiment_command", required=True)

    p = sub.add_parser("repose", help="dry pouring onto a rough table; angle of repose (paper 2.3)")
    _common(p, scale=False)
    p.add_argument("--scale", choices=("quick", "medium", "paper"), default="quick",
                   help="experiment size (default quick; medium: 500 grains)")
    p.add_argument("--spheres", action="store_true",
                   help="pour glass spheres (the sphere flume's diameter and density; mu_o of eq. 4) instead of "
                        "grains, as many as give the grain pile's solid volume (--grains N: N spheres); "
                        "default --out inputs/repose/<scale>_spheres")
    p.set_defaults(func=cmd_repose)

    p = sub.add_parser("settling", help="single-grain settling in still water: resolution study and Sk sweep")
    _common(p)
    p.add_argument("--study", choices=("resolution", "sk", "both"), default="both")
    p.add_argument("--sk", type=float, nargs="*", help="Sk values of the sweep (default from the scale)")
    p.add_argument("--target", type=_velocity_or_dietrich, default=0.286,
                   help="Sk calibration target: measured mean settling velocity (m/s) or 'dietrich' (see calibrate-sk)")
    p.add_argument("--bulk-tau", type=float,
                   help="bulk relaxation time of fix lbm/fluid (Dellar 2001; default the scale's, 0 = off); "
                        "use the flume's value to calibrate Sk with the flume's fluid model (docs/coupling.md)")
    p.add_argument("--precision", choices=("double", "single"),
                   help="population storage of fix lbm/fluid (default double; single: 1.7-2.2x faster, settling "
                        "and drag equal to 1e-5, docs/lbm_core.md \"Precision\")")
    _collision_options(p)
    _target_error(p)
    p.set_defaults(func=cmd_settling)

    p = sub.add_parser("calibrate-sk", help="Sk from a target settling velocity (Brent + bootstrap over grains)")
    p.add_argument("results", nargs="?", help="results.json of `experiments analyse settling`")
    p.add_argument("--runs", nargs="*", help="settling run folders instead of a results file")
    p.add_argument("--target", type=_velocity_or_dietrich, default=0.286,
                   help="target mean settling velocity (m/s), or 'dietrich': the mean Dietrich (1982) natural-grain "
                        "velocity (P = 3.5) of the swept grains, when no measurement of them exists")
    p.add_argument("--target-err", type=float, default=0.0, help="standard error of the target (m/s)")
    p.add_argument("--n-boot", type=int, default=2000)
    p.add_argument("--out")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("flume", help="periodic narrow flume, bedload transport (paper 3.1, 3.2)")
    _common(p)
    p.add_argument("--slope", type=float, default=0.05, help="slope S = tan(theta)")
    p.add_argument("--sweep", action="store_true", help="all slopes of the scale")
    p.add_argument("--sk", type=float, help="shrinkage coefficient (default the scale's calibrated 0.70)")
    p.add_argument("--spheres", action="store_true", help="glass-sphere reference flume")
    p.add_argument("--navier-slip", type=float, metavar="B",
                   help="slip length of the side walls' Navier rule in m (fix lbm/fluid `boundary y navier B`; "
                        "default decks.FLUME_NAVIER_SLIP_DX = 0.5 lattice spacings; its effect on the bed shear "
                        "stress: docs/experiments.md, 'Where the drive goes')")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue the run in RUN_DIR (a flume deck folder) from its newest complete restart file "
                        "(the main run writes one every 0.5 s simulated), then analyse it")
    p.add_argument("--interpolation", choices=("bouzidi", "simple"),
                   help="lbm/couple link rule (default the scale's, see scales.py and docs/experiments.md)")
    p.add_argument("--bulk-tau", type=float,
                   help="bulk relaxation time of fix lbm/fluid (Dellar 2001; default the scale's 1.0, 0 = off); "
                        "damps the sound waves behind the contact instability of light grains (docs/coupling.md)")
    p.add_argument("--precision", choices=("double", "single"),
                   help="population storage of fix lbm/fluid (default single for the flume: bed shear stress "
                        "equal to double to 2e-5, the coupled step 1.2x faster; docs/accuracy_map.md)")
    _collision_options(p)
    _target_error(p)
    p.set_defaults(func=cmd_flume)

    p = sub.add_parser("orientation", help="orientation PDFs, flights, ascending/descending of a flume run (3.3)")
    p.add_argument("folder")
    p.add_argument("--t-from", type=float, default=10.0, help="start of the averaging window (s)")
    p.set_defaults(func=cmd_orientation)

    p = sub.add_parser("transport", help="q* vs tau*, sphere fit of eq. 5 and the C*/mu* collapse")
    p.add_argument("--runs", nargs="+", required=True, help="analysed flume run folders (grains)")
    p.add_argument("--sphere-runs", nargs="*", help="analysed sphere flume run folders")
    p.add_argument("--c-star", type=float, required=True)
    p.add_argument("--repose-deg", type=float, required=True, help="repose angle of the grains")
    p.add_argument("--sphere-repose-deg", type=float, required=True, help="repose angle of the spheres")
    p.add_argument("--out")
    p.set_defaults(func=cmd_transport)

    p = sub.add_parser("analyse", help="analysis and plots of existing runs")
    p.add_argument("experiment", choices=("repose", "settling", "flume"))
    p.add_argument("dirs", nargs="+")
    p.add_argument("--out", help="analysis folder (default RUN/analysis; with several runs, OUT/<run folder name>; "
                                 "settling: one folder for the set, default settling_analysis)")
    p.add_argument("--target", type=_velocity_or_dietrich, default=0.286,
                   help="settling: Sk calibration target (m/s) or 'dietrich'")
    p.add_argument("--t-from", type=float, default=10.0, help="flume: start of the averaging window (s)")
    p.add_argument("--library", default=None,
                   help="flume: the template library the run used (-var lib DIR), for a run folder copied away "
                        "from its deck (default: where the deck names it, then the shipped library)")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("pipeline", help="scans -> templates -> decks -> runs -> plots")
    p.add_argument("scans", help="folder of grain scans (CT stacks, meshes, SH files)")
    p.add_argument("--voxel-size", type=float, help="voxel size of CT stacks (m)")
    p.add_argument("--mean-deq", type=float, default=3.9e-3, help="scale the library to this mean d_eq (m)")
    p.add_argument("--scale", choices=("quick", "paper"), default="quick")
    p.add_argument("--out")
    p.add_argument("--run", action="store_true")
    p.add_argument("--np", type=int, default=1)
    p.set_defaults(func=cmd_pipeline)

    p = sub.add_parser("status", help="where a run stands: step, speed, time to go, Mach, newest restart")
    p.add_argument("dirs", nargs="+", help="deck folders (with deck.json) of runs in progress or stopped")
    p.add_argument("--np", type=int, default=2, help="MPI ranks named in the resume command it prints")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("cost", help="paper-scale cost (core-hours) from measured step times")
    p.add_argument("--mlups", type=float, help="LBM speed, MLUPS per core (default docs/performance.md, else 5)")
    p.add_argument("--us-per-sphere-step", type=float, help="DEM speed (microseconds per sphere-step)")
    p.add_argument("--log", help="a finished LIGGGHTS log to measure the DEM speed from")
    p.add_argument("--lbm-log", help="a finished coupled (liggghts_lbm) log to measure MLUPS per core from")
    p.add_argument("--dem-dt", type=float, default=None,
                   help="DEM time step of the paper-scale runs (s; default the shipped paper flume deck's)")
    p.add_argument("--bench-results", default=str(REPO / "docs" / "results"),
                   help="folder of bench_coupled_flume_*.txt: the newest one's coupled step prices the flume runs "
                        "(unless --mlups or --lbm-log is given)")
    p.set_defaults(func=cmd_cost)


def build_parser_for_pipeline() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lbmdem experiments")
    _add_subcommands(p)
    return p
