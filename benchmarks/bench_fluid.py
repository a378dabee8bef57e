#!/usr/bin/env python3
"""Fluid-kernel benchmark: our D3Q19 core vs lbmpy's in-place AA kernels, against the bandwidth limit.

A measurement script (prints figures; not a test). It

  1. runs the C++ driver ``bench_lbm_kernel`` (benchmarks/bench_lbm_kernel.cpp)
     under ``mpirun -np R`` for each R in --ranks: the full time step (halo
     exchange + box-face walls + fused stream-collide) on the periodic N^3 box
     and on the flume lattice 240 x 300 x 22 (with walls), for each collision
     variant (trt, trt_les, trt_les_bulk, bgk, ...) and precision (double,
     single; drivers that print no "precision" are taken as double), plus
     STREAM-like bandwidth tests (copy, triad, copy19, ..., inplace19 and
     inplace19_f32: 19 arrays read and written in place, the AA pattern);
  2. in the same run, generates lbmpy's OpenMP kernels for the same lattices:
     D3Q19, compressible, second-order polynomial equilibrium (as ours;
     continuous_equilibrium=False), SoA 'fzyx' layout, in-place AA streaming pattern
     (one population array, two kernels -- Timestep.EVEN and Timestep.ODD --
     applied alternately), TRT with magic parameter 3/16, SRT + Smagorinsky
     (C_s = 0.1) and plain SRT (tau = 0.53), double and single precision,
     AVX-512/AVX2 vectorised as /proc/cpuinfo allows (scalar fallback), with
     as many OpenMP threads as MPI ranks. The periodic ghost layer is kept by
     lbmpy's own ``LBMPeriodicityHandling`` for the AA pattern, called after
     each kernel with that kernel's time step, so kernel + sync is a full
     step. Each kernel pair is compiled once per invocation, checked once on
     a 16^3 box (mass and momentum conservation, shear-wave decay rate) and
     only then timed: kernel alone and kernel + periodic sync. lbmpy's
     periodicity handling is for fully periodic boxes, so the flume rows are
     compared with lbmpy on a periodic box of the flume's size (same node
     count, no walls);
  3. prints, on wall-clock and CPU-time basis, one row per (case, variant,
     precision, ranks): MLUPS (median of repeats), kernel-only MLUPS, the
     bandwidth limit and the fraction of it reached, the matching lbmpy MLUPS
     (trt*, trt_bulk -> lbmpy TRT; *les* -> lbmpy SRT+Smagorinsky; bgk ->
     lbmpy SRT) and the ratios ours / lbmpy. Bandwidth limit for a row of
     precision p: the faster of inplace19 / inplace19_nodes (double) or
     inplace19_f32 / inplace19_nodes_f32 (single) GB/s (array by array, node
     by node) divided by their bytes per node (304 / 152 B); for drivers without those tests,
     STREAM copy GB/s * 1.5 (STREAM counts 16 B per element, the hardware
     moves 24 with write-allocate) / (304 or 152 B). The limit used is
     printed, and a table of all lbmpy figures with the vector target used.

Usage (from the repository root, after building):

    python3 benchmarks/bench_fluid.py --build-dir build [--ranks 1,2] [--size 128]
                                      [--repeats 5] [--seconds 0.6] [--no-lbmpy]
                                      [--cases periodic,flume,stream] [--variants trt,bgk,...]
                                      [--json results.json]
                                      [--rounds K]   # K interleaved rounds, median table
                                      [--lbmpy-methods trt,srt_les,srt]
                                      [--lbmpy-precisions double,single]
                                      [--lbmpy-flume 240x300x22]
    python3 benchmarks/bench_fluid.py --aggregate run1.json run2.json ...   # medians over runs

lbmpy/pystencils are the optional 'bench' dependencies (pip install lbmpy pystencils
py-cpuinfo; written for lbmpy 2.0 / pystencils 2.0); without them, or with --no-lbmpy,
the lbmpy columns are left empty.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Iterable

REPO = Path(__file__).resolve().parent.parent

PRECISIONS = ("double", "single")
NUMPY_DTYPE = {"double": "float64", "single": "float32"}
BYTES_PER_NODE = {"double": 304, "single": 152}  # 19 populations read + written in place
# the in-place (AA) traffic array by array and node by node: the limit takes the faster (drivers before
# the node-by-node tests have only the first)
INPLACE_TESTS = {"double": ("inplace19", "inplace19_nodes"), "single": ("inplace19_f32", "inplace19_nodes_f32")}
COPY_WRITE_ALLOCATE = 1.5  # STREAM copy counts 16 B per element, the hardware moves 24
COPY_TESTS = ("copy", "stream_copy")  # the STREAM copy test, as drivers name it

LBMPY_METHODS = {"trt": "TRT magic 3/16", "srt_les": "SRT + Smagorinsky 0.1", "srt": "SRT"}
TAU = 0.53
MAGIC = 3 / 16
SMAGORINSKY_C = 0.1
FLUME_SHAPE = (240, 300, 22)

Row = dict[str, Any]


# --------------------------------------------------------------------------- machine

def find_driver(build_dir: str | None) -> Path:
    candidates = [Path(build_dir)] if build_dir else [REPO / "build", REPO / "build-par"]
    for b in candidates:
        p = b / "benchmarks" / "bench_lbm_kernel"
        if p.exists():
            return p
    sys.exit(f"bench_lbm_kernel not found under {', '.join(map(str, candidates))}; build it first "
             "(cmake --build <dir> --target bench_lbm_kernel)")


def cpu_name() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def cpu_flags() -> list[str]:
    try:
        return Path("/proc/cpuinfo").read_text().split("flags", 2)[1].split("\n", 1)[0].split()
    except (OSError, IndexError):
        return []


def vector_isa() -> str:
    """Widest x86 vector ISA pystencils can target here: 'avx512f', 'avx2' or 'none'."""
    flags = cpu_flags()
    for isa in ("avx512f", "avx2"):
        if isa in flags:
            return isa
    return "none"


def load_average() -> float:
    return os.getloadavg()[0]


# --------------------------------------------------------------------------- our driver

def run_driver(driver: Path, ranks: int, args: argparse.Namespace) -> list[dict]:
    env = dict(os.environ)
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    mpirun = shutil.which("mpirun") or "mpirun"
    cmd = [mpirun, "-np", str(ranks), "--oversubscribe", "--bind-to", "core" if ranks <= (os.cpu_count() or 1) else "none",
           str(driver), "--size", str(args.size), "--repeats", str(args.repeats), "--seconds", str(args.seconds)]
    if args.cases:
        cmd += ["--cases", args.cases]
    if args.variants:
        cmd += ["--variants", args.variants]
    print("$", " ".join(cmd), flush=True)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        print(proc.stdout, proc.stderr, file=sys.stderr)
        sys.exit(f"bench_lbm_kernel failed with exit code {proc.returncode}")
    results = []
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH "):
            results.append(json.loads(line[6:]))
        else:
            print("  " + line)
    return results


def precision_of(result: dict) -> str:
    return result.get("precision", "double")


def lattice_of(case: str, size: int) -> str | None:
    """lbmpy lattice that a driver case is compared with ('periodic<N>', 'flume') or None."""
    if case.startswith("periodic"):
        return f"periodic{size}"
    if case.startswith("flume"):
        return "flume"
    return None


def lbmpy_method_for(variant: str) -> str | None:
    """lbmpy collision a driver variant is compared with: trt*, *les* and bgk*."""
    tokens = variant.split("_")
    if "les" in tokens:
        return "srt_les"
    if tokens[0] == "trt":
        return "trt"
    if tokens[0] == "bgk":
        return "srt"
    return None


def bandwidth_limit(stream: dict[str, dict], precision: str, sfx: str) -> tuple[float | None, str]:
    """(MLUPS limit, how it was obtained) for rows of this precision; sfx '' (wall) or '_cpu'."""
    found = [(stream[t]["GBps" + sfx], stream[t]["bytes_per_node"], t) for t in INPLACE_TESTS[precision]
             if stream.get(t) and stream[t].get("bytes_per_node", 0) > 0 and stream[t].get("GBps" + sfx)]
    if found:
        gbps, bpn, test = max(found)
        return gbps * 1e9 / bpn / 1e6, f"{test} {gbps:.2f} GB/s / {bpn:.0f} B"
    for name in COPY_TESTS:
        x = stream.get(name)
        if x and x.get("GBps" + sfx):
            gbps, bpn = x["GBps" + sfx], BYTES_PER_NODE[precision]
            return (gbps * COPY_WRITE_ALLOCATE * 1e9 / bpn / 1e6,
                    f"{name} {gbps:.2f} GB/s x {COPY_WRITE_ALLOCATE} (write-allocate) / {bpn} B")
    return None, "no STREAM figures"


# --------------------------------------------------------------------------- lbmpy

_LBMPY: SimpleNamespace | None = None
_LBMPY_TRIED = False


def import_lbmpy() -> SimpleNamespace | None:
    """The lbmpy/pystencils names used here, or None (with a message, once) when not installed."""
    global _LBMPY, _LBMPY_TRIED
    if _LBMPY_TRIED:
        return _LBMPY
    _LBMPY_TRIED = True
    try:
        import numpy as np
        import pystencils as ps
        import lbmpy
        from lbmpy import (LBMConfig, LBMOptimisation, LBStencil, Method, Stencil, SubgridScaleModel,
                           create_lb_update_rule, get_weights, relaxation_rate_from_magic_number)
        from lbmpy.advanced_streaming import LBMPeriodicityHandling, Timestep
        from pystencils.codegen.config import CpuOptions, OpenMpOptions, VectorizationOptions
    except ImportError as e:  # optional dependency
        print(f"  lbmpy not available ({e}); lbmpy columns left empty", flush=True)
        return None
    _LBMPY = SimpleNamespace(
        np=np, ps=ps, version=f"lbmpy {lbmpy.__version__}, pystencils {ps.__version__}",
        LBMConfig=LBMConfig, LBMOptimisation=LBMOptimisation, Method=Method, SubgridScaleModel=SubgridScaleModel,
        create_lb_update_rule=create_lb_update_rule, get_weights=get_weights,
        magic_rate=relaxation_rate_from_magic_number, LBMPeriodicityHandling=LBMPeriodicityHandling,
        Timestep=Timestep, CpuOptions=CpuOptions, OpenMpOptions=OpenMpOptions,
        VectorizationOptions=VectorizationOptions, stencil=LBStencil(Stencil.D3Q19))
    return _LBMPY


def vector_target(ps: Any) -> Any | None:
    """pystencils vector target for this CPU (from /proc/cpuinfo flags), or None."""
    return {"avx512f": ps.Target.X86_AVX512, "avx2": ps.Target.X86_AVX}.get(vector_isa())


def collision_params(lb: SimpleNamespace, method: str) -> dict:
    """LBMConfig collision arguments. continuous_equilibrium=False: the second-order polynomial (discrete)
    equilibrium, as in our core (lbmpy's default takes all 19 equilibrium moments from the continuous
    Maxwellian: other physics at O(u^2) in the higher moments, and a slower kernel)."""
    omega = 1.0 / TAU
    eq = dict(continuous_equilibrium=False)
    if method == "trt":
        return dict(method=lb.Method.TRT, relaxation_rates=[omega, lb.magic_rate(omega, MAGIC)], **eq)
    if method == "srt_les":
        return dict(method=lb.Method.SRT, relaxation_rate=omega,
                    subgrid_scale_model=(lb.SubgridScaleModel.SMAGORINSKY, SMAGORINSKY_C), **eq)
    if method == "srt":
        return dict(method=lb.Method.SRT, relaxation_rate=omega, **eq)
    raise ValueError(f"unknown lbmpy method {method!r} (known: {', '.join(LBMPY_METHODS)})")


_UPDATE_RULES: dict[tuple[str, str, int], Any] = {}


def aa_update_rule(lb: SimpleNamespace, method: str, precision: str, timestep: Any) -> Any:
    """Symbolic AA update rule for one time step (cached: shared by all thread counts and lattices)."""
    key = (method, precision, int(timestep))
    if key not in _UPDATE_RULES:
        field = lb.ps.fields(f"pdfs(19): {NUMPY_DTYPE[precision]}[3D]", layout="fzyx")
        cfg = lb.LBMConfig(stencil=lb.stencil, compressible=True, zero_centered=False, streaming_pattern="aa",
                           timestep=timestep, **collision_params(lb, method))
        opt = lb.LBMOptimisation(cse_global=True, symbolic_field=field)
        _UPDATE_RULES[key] = lb.create_lb_update_rule(lbm_config=cfg, lbm_optimisation=opt)
    return _UPDATE_RULES[key]


def kernel_config(lb: SimpleNamespace, precision: str, threads: int, target: Any | None) -> Any:
    omp = lb.OpenMpOptions(enable=True, num_threads=threads)
    if target is None:
        cpu = lb.CpuOptions(openmp=omp)
        target = lb.ps.Target.CurrentCPU
    else:
        cpu = lb.CpuOptions(openmp=omp, vectorize=lb.VectorizationOptions(enable=True, assume_inner_stride_one=True))
    return lb.ps.CreateKernelConfig(target=target, default_dtype=NUMPY_DTYPE[precision], ghost_layers=1, cpu=cpu)


@dataclass
class AAKernels:
    """Compiled EVEN and ODD kernels of one (method, precision, threads); 'check' is the self-check verdict."""
    even: Callable[..., None]
    odd: Callable[..., None]
    target: str
    compile_s: float
    check: str = ""
    ok: bool = False


_LBMPY_CACHE: dict[tuple[str, str, int], AAKernels] = {}


def compile_pair(lb: SimpleNamespace, method: str, precision: str, threads: int, target: Any | None) -> AAKernels:
    t0 = time.perf_counter()
    cfg = kernel_config(lb, precision, threads, target)
    even, odd = (lb.ps.create_kernel(aa_update_rule(lb, method, precision, ts), config=cfg).compile()
                 for ts in (lb.Timestep.EVEN, lb.Timestep.ODD))
    name = str(target).replace("Target.", "") if target is not None else "scalar (-march=native)"
    return AAKernels(even=even, odd=odd, target=name, compile_s=time.perf_counter() - t0)


def aa_kernels(lb: SimpleNamespace, method: str, precision: str, threads: int) -> AAKernels:
    """The compiled AA kernel pair, vectorised where possible; compiled and self-checked once per invocation."""
    key = (method, precision, threads)
    if key in _LBMPY_CACHE:  # --rounds: compile once, time in every round
        return _LBMPY_CACHE[key]
    target = vector_target(lb.ps)
    kernels = None
    if target is not None:
        try:
            kernels = compile_pair(lb, method, precision, threads, target)
        except Exception as e:  # fall back to the scalar (compiler-vectorised) kernel
            print(f"  lbmpy vectorised kernel failed ({type(e).__name__}: {e}); scalar fallback", flush=True)
    if kernels is None:
        kernels = compile_pair(lb, method, precision, threads, None)
    kernels.ok, kernels.check = self_check(lb, kernels, precision)
    _LBMPY_CACHE[key] = kernels
    return kernels


class AALattice:
    """One population array with a periodic ghost layer, advanced by the AA kernel pair."""

    def __init__(self, lb: SimpleNamespace, kernels: AAKernels, shape: tuple[int, int, int], precision: str):
        self.np = lb.np
        self.dh = lb.ps.create_data_handling(shape, periodicity=True, default_target=lb.ps.Target.CPU)
        self.dh.add_array("pdfs", values_per_cell=19, layout="fzyx", ghost_layers=1,
                          dtype=getattr(lb.np, NUMPY_DTYPE[precision]))
        self.pdfs = self.dh.cpu_arrays["pdfs"]
        self.sync = lb.LBMPeriodicityHandling(lb.stencil, self.dh, "pdfs", streaming_pattern="aa")
        self.kernels = ((kernels.even, lb.Timestep.EVEN), (kernels.odd, lb.Timestep.ODD))
        self.c = lb.np.array(list(lb.stencil), dtype=float)  # (19, 3) lattice velocities
        self.w = lb.np.array([float(x) for x in lb.get_weights(lb.stencil)])
        self.nodes = math.prod(shape)
        self.parity = 0

    def step(self, with_sync: bool = True) -> None:
        kernel, timestep = self.kernels[self.parity]
        kernel(pdfs=self.pdfs)
        if with_sync:  # after the even step: fill the ghosts; after the odd: fold ghost writes back
            self.sync(timestep)
        self.parity ^= 1

    def set_equilibrium(self, rho: Any, u: Any) -> None:
        """Interior populations := second-order equilibrium of rho (nx,ny,nz) and u (nx,ny,nz,3)."""
        np = self.np
        cu = np.einsum("qd,xyzd->xyzq", self.c, u)
        uu = np.einsum("xyzd,xyzd->xyz", u, u)[..., None]
        feq = self.w * rho[..., None] * (1 + 3 * cu + 4.5 * cu ** 2 - 1.5 * uu)
        self.pdfs[...] = 0
        self.pdfs[1:-1, 1:-1, 1:-1, :] = feq  # the even step reads only its own node: ghosts not needed
        self.parity = 0

    def moments(self) -> tuple[Any, Any]:
        """Density and momentum density of the interior (valid after an even number of steps)."""
        f = self.pdfs[1:-1, 1:-1, 1:-1, :].astype(float)
        return f.sum(axis=-1), f @ self.c


def self_check(lb: SimpleNamespace, kernels: AAKernels, precision: str, n: int = 16) -> tuple[bool, str]:
    """Kernel + periodic sync on an n^3 box: mass/momentum conserved from random noise, and three
    orthogonal shear waves decaying at nu k^2 (nu = (tau - 1/2) / 3) within 5 %."""
    np = lb.np
    rng = np.random.default_rng(1)
    lat = AALattice(lb, kernels, (n, n, n), precision)
    lat.set_equilibrium(np.ones((n, n, n)), np.zeros((n, n, n, 3)))
    lat.pdfs[1:-1, 1:-1, 1:-1, :] *= 1 + 0.01 * rng.standard_normal((n, n, n, 19))
    rho0, j0 = (m.sum(axis=(0, 1, 2)) for m in lat.moments())
    for _ in range(20):
        lat.step()
    rho1, j1 = (m.sum(axis=(0, 1, 2)) for m in lat.moments())
    tol = 1e-9 if precision == "double" else 1e-4
    dm, dj = abs(rho1 - rho0) / rho0, float(np.max(np.abs(j1 - j0))) / rho0
    if not (dm < tol and dj < tol and np.isfinite(lat.pdfs).all()):
        return False, f"FAILED conservation: mass {dm:.1e}, momentum {dj:.1e}"

    k, amp, t1, t2 = 2 * math.pi / n, 1e-3, 100, 300
    s = np.sin(k * np.arange(n))
    u = np.zeros((n, n, n, 3))
    u[..., 0] = amp * s[None, :, None]  # u_x(y), u_y(z), u_z(x)
    u[..., 1] = amp * s[None, None, :]
    u[..., 2] = amp * s[:, None, None]
    lat.set_equilibrium(np.ones((n, n, n)), u)
    proj = []
    for steps in (t1, t2 - t1):  # rate between t1 and t2: the start-up transient of f = f_eq left out
        for _ in range(steps):
            lat.step()
        rho, j = lat.moments()
        v = j / rho[..., None]
        proj.append([float(np.mean(v[..., 0] * s[None, :, None])), float(np.mean(v[..., 1] * s[None, None, :])),
                     float(np.mean(v[..., 2] * s[:, None, None]))])
    expected = (TAU - 0.5) / 3 * k * k
    rates = [math.log(max(a / b, 1e-30)) / (t2 - t1) if b > 0 else math.inf for a, b in zip(*proj)]
    err = max(abs(r / expected - 1) for r in rates)
    if err > 0.05:
        return False, f"FAILED shear-wave decay: rates {', '.join(f'{r:.3e}' for r in rates)} vs {expected:.3e}"
    return True, f"ok (mass {dm:.0e}, momentum {dj:.0e}, shear decay within {100 * err:.1f} %)"


def time_steps(step: Callable[[], None], nodes: int, threads: int, repeats: int, seconds: float) -> tuple[float, float]:
    """Median MLUPS over repeats of an even number of steps: (wall clock, CPU time of all threads / threads)."""
    for _ in range(2):
        step()
    t = time.perf_counter()
    step()
    step()
    per = max((time.perf_counter() - t) / 2, 1e-6)
    steps = max(4, 2 * int(seconds / per / 2))
    vals, cpu_vals = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for _ in range(steps):
            step()
        vals.append(nodes * steps / (time.perf_counter() - t) / 1e6)
        # insensitive to time slices lost to other processes
        cpu_vals.append(nodes * steps / max((time.process_time() - c) / threads, 1e-9) / 1e6)
    return statistics.median(vals), statistics.median(cpu_vals)


def lbmpy_mlups(shape: tuple[int, int, int], threads: int, method: str, precision: str,
                repeats: int, seconds: float) -> dict | None:
    """lbmpy AA kernel on a periodic box: kernel alone and kernel + periodic sync (None: not available/wrong)."""
    lb = import_lbmpy()
    if lb is None:
        return None
    kernels = aa_kernels(lb, method, precision, threads)
    out: dict = {"shape": list(shape), "method": method, "precision": precision, "threads": threads,
                 "target": kernels.target, "compile_s": kernels.compile_s, "check": kernels.check}
    if not kernels.ok:
        print(f"    lbmpy {method} {precision}: self-check {kernels.check}; not timed", flush=True)
        return None
    lat = AALattice(lb, kernels, shape, precision)
    lat.set_equilibrium(lb.np.ones(shape), lb.np.zeros(shape + (3,)))
    for with_sync, key in ((False, "mlups_kernel"), (True, "mlups_sync")):
        out[key], out[key + "_cpu"] = time_steps(partial(lat.step, with_sync), lat.nodes, threads, repeats, seconds)
    return out


def lbmpy_key(lattice: str, method: str, precision: str, ranks: int) -> str:
    return f"{lattice}/{method}/{precision}/{ranks}"


def lattice_shape(lattice: str, args: argparse.Namespace) -> tuple[int, int, int]:
    return flume_shape(args) if lattice == "flume" else (args.size,) * 3


def flume_shape(args: argparse.Namespace) -> tuple[int, int, int]:
    nx, ny, nz = (int(v) for v in args.lbmpy_flume.lower().split("x"))
    return nx, ny, nz


def lbmpy_plan(results: list[dict], args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """(lattice, method, precision) runs needed for the driver rows (methods limited by --lbmpy-methods)."""
    methods = [m for m in args.lbmpy_methods.split(",") if m]
    precisions = [p for p in args.lbmpy_precisions.split(",") if p]
    wanted: dict[str, set[str]] = {}
    for x in results:
        lat, m = lattice_of(x.get("case", ""), args.size), lbmpy_method_for(x.get("variant", ""))
        if x.get("kind") == "lbm" and lat and m is not None and m in methods:
            wanted.setdefault(lat, set()).add(m)
    return [(lat, m, p) for lat, ms in wanted.items() for m in methods if m in ms for p in precisions]


def run_lbmpy(results: list[dict], ranks: int, args: argparse.Namespace) -> dict[str, dict | None]:
    out: dict[str, dict | None] = {}
    for lattice, method, precision in lbmpy_plan(results, args):
        shape = lattice_shape(lattice, args)
        print(f"  lbmpy AA {method} {precision} {'x'.join(map(str, shape))} periodic, "
              f"{ranks} OpenMP thread(s) ...", flush=True)
        res = lbmpy_mlups(shape, ranks, method, precision, args.repeats, args.seconds)
        if res:
            print(f"    kernel {res['mlups_kernel']:.2f} MLUPS, kernel+periodic sync {res['mlups_sync']:.2f} MLUPS "
                  f"({res['target']}, compiled in {res['compile_s']:.1f} s, self-check {res['check']})", flush=True)
            res["lattice"] = lattice
        out[lbmpy_key(lattice, method, precision, ranks)] = res
    return out


# --------------------------------------------------------------------------- tables

def fmt(v: float | None, w: int = 7, p: int = 2) -> str:
    return f"{v:{w}.{p}f}" if v is not None else f"{'-':>{w}}"


def ratio(a: float | None, b: float | None) -> float | None:
    return a / b if (a is not None and b) else None


TABLE_HEAD = (f"{'case':<18} {'variant':<12} {'prec':<6} {'ranks':>5} {'MLUPS':>7} {'kernel':>7} {'BW lim':>7} "
              f"{'%BW':>5} {'lbmpy':<7} {'lb step':>7} {'lb ker':>7} {'ratio':>6} {'r ker':>6}")


def table_line(row: Row) -> str:
    m, k, lim = row["mlups"], row["kernel_only"], row["bw_limit"]
    lbs, lbk = row["lbmpy_step"], row["lbmpy_kernel"]
    return (f"{row['case']:<18} {row['variant']:<12} {row['precision']:<6} {row['ranks']:>5} {fmt(m)} {fmt(k)} "
            f"{fmt(lim)} {fmt(100 * m / lim if (lim and m is not None) else None, 5, 0)} "
            f"{(row.get('lbmpy_method') or '-'):<7} {fmt(lbs)} {fmt(lbk)} "
            f"{fmt(ratio(m, lbs), 6)} {fmt(ratio(k, lbk), 6)}")


def make_rows(raw: dict, ranks: int, basis: str) -> list[Row]:
    sfx = "" if basis == "wall" else "_cpu"
    res = raw["ours"][ranks]
    stream = {x["test"]: x for x in res if x.get("kind") == "stream"}
    rows = []
    for x in (x for x in res if x.get("kind") == "lbm"):
        prec = precision_of(x)
        lim, lim_src = bandwidth_limit(stream, prec, sfx)
        lat, method = lattice_of(x["case"], raw["size"]), lbmpy_method_for(x["variant"])
        lb = raw["lbmpy"].get(lbmpy_key(lat, method, prec, ranks)) if (lat and method) else None
        m = x["mlups" + sfx]
        rows.append(dict(basis=basis, case=x["case"], variant=x["variant"], precision=prec, ranks=ranks, mlups=m,
                         kernel_only=m / x["kernel_share"] if x.get("kernel_share", 0) > 0 else None,
                         bw_limit=lim, bw_source=lim_src, lbmpy_method=method if lb else None,
                         lbmpy_step=lb["mlups_sync" + sfx] if lb else None,
                         lbmpy_kernel=lb["mlups_kernel" + sfx] if lb else None))
    return rows


def print_header(basis: str, raw: dict) -> None:
    print()
    if basis == "wall":
        fl = "x".join(map(str, raw.get("lbmpy_flume", FLUME_SHAPE)))
        print("Wall-clock figures. MLUPS = median over repeats, full step (halo + walls + kernel); kernel = step")
        print("MLUPS / kernel share of the step; %BW = step MLUPS / bandwidth limit (source below);")
        print("lbmpy = its in-place AA kernels (EVEN/ODD alternating, one array), 'lb step' with lbmpy's AA")
        print("periodicity handling, 'lb ker' kernel alone; ratio = ours / lbmpy (step; r ker: kernel only).")
        print(f"flume rows: lbmpy on a fully periodic {fl} box (same node count, no walls: lbmpy's")
        print("periodicity handling supports periodic boxes only).")
    else:
        print("CPU-time figures (the same runs, from each process's CPU time, slowest rank; insensitive to")
        print("time slices lost to other processes on a shared machine, not to shared-bandwidth contention).")
    print(TABLE_HEAD)


def print_stream(raw: dict, ranks: int, basis: str) -> None:
    sfx = "" if basis == "wall" else "_cpu"
    stream = {x["test"]: x for x in raw["ours"][ranks] if x.get("kind") == "stream"}
    for name, x in stream.items():
        print(f"  bandwidth {name:<14} {ranks} rank(s): {x['GBps' + sfx]:.2f} GB/s")
    for prec in PRECISIONS:
        lim, src = bandwidth_limit(stream, prec, sfx)
        print(f"  limit {prec:<6} {ranks} rank(s): {fmt(lim)} MLUPS  from {src}")


def lbmpy_rows(raw: dict) -> list[Row]:
    return [dict(lattice=v["lattice"], shape="x".join(map(str, v["shape"])), method=v["method"],
                 precision=v["precision"], threads=v["threads"], target=v["target"],
                 kernel=v["mlups_kernel"], step=v["mlups_sync"], kernel_cpu=v["mlups_kernel_cpu"],
                 step_cpu=v["mlups_sync_cpu"]) for v in raw["lbmpy"].values() if v]


LBMPY_HEAD = (f"{'lbmpy lattice':<16} {'method':<8} {'prec':<6} {'thr':>3} {'kernel':>7} {'step':>7} "
              f"{'ker cpu':>7} {'stp cpu':>7}  target")


def lbmpy_line(r: Row) -> str:
    return (f"{r['shape']:<16} {r['method']:<8} {r['precision']:<6} {r['threads']:>3} {fmt(r['kernel'])} "
            f"{fmt(r['step'])} {fmt(r['kernel_cpu'])} {fmt(r['step_cpu'])}  {r['target']}")


def print_tables(raw: dict) -> list[Row]:
    rows: list[Row] = []
    for basis in ("wall", "cpu"):
        print_header(basis, raw)
        for r in raw["ranks"]:
            rb = make_rows(raw, r, basis)
            for row in rb:
                print(table_line(row))
            print_stream(raw, r, basis)
            rows += rb
    lr = lbmpy_rows(raw)
    if lr:
        print("\nlbmpy AA kernels, MLUPS (periodic boxes; wall clock and CPU time):")
        print(LBMPY_HEAD)
        for r in lr:
            print(lbmpy_line(r))
    return rows


# --------------------------------------------------------------------------- aggregate

def load_runs(files: Iterable[str]) -> list[dict]:
    """Result files: one round each, or a --rounds file holding {"rounds": [...]}."""
    runs: list[dict] = []
    for f in files:
        d = json.loads(Path(f).read_text())
        runs += d.get("rounds", [d])
    return runs


def median_of(rows: list[Row], key: str) -> Any:
    vals = [r[key] for r in rows if r.get(key) is not None]
    if not vals:
        return None
    return statistics.median(vals) if isinstance(vals[0], (int, float)) else vals[0]


def group(rows: Iterable[Row], keys: tuple[str, ...], defaults: dict[str, Any]) -> dict[tuple, list[Row]]:
    groups: dict[tuple, list[Row]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k, defaults.get(k)) for k in keys), []).append(row)
    return groups


def aggregate(files: list[str]) -> int:
    """Median over several --json result files of every table figure (wall and CPU basis)."""
    runs = load_runs(files)
    keys = ("basis", "case", "variant", "precision", "ranks")
    table = [r for run in runs for r in run.get("table", []) if "basis" in r]
    groups = group(table, keys, {"precision": "double"})
    print(f"median over {len(runs)} runs: {', '.join(files)}")
    for c in ("cpu", "isa", "lbmpy_version"):
        vals = sorted({str(run.get(c)) for run in runs if run.get(c)})
        if vals:
            print(f"{c}: {'; '.join(vals)}")
    for basis in ("wall", "cpu"):
        print("\nwall-clock basis" if basis == "wall" else "\nCPU-time basis")
        print(TABLE_HEAD)
        sources = set()
        for key, rows in groups.items():
            if key[0] != basis:
                continue
            med = {k: median_of(rows, k) for k in ("mlups", "kernel_only", "bw_limit", "lbmpy_step", "lbmpy_kernel",
                                                   "lbmpy_method", "bw_source")}
            print(table_line(dict(zip(keys, key), **med)))
            sources.add(f"{key[3]} limit from {(med['bw_source'] or 'unrecorded').split(' ')[0]}")
        print("  " + "; ".join(sorted(sources)))
    lgroups = group((r for run in runs for r in run.get("lbmpy_table", [])),
                    ("shape", "method", "precision", "threads"), {})
    if lgroups:
        print("\nlbmpy AA kernels, MLUPS (periodic boxes; wall clock and CPU time):")
        print(LBMPY_HEAD)
        for key, rows in lgroups.items():
            print(lbmpy_line(dict(zip(("shape", "method", "precision", "threads"), key),
                                  **{k: median_of(rows, k) for k in ("kernel", "step", "kernel_cpu", "step_cpu",
                                                                     "target")})))
    return 0


# --------------------------------------------------------------------------- main

def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build-dir", default=None)
    ap.add_argument("--ranks", default="1,2", help="MPI ranks of our driver = OpenMP threads of lbmpy")
    ap.add_argument("--size", type=int, default=128, help="periodic box edge N")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=0.6, help="target seconds per repeat")
    ap.add_argument("--cases", default=None, help="passed to bench_lbm_kernel --cases")
    ap.add_argument("--no-lbmpy", action="store_true")
    ap.add_argument("--rounds", type=int, default=1,
                    help="interleaved rounds (ours and lbmpy alternately); prints the median table over rounds")
    ap.add_argument("--variants", default=None, help="passed to bench_lbm_kernel --variants")
    ap.add_argument("--json", default=None, help="write all raw results to this file")
    ap.add_argument("--aggregate", nargs="+", metavar="JSON", default=None,
                    help="print the median table over earlier --json result files and exit")
    ap.add_argument("--lbmpy-methods", default=",".join(LBMPY_METHODS),
                    help=f"lbmpy collisions to generate ({', '.join(f'{k}: {v}' for k, v in LBMPY_METHODS.items())});"
                         " each only where a driver row needs it")
    ap.add_argument("--lbmpy-precisions", default=",".join(PRECISIONS), help="lbmpy precisions (double,single)")
    ap.add_argument("--lbmpy-flume", default="x".join(map(str, FLUME_SHAPE)),
                    help="periodic box lbmpy times for the flume rows (default: the flume's node count)")
    return ap.parse_args()


def one_round(driver: Path, ranks: list[int], args: argparse.Namespace) -> dict:
    raw: dict = {"cpu": cpu_name(), "isa": vector_isa(), "ranks": ranks, "size": args.size,
                 "lbmpy_flume": list(flume_shape(args)), "loadavg_start": load_average(), "ours": {}, "lbmpy": {}}
    lb = None if args.no_lbmpy else import_lbmpy()
    if lb is not None:
        raw["lbmpy_version"] = lb.version
    for r in ranks:
        raw["ours"][r] = run_driver(driver, r, args)
        if lb is not None:
            raw["lbmpy"].update(run_lbmpy(raw["ours"][r], r, args))
    raw["table"] = print_tables(raw)
    raw["lbmpy_table"] = lbmpy_rows(raw)
    raw["loadavg_end"] = load_average()
    print(f"load average {raw['loadavg_start']:.2f} at start, {raw['loadavg_end']:.2f} at end "
          "(on a small shared machine figures are noisy when others run)")
    return raw


def main() -> int:
    args = parse_args()
    if args.aggregate:
        return aggregate(args.aggregate)
    for m in args.lbmpy_methods.split(","):
        if m and m not in LBMPY_METHODS:
            sys.exit(f"unknown --lbmpy-methods entry {m!r} (known: {', '.join(LBMPY_METHODS)})")
    for p in args.lbmpy_precisions.split(","):
        if p and p not in PRECISIONS:
            sys.exit(f"unknown --lbmpy-precisions entry {p!r} (known: {', '.join(PRECISIONS)})")

    driver = find_driver(args.build_dir)
    ranks = [int(r) for r in args.ranks.split(",") if r]
    print(f"machine: {cpu_name()}, {os.cpu_count()} CPUs, vector ISA {vector_isa()}; "
          f"load average {load_average():.2f} at start")
    lb = None if args.no_lbmpy else import_lbmpy()
    if lb is not None:
        target = vector_target(lb.ps)
        print(f"{lb.version}; lbmpy vector target "
              f"{str(target).replace('Target.', '') if target is not None else 'none (scalar, -march=native)'}")

    if args.rounds > 1:
        # Interleaved rounds in one invocation: every round runs our driver and
        # lbmpy for every rank count, alternately; the table printed last is
        # the median over the rounds (ratios from figures measured side by side).
        # Per-round files sit beside --json; without it they go to a scratch
        # folder that is removed afterwards (nothing is left in the cwd).
        with tempfile.TemporaryDirectory(prefix="bench_fluid_") as scratch:
            stem = args.json or str(Path(scratch) / "bench_fluid")
            files, rounds = [], []
            for k in range(args.rounds):
                print(f"=== round {k + 1}/{args.rounds}", flush=True)
                raw_k = one_round(driver, ranks, args)
                fk = Path(f"{stem}.round{k + 1}.json")
                fk.write_text(json.dumps(raw_k, indent=1, default=str))
                files.append(str(fk))
                rounds.append(raw_k)
            if args.json:
                Path(args.json).write_text(json.dumps({"rounds": rounds}, indent=1, default=str))
            print()
            rc = aggregate(files)
        print(f"load average {load_average():.2f} at end")
        return rc
    raw = one_round(driver, ranks, args)
    if args.json:
        Path(args.json).write_text(json.dumps(raw, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
