"""The runs of the cost/accuracy map: which settings, running them, errors, the JSON store.

Every run is one record: scene, every setting, observables, error against the scene's reference run (and
against the correlation where the scene has one), cost (wall time x ranks = core-seconds, per simulated
second and per node and LBM step), stable true/false and the reason it stopped if it did. Records already in
the store are not run again (same scene, settings and ranks), so an interrupted map continues where it stopped.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import shutil
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from lbmdem.accuracy.scenes import Scene
from lbmdem.accuracy.settings import Settings
from lbmdem.machine import cpu_model, isa

Record = dict[str, Any]
ERROR_RE = re.compile(r"^(ERROR(?: on proc \d+)?: .*?)(?: \(\S+:\d+\))?$")


def full_plan(scene: Scene) -> list[Settings]:
    """Resolution ladder at the baseline Mach number; Mach 0.05-0.3 and single precision across the middle
    resolutions; every other knob one at a time around the baseline."""
    b = scene.baseline
    runs: list[Settings] = [b.with_(d_dx=r) for r in scene.resolutions]
    # TRT's odd rate towards BGK's (magic 0.001): what moves the sphere at the grains' Reynolds number
    small_magic = [b.with_(magic=0.001, shrink=sk) for sk in (0.0, 0.35, 0.7)]
    if scene.name == "grain_long":  # the resolution ladder and Sk only (16x the grain scene's cost at d/dx 12)
        return _unique(runs + [b.with_(shrink=sk) for sk in (0.35, 0.7)] + [b.with_(d_dx=6.0, shrink=0.7)]
                       + small_magic + [scene.reference])
    if scene.name == "sphere_water":  # d/dx 16 costs ~24 core-minutes: the knobs at d/dx 8, a few at 12
        runs += [b.with_(mach=m) for m in (0.05, 0.2)] + [b.with_(precision="single")]
        runs += [b.with_(collision="bgk"), b.with_(interpolation="simple"), b.with_(cs=0.0), b.with_(cs=0.17),
                 b.with_(bulk_tau=0.0), b.with_(geometry_tolerance=0.0), b.with_(mass_conserving=False)]
        runs += [b.with_(magic=m) for m in (0.25, 1.0 / 12.0, 0.01, 0.001)]  # TRT's odd rate towards BGK's
        runs += [b.with_(shrink=sk) for sk in (0.35, 0.7)]
        runs += [b.with_(d_dx=12.0, shrink=0.7), b.with_(d_dx=12.0, mach=0.2), b.with_(d_dx=12.0, collision="bgk"),
                 b.with_(d_dx=12.0, magic=0.001)]
        return _unique(runs + [scene.reference])
    for r in (6.0, 8.0, 12.0):
        runs += [b.with_(d_dx=r, mach=m) for m in (0.05, 0.1, 0.15, 0.2, 0.3) if m != b.mach]
    runs += [b.with_(d_dx=r, precision="single") for r in scene.resolutions[:-1]]
    runs += [b.with_(collision="bgk"), b.with_(interpolation="simple")]
    runs += [b.with_(cs=c) for c in (0.0, 0.1, 0.17) if c != b.cs]
    runs += [b.with_(bulk_tau=t) for t in (0.0, 1.0) if t != b.bulk_tau]
    runs += [b.with_(substeps=n) for n in (1, 3) if n != b.substeps]
    runs += [b.with_(geometry_tolerance=t) for t in (0.0, 0.25, 0.5) if t != b.geometry_tolerance]
    if scene.kind == "settling" and scene.name == "grain":
        runs += [b.with_(shrink=sk) for sk in (0.35, 0.7)] + small_magic
        runs += [b.with_(d_dx=r, shrink=0.7) for r in (4.0, 6.0, 12.0)]
    if scene.name == "bed":
        runs += [b.with_(shrink=0.7)]
    runs.append(scene.reference)
    return _unique(runs)


def quick_plan(scene: Scene) -> list[Settings]:
    """Tiny lattices (d/dx 3, 4; reference 6) for the test suite: one run per kind of knob."""
    b = scene.baseline.with_(d_dx=4.0)
    return _unique([b.with_(d_dx=3.0), b, b.with_(mach=0.2), b.with_(precision="single"),
                    b.with_(interpolation="simple"), b.with_(geometry_tolerance=0.0), quick_reference(scene)])


def quick_reference(scene: Scene) -> Settings:
    return scene.baseline.with_(d_dx=6.0)


def _unique(runs: Iterable[Settings]) -> list[Settings]:
    seen: set[Settings] = set()
    out = []
    for s in runs:
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out


def load(path: Path) -> list[Record]:
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    return list(data["records"])


def save(path: Path, records: Sequence[Record], meta: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"meta": meta, "records": list(records)}, indent=1, sort_keys=False) + "\n")
    os.replace(tmp, path)


def nan_in_thermo(stdout: str) -> bool:
    """NaN or Inf in a thermo row (a blow-up must stop the run before it reaches the output)."""
    from lbmdem.analysis.thermo import has_nonfinite

    return has_nonfinite(stdout)


def stop_reason(stdout: str, returncode: int) -> str:
    """The LIGGGHTS error line of a failed run (the guard message a user sees), else its last words."""
    for line in stdout.splitlines():
        m = ERROR_RE.match(line.strip())
        if m:
            return m.group(1)
    tail = " ".join(stdout.strip().splitlines()[-3:])
    return f"exit code {returncode}: {tail[-300:]}"


def run_one(scene: Scene, s: Settings, workdir: Path, exe: Path, ranks: int = 1, timeout: float = 3600.0) -> Record:
    """Write the scene's deck for s, run it, measure it, remove its folder."""
    folder = workdir / f"{scene.name}-{abs(hash((scene.name, s, ranks))):x}"
    if folder.exists():
        shutil.rmtree(folder)
    deck = scene.write(folder, s)
    cmd = [str(exe), "-in", deck.input.name, "-log", "log.liggghts"]
    if ranks > 1:
        cmd = [shutil.which("mpirun") or "mpirun", "-np", str(ranks)] + cmd
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, errors="replace", timeout=timeout,
                           env=env)
        out, rc = p.stdout + p.stderr, p.returncode
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"").decode(errors="replace") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        rc = -1
    wall = time.perf_counter() - t0
    rec: Record = {"scene": scene.name, "kind": scene.kind, "settings": s.as_dict(),
                   "label": s.label(scene.baseline), "tau": deck.tau, "dt_lbm": deck.dt_lbm,
                   "dx": scene.diameter / s.d_dx,
                   "cost": {"wall_s": wall, "ranks": ranks, "core_s": wall * ranks,
                            "core_s_per_sim_s": wall * ranks / deck.sim_time, "lbm_steps": deck.lbm_steps,
                            "nodes": deck.nodes,
                            "ns_per_node_step": 1e9 * wall * ranks / max(deck.nodes * deck.lbm_steps, 1)},
                   "sim_time": deck.sim_time, "stable": rc == 0, "stop_reason": None, "observables": {},
                   "error": None, "error_vs_correlation": None, "nan_in_output": nan_in_thermo(out),
                   "cpu": cpu_model(), "isa": isa(), "date": _dt.date.today().isoformat()}
    if rc == -1:
        rec["stable"], rec["stop_reason"] = False, f"timeout after {timeout:.0f} s"
    elif rc != 0:
        rec["stop_reason"] = stop_reason(out, rc)
    else:
        try:
            obs = scene.measure(deck, out)
            if not all(math.isfinite(v) for v in obs.values()):
                raise ValueError(f"non-finite observable {obs}")
            rec["observables"] = obs
        except (ValueError, KeyError, IndexError) as exc:
            rec["stable"], rec["stop_reason"] = False, f"no measurement: {exc}"
    shutil.rmtree(folder, ignore_errors=True)
    return rec


def assign_errors(records: list[Record], scenes: dict[str, Scene], references: dict[str, Settings]) -> None:
    """Error of every stable record against its scene's reference record (same ranks preferred) and against
    the scene's correlation."""
    for name, scene in scenes.items():
        ref_s = references[name]
        refs = [r for r in records if r["scene"] == name and Settings.same(r["settings"], ref_s) and r["stable"]]
        corr = scene.correlation()
        for r in records:
            if r["scene"] != name:
                continue
            r["reference"] = references[name].label(scene.baseline)
            r["is_reference"] = Settings.same(r["settings"], ref_s)  # its error is 0 by construction, not a measurement
            if r["stable"] and refs:
                r["error"] = scene.error(r["observables"], refs[0]["observables"])
            if r["stable"] and corr is not None:
                r["error_vs_correlation"] = r["observables"][scene.primary] / corr[0] - 1.0
                r["correlation"] = corr[1]


def run_map(scenes: dict[str, Scene], plans: dict[str, list[Settings]], references: dict[str, Settings],
            store: Path, exe: Path, workdir: Path, jobs: int = 1, reference_ranks: int = 1,
            timeout: float = 3600.0, force: bool = False, progress: Callable[[str], None] = print,
            meta: dict[str, Any] | None = None) -> list[Record]:
    """Run every planned record not yet in the store (``jobs`` serial runs at a time; the references on
    ``reference_ranks`` ranks, one at a time), saving the store after each record."""
    records = [] if force else load(store)
    done = {json.dumps([r["scene"], Settings.from_dict(r["settings"]).as_dict()], sort_keys=True) for r in records}
    todo: list[tuple[Scene, Settings, int]] = []
    for name, plan in plans.items():
        for s in plan:
            if json.dumps([name, s.as_dict()], sort_keys=True) in done:
                continue
            ranks = reference_ranks if s == references[name] else 1
            todo.append((scenes[name], s, ranks))
    # cheapest first, so that a short session still fills most of the map
    todo.sort(key=lambda item: (item[1].d_dx ** 4 / item[1].mach, item[0].name))
    meta = dict(meta or {})
    meta.update(cpu=cpu_model(), isa=isa())
    workdir.mkdir(parents=True, exist_ok=True)

    def finish(rec: Record) -> None:
        records.append(rec)
        assign_errors(records, scenes, references)
        save(store, records, meta)
        err = "-" if rec["error"] is None else f"{100 * rec['error']:.2f} %"
        why = "" if rec["stable"] else f"  UNSTABLE: {rec['stop_reason']}"
        progress(f"[{len(records)}] {rec['scene']:12s} {rec['label']:40s} {rec['cost']['wall_s']:8.1f} s  "
                 f"error {err}{why}")

    serial = [t for t in todo if t[2] == 1]
    parallel = [t for t in todo if t[2] > 1]
    with ThreadPoolExecutor(max_workers=max(jobs, 1)) as pool:
        for rec in pool.map(lambda t: run_one(t[0], t[1], workdir, exe, t[2], timeout), serial):
            finish(rec)
    for scene, s, ranks in parallel:
        finish(run_one(scene, s, workdir, exe, ranks, timeout))
    assign_errors(records, scenes, references)
    save(store, records, meta)
    return records
