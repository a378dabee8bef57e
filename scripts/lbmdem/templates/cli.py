"""``lbmdem templates ...``: multisphere templates from scans, libraries, decks and plots."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from lbmdem.templates.errors import TemplateError

UNITS = {"m": 1.0, "mm": 1.0e-3, "um": 1.0e-6, "cm": 1.0e-2}
DEFAULT_SH_DIR = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "gravel_sh" / "IN-coarse"


def _handler(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """Print TemplateError messages and exit 2 (project convention)."""

    def wrapped(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except TemplateError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    wrapped.__doc__ = fn.__doc__
    return wrapped


def _fit_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("fit")
    g.add_argument("--n-spheres", type=int, default=20, help="maximum spheres per grain (paper: 20)")
    g.add_argument("--target-fraction", type=float, default=None,
                   help="stop early once the union covers this fraction of the scan volume")
    g.add_argument("--prune-tolerance", type=float, default=0.3,
                   help="candidate pruning tolerance in voxels (0 = exact greedy over all centres)")
    g.add_argument("--stride", type=int, default=1, help="keep candidate centres on every STRIDE-th voxel only")
    o = p.add_argument_group("output")
    o.add_argument("-o", "--out", type=Path, required=True, help="output folder (templates, metadata.csv, index.json)")
    s = o.add_mutually_exclusive_group()
    s.add_argument("--deq", type=float, help="scale each grain to this union volume-equivalent diameter (m)")
    s.add_argument("--mean-deq", type=float, help="one common scale so the mean union d_eq is this (m)")
    s.add_argument("--scale", type=float, help="multiply all lengths by this factor")
    o.add_argument("--png", action="store_true", help="per-grain PNG of scan vs multisphere from 3 directions")
    o.add_argument("--vtk", action="store_true", help="also write <name>.vtk of each multisphere")
    o.add_argument("--stl", action="store_true", help="also write <name>.stl of each multisphere")
    o.add_argument("--histograms", action="store_true", help="write histograms.png of the library")
    o.add_argument("--force", action="store_true", help="overwrite existing outputs")
    o.add_argument("-j", "--workers", type=int, default=None, help="parallel processes (default: all cores)")
    o.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check_options(args: argparse.Namespace) -> None:
    if args.n_spheres < 1:
        raise TemplateError(f"--n-spheres must be >= 1, got {args.n_spheres}")
    if args.target_fraction is not None and not 0 < args.target_fraction <= 1:
        raise TemplateError(f"--target-fraction must be in (0, 1], got {args.target_fraction}")
    if args.stride < 1:
        raise TemplateError("--stride must be >= 1")
    for k in ("deq", "mean_deq", "scale"):
        v = getattr(args, k, None)
        if v is not None and not v > 0:
            raise TemplateError(f"--{k.replace('_', '-')} must be positive, got {v}")


def _expand(paths: Sequence[Path], suffixes: tuple[str, ...] | None, what: str) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if not p.exists():
            raise TemplateError(f"{what} not found", p)
        if p.is_dir() and suffixes is not None:
            found = sorted(q for q in p.iterdir() if q.suffix.lower() in suffixes)
            if not found:
                raise TemplateError(f"folder holds no {what} ({', '.join(suffixes)})", p)
            out += found
        else:
            out.append(p)
    return out


def _run(args: argparse.Namespace, jobs: list[Any], info: dict[str, Any]) -> int:
    from lbmdem.templates.library import INDEX_NAME, METADATA_NAME, TEMPLATE_SUFFIX, check_writable, write_library
    from lbmdem.templates.pipeline import FitOptions, run_jobs, scale_results
    from lbmdem.templates.plots import plot_histograms

    _check_options(args)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    planned = [out / (j.name + TEMPLATE_SUFFIX) for j in jobs] + [out / INDEX_NAME, out / METADATA_NAME]
    if args.png:
        planned += [out / f"{j.name}.png" for j in jobs]
        for j in jobs:
            j.png = out / f"{j.name}.png"
    check_writable(planned, args.force)
    opts = FitOptions(args.n_spheres, args.target_fraction, args.prune_tolerance, args.stride)
    t0 = time.perf_counter()
    results = run_jobs(jobs, opts, args.workers, progress=not args.no_progress)
    results = scale_results(results, args.mean_deq, args.deq, args.scale)
    info = {**info, "command": "lbmdem " + " ".join(sys.argv[1:]) if sys.argv else "", "n_spheres": args.n_spheres,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    write_library(out, results, info, force=args.force, vtk=args.vtk, stl=args.stl)
    if args.histograms:
        rows = [r.descriptors for r in results]
        plot_histograms(rows, out / "histograms.png", f"{len(rows)} templates in {out.name}")
    _summary(results, time.perf_counter() - t0)
    return 0


def _summary(results: Sequence[Any], wall: float) -> None:
    d = [r.descriptors for r in results]
    m = lambda k: float(np.nanmean([x[k] for x in d]))  # noqa: E731
    print(f"{len(d)} templates in {wall:.1f} s: mean V_union/V_scan {m('volume_ratio'):.3f}, "
          f"S_f scan {m('Sf_scan'):.3f}, multisphere {m('Sf_ms'):.3f}, d_eq union {m('d_eq_union') * 1e3:.3f} mm")


def cmd_from_sh(args: argparse.Namespace) -> int:
    """Templates from spherical-harmonic ``n m Re Im`` files (or folders of them)."""
    from lbmdem.templates.pipeline import GrainJob
    from lbmdem.templates.sh import load_sh_grains

    files = _expand(args.paths, (".dat", ".txt", ".anm"), "spherical-harmonic files")
    files = [f for f in files if not f.name.endswith(("-geom.dat", "-info.dat"))]
    jobs = [GrainJob(f.stem, load_sh_grains, {"path": str(f), "resolution": args.resolution,
                                              "voxel_size": args.voxel_size, "unit": UNITS[args.unit]})
            for f in files]
    return _run(args, jobs, {"source": [str(p) for p in args.paths], "kind": "spherical harmonics",
                             "resolution": args.resolution})


def cmd_from_voxels(args: argparse.Namespace) -> int:
    """Templates from CT voxel stacks (.tif/.tiff, folder of slices, .npy, raw)."""
    from lbmdem.templates.io_voxels import load_voxel_grains
    from lbmdem.templates.pipeline import GrainJob

    if args.voxel_size is None or args.voxel_size <= 0:
        raise TemplateError("--voxel-size (positive, in --unit) is required for voxel input")
    h = args.voxel_size * UNITS[args.unit]
    jobs = []
    for p in args.paths:
        if not p.exists():
            raise TemplateError("voxel file or folder not found", p)
        stem = p.name if p.is_dir() else p.stem
        jobs.append(GrainJob(stem, load_voxel_grains, {
            "path": str(p), "voxel_size": h, "threshold": args.threshold, "labels": args.labels,
            "label_ids": args.label_ids, "shape": args.shape, "dtype": args.dtype, "order": args.order}))
    return _run(args, jobs, {"source": [str(p) for p in args.paths], "kind": "voxels", "voxel_size_m": h})


def cmd_from_mesh(args: argparse.Namespace) -> int:
    """Templates from watertight surface meshes (STL, OBJ, PLY)."""
    from lbmdem.templates.io_mesh import MESH_SUFFIXES, load_mesh_grains
    from lbmdem.templates.pipeline import GrainJob

    files = _expand(args.paths, MESH_SUFFIXES, "mesh files")
    vs = None if args.voxel_size is None else args.voxel_size * UNITS[args.unit]
    jobs = [GrainJob(f.stem, load_mesh_grains, {"path": str(f), "unit": UNITS[args.unit],
                                                "resolution": args.resolution, "voxel_size": vs,
                                                "repair": args.repair}) for f in files]
    return _run(args, jobs, {"source": [str(p) for p in args.paths], "kind": "mesh"})


def cmd_generate(args: argparse.Namespace) -> int:
    """Seeded synthetic grains (random SH perturbations of real parents) -> templates."""
    from lbmdem.templates.pipeline import GrainJob
    from lbmdem.templates.synthetic import load_synthetic_grains, read_parents

    if args.count < 1:
        raise TemplateError("--count must be >= 1")
    read_parents(args.parents)  # validate early
    sh_dir = None
    if args.save_sh:
        sh_dir = args.out / "sh"
        sh_dir.mkdir(parents=True, exist_ok=True)
    jobs = [GrainJob(f"synthetic-{args.seed}-{k:05d}", load_synthetic_grains,
                     {"parent_dir": str(args.parents), "seed": args.seed, "index": k, "eps": args.eps,
                      "eps_low": args.eps_low,
                      "resolution": args.resolution,
                      "sh_out": None if sh_dir is None else str(sh_dir / f"synthetic-{args.seed}-{k:05d}.dat")})
            for k in range(args.start, args.start + args.count)]
    return _run(args, jobs, {"kind": "synthetic", "parents": str(args.parents), "seed": args.seed,
                             "eps": args.eps, "eps_low": args.eps_low, "resolution": args.resolution})


def cmd_library(args: argparse.Namespace) -> int:
    """Build the default library: real SH grains + seeded synthetic grains, one common scale so the
    real grains' mean union d_eq is --mean-deq (paper: 3.9 mm)."""
    from lbmdem.templates.library import INDEX_NAME, METADATA_NAME, TEMPLATE_SUFFIX, check_writable, write_library
    from lbmdem.templates.pipeline import FitOptions, GrainJob, run_jobs
    from lbmdem.templates.plots import plot_histograms
    from lbmdem.templates.sh import load_sh_grains
    from lbmdem.templates.synthetic import load_synthetic_grains, read_parents

    _check_options(args)
    if args.deq is not None or args.scale is not None:
        raise TemplateError("library uses one common scale: give --mean-deq, not --deq/--scale")
    real = [f for f in _expand([args.sh_dir], (".dat",), "spherical-harmonic files")
            if not f.name.endswith(("-geom.dat", "-info.dat"))]
    read_parents(args.sh_dir)
    jobs = [GrainJob(f.stem, load_sh_grains, {"path": str(f), "resolution": args.resolution}) for f in real]
    jobs += [GrainJob(f"synthetic-{args.seed}-{k:05d}", load_synthetic_grains,
                      {"parent_dir": str(args.sh_dir), "seed": args.seed, "index": k, "eps": args.eps,
                       "eps_low": args.eps_low, "resolution": args.synthetic_resolution})
             for k in range(args.synthetic)]
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    planned = [out / (j.name + TEMPLATE_SUFFIX) for j in jobs] + [out / INDEX_NAME, out / METADATA_NAME,
                                                                   out / "histograms.png"]
    if args.png:
        (out / "png").mkdir(exist_ok=True)
        for j in jobs[:len(real)]:
            j.png = out / "png" / f"{j.name}.png"
            planned.append(j.png)
    check_writable(planned, args.force)
    opts = FitOptions(args.n_spheres, args.target_fraction, args.prune_tolerance, args.stride)
    t0 = time.perf_counter()
    results = run_jobs(jobs, opts, args.workers, progress=not args.no_progress)
    n_real = len(real)
    factor = args.mean_deq / float(np.mean([r.descriptors["d_eq_union"] for r in results[:n_real]]))
    results = [r.scaled(factor) for r in results]
    info = {"kind": "default library", "command": "lbmdem " + " ".join(sys.argv[1:]),
            "real_grains": n_real, "synthetic_grains": args.synthetic, "seed": args.seed, "eps": args.eps,
            "eps_low": args.eps_low,
            "resolution": args.resolution, "synthetic_resolution": args.synthetic_resolution, "scale_factor": factor, "mean_deq_real_m": args.mean_deq,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    write_library(out, results, info, force=args.force, vtk=args.vtk, stl=args.stl)
    plot_histograms([r.descriptors for r in results], out / "histograms.png",
                    f"{n_real} real + {args.synthetic} synthetic templates")
    _summary(results[:n_real], time.perf_counter() - t0)
    _summary(results, time.perf_counter() - t0)
    return 0


def cmd_deck(args: argparse.Namespace) -> int:
    """LIGGGHTS deck fragment: one particletemplate/multisphere per shape + a number-based distribution."""
    from lbmdem.templates.library import check_writable, deck_fragment

    if args.particles < 1:
        raise TemplateError("--particles must be >= 1")
    text = deck_fragment(args.library, args.particles, n_templates=args.max_templates,
                         max_per_shape=args.max_per_shape, density=args.density, atom_type=args.atom_type,
                         ntry=args.ntry, seed=args.seed, use_mass=args.use_mass,
                         relative_to=None if args.output is None or args.absolute else args.output.parent,
                         batch_size=args.batch_size, insert=args.insert, run=args.run)
    if args.output is None:
        sys.stdout.write(text)
    else:
        check_writable([args.output], args.force)
        args.output.write_text(text)
        print(f"wrote {args.output}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """Histograms (S_f, volume ratio, d_o, sphere count) of a library's metadata.csv."""
    from lbmdem.templates.library import METADATA_NAME, check_writable, read_metadata
    from lbmdem.templates.plots import plot_histograms

    meta = args.library / METADATA_NAME if args.library.is_dir() else args.library
    rows = read_metadata(meta)
    png = args.output or meta.parent / "histograms.png"
    check_writable([png], args.force)
    plot_histograms(rows, png, f"{len(rows)} templates in {meta.parent.name}")
    print(f"wrote {png}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``templates`` with its sub-commands to the top-level CLI."""
    top = subparsers.add_parser("templates", help="multisphere templates from scans (paper section 2.1)",
                                description="Greedy multisphere templates (Li et al. 2015 / Rushlow 2020) from CT "
                                            "voxels, meshes or spherical harmonics; libraries, decks, plots.")
    sub = top.add_subparsers(dest="templates_command", required=True)

    p = sub.add_parser("from-sh", help="spherical-harmonic files (n m Re Im)", description=cmd_from_sh.__doc__)
    p.add_argument("paths", nargs="+", type=Path, help="files or folders")
    p.add_argument("--resolution", type=int, default=100, help="voxels across the longest axis-aligned span")
    p.add_argument("--voxel-size", type=float, default=None, help="voxel size in metres (overrides --resolution)")
    p.add_argument("--unit", choices=sorted(UNITS), default="mm", help="length unit of the coefficients")
    _fit_args(p)
    p.set_defaults(func=_handler(cmd_from_sh))

    p = sub.add_parser("from-voxels", help="CT voxel stacks", description=cmd_from_voxels.__doc__)
    p.add_argument("paths", nargs="+", type=Path, help=".tif/.tiff, folder of TIFF slices, .npy or raw files")
    p.add_argument("--voxel-size", type=float, required=True, help="voxel edge length in --unit")
    p.add_argument("--unit", choices=sorted(UNITS), default="m")
    p.add_argument("--threshold", type=float, help="grain where value >= threshold (grey images)")
    p.add_argument("--labels", action="store_true", help="label image: one grain per non-zero label")
    p.add_argument("--label-ids", type=int, nargs="+", help="only these labels")
    p.add_argument("--shape", type=int, nargs=3, metavar=("NX", "NY", "NZ"), help="raw binary shape")
    p.add_argument("--dtype", help="raw binary dtype (e.g. uint8, uint16, <f4)")
    p.add_argument("--order", choices=("C", "F"), default="C", help="raw binary memory order")
    _fit_args(p)
    p.set_defaults(func=_handler(cmd_from_voxels))

    p = sub.add_parser("from-mesh", help="STL/OBJ/PLY surface meshes", description=cmd_from_mesh.__doc__)
    p.add_argument("paths", nargs="+", type=Path, help="mesh files or folders")
    p.add_argument("--unit", choices=sorted(UNITS), default="mm", help="length unit of the mesh coordinates")
    p.add_argument("--resolution", type=int, default=100, help="voxels across the longest bounding-box side")
    p.add_argument("--voxel-size", type=float, default=None, help="voxel size in --unit (overrides --resolution)")
    p.add_argument("--repair", action="store_true", help="try to fill holes of non-watertight meshes")
    _fit_args(p)
    p.set_defaults(func=_handler(cmd_from_mesh))

    p = sub.add_parser("generate", help="seeded synthetic natural-looking grains", description=cmd_generate.__doc__)
    p.add_argument("--parents", type=Path, default=DEFAULT_SH_DIR, help="folder of real SH grains")
    p.add_argument("--count", type=int, required=True, help="number of grains")
    p.add_argument("--start", type=int, default=0, help="first grain index (grains are independent of count)")
    p.add_argument("--seed", type=int, default=2023)
    p.add_argument("--eps", type=float, default=0.4, help="perturbation amplitude of degrees > 2, in [0, 1]")
    p.add_argument("--eps-low", type=float, default=0.0, help="perturbation amplitude of degrees <= 2")
    p.add_argument("--resolution", type=int, default=100)
    p.add_argument("--save-sh", action="store_true", help="also write the SH coefficients to OUT/sh/")
    _fit_args(p)
    p.set_defaults(func=_handler(cmd_generate))

    p = sub.add_parser("library", help="build the default library (real + synthetic)", description=cmd_library.__doc__)
    p.add_argument("--sh-dir", type=Path, default=DEFAULT_SH_DIR, help="real SH grains")
    p.add_argument("--synthetic", type=int, default=600, help="number of synthetic grains")
    p.add_argument("--synthetic-resolution", type=int, default=70,
                   help="voxels across the longest span for the synthetic grains (real: --resolution)")
    p.add_argument("--seed", type=int, default=2023)
    p.add_argument("--eps", type=float, default=0.4, help="perturbation amplitude of degrees > 2")
    p.add_argument("--eps-low", type=float, default=0.0, help="perturbation amplitude of degrees <= 2")
    p.add_argument("--resolution", type=int, default=100)
    _fit_args(p)
    p.set_defaults(mean_deq=3.9e-3)
    p.set_defaults(func=_handler(cmd_library))

    p = sub.add_parser("deck", help="LIGGGHTS fragment for a library", description=cmd_deck.__doc__)
    p.add_argument("library", type=Path, help="library folder (with index.json)")
    p.add_argument("--particles", type=int, required=True, help="particles to insert")
    p.add_argument("--max-templates", type=int, default=None,
                   help="cap distinct templates (LIGGGHTS init cost grows ~K^3 with K templates; docs/templates.md, 'Init cost')")
    p.add_argument("--max-per-shape", type=int, default=2, help="most particles per shape (paper: 2)")
    p.add_argument("--density", type=float, default=2650.0, help="grain density kg/m^3")
    p.add_argument("--atom-type", type=int, default=1)
    p.add_argument("--ntry", type=int, default=100000, help="LIGGGHTS Monte Carlo samples per template")
    p.add_argument("--seed", type=int, default=15485863, help="prime > 10000; template seeds follow it")
    p.add_argument("--use-mass", action="store_true",
                   help="pass our voxel mass and inertia (mass/inertia_tensor/use_density)")
    p.add_argument("--batch-size", type=int, default=None,
                   help="define/insert/unfix templates in batches of this many (workaround for many templates)")
    p.add_argument("--insert", default=None,
                   help="insertion fix per batch, a format string with {id} {dist} {seed} {n} {b}, e.g. "
                        "'fix {id} all insert/pack seed {seed} distributiontemplate {dist} insert_every once "
                        "overlapcheck yes region ins{b} particles_in_region {n} ntry_mc 10000' (one region "
                        "per batch: particles_in_region counts particles already inside)")
    p.add_argument("--run", default="run 1", help="command after each batch's insertion (default 'run 1')")
    p.add_argument("--absolute", action="store_true", help="absolute template paths (default: relative to output)")
    p.add_argument("--output", type=Path, default=None, help="file to write (default: stdout)")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=_handler(cmd_deck))

    p = sub.add_parser("plot", help="library histograms PNG", description=cmd_plot.__doc__)
    p.add_argument("library", type=Path, help="library folder or its metadata.csv")
    p.add_argument("--output", type=Path, default=None, help="PNG (default: LIBRARY/histograms.png)")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=_handler(cmd_plot))
