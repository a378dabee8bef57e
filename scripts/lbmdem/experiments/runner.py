"""Running LIGGGHTS decks with a progress bar and ETA, and paper-scale cost estimates.

``run_deck`` starts ``[mpirun -np N] EXE -in in.x`` in the deck folder, writes
its output to ``log.run`` and advances a tqdm bar from the step number in the
first column of the thermo lines (the deck's total step count comes from
deck.json), so the ETA is the bar's; the bar also shows the simulated time.
Decks that write restart files (the flume: ``restart/flume.<step>.restart``)
keep the two newest complete ones; ``resume_deck`` continues such a run from
the newest complete one with the deck's ``in.resume``.  ``measure_step_time`` reads the CPU
column and atom counts of a finished log to give microseconds per
sphere-step, the DEM cost figure used by ``estimate_cost``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from lbmdem.experiments.decks import Deck

THERMO_RE = re.compile(r"^\s*(\d+)\s+(\d+)\s+[-+0-9.eE]+")


def find_executable(kind: str = "auto") -> Path:
    """liggghts_lbm (build/ or $LBM_BUILD_DIR) for fluid decks, stock liggghts otherwise."""
    repo = Path(__file__).resolve().parents[3]
    build = Path(os.environ.get("LBM_BUILD_DIR", repo / "build"))
    if kind in ("auto", "lbm"):
        exe = build / "liggghts_lbm"
        if exe.exists():
            return exe
        if kind == "lbm":
            raise FileNotFoundError(f"{exe} not built (run tools/build.sh); fluid decks need it")
    stock = shutil.which("liggghts")
    if stock is None:
        raise FileNotFoundError("no liggghts executable found (apt-get install liggghts)")
    return Path(stock)


@dataclass
class RunResult:
    returncode: int
    wall_s: float
    log: Path
    last_step: int


RESTART_RE = re.compile(r"\.(\d+)\.restart$")


def restart_files(folder: Path) -> list[tuple[int, Path]]:
    """(step, path) of the restart files a run wrote into ``folder/restart``, oldest first."""
    out = []
    for p in (Path(folder) / "restart").glob("*.restart"):
        m = RESTART_RE.search(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def latest_complete_restart(folder: Path, last_step: int) -> tuple[int, Path] | None:
    """The newest restart file that is complete: LIGGGHTS writes the restart of step k before the
    thermo output of that step, so a file is complete once the run printed a later step, or a newer
    file exists."""
    files = restart_files(folder)
    for k in range(len(files) - 1, -1, -1):
        step, path = files[k]
        if k < len(files) - 1 or last_step > step:
            return step, path
    return None


def run_logs(folder: Path) -> list[Path]:
    """A run folder's logs, oldest first: those of ``lbmdem`` runs (``log.run*``), of runs started by hand
    (``log.*``) and captured screen output (``stdout*.txt``; LIGGGHTS' log file can lag behind its
    screen output, which is flushed at every thermo line)."""
    files = {p for pat in ("log.*", "stdout*.txt") for p in Path(folder).glob(pat) if p.is_file()}
    return sorted(files, key=lambda p: p.stat().st_mtime)


def last_thermo_step(folder: Path) -> int:
    """The latest step any thermo table of the folder's logs (`run_logs`) printed."""
    last = 0
    for log in run_logs(folder):
        for line in log.read_text(errors="replace").splitlines():
            m = THERMO_RE.match(line)
            if m:
                last = max(last, int(m.group(1)))
    return last


def _prune_restarts(folder: Path, last_step: int, keep: int = 2) -> None:
    files = restart_files(folder)
    complete = [f for k, f in enumerate(files) if k < len(files) - 1 or last_step > f[0]]
    for _, path in complete[:-keep]:
        path.unlink(missing_ok=True)


def run_deck(deck: Deck, exe: Path | None = None, np_: int = 1, progress: bool = True, mpirun: str = "mpirun",
             extra: Sequence[str] = (), timeout: float | None = None, input_name: str | None = None,
             log_name: str = "log.run", first_step: int = 0, stop_after_step: int | None = None) -> RunResult:
    """Run a deck in its folder with a progress bar (tqdm) fed by the thermo output.

    ``input_name``/``first_step``: another input of the deck folder (``in.resume``) and the step it
    starts from; ``stop_after_step``: kill the run once it printed a later step (for tests of
    interrupted runs)."""
    exe = exe or find_executable("stock" if deck.meta.get("experiment") == "repose" else "auto")
    cmd = [str(exe), "-in", input_name or deck.input.name, "-log", "log.liggghts" if log_name == "log.run"
           else log_name.replace("log.run", "log.liggghts"), *extra]
    if shutil.which("stdbuf"):  # line-buffered stdout, so the bar moves with every thermo line
        cmd = ["stdbuf", "-oL", *cmd]
    if np_ > 1:
        cmd = [mpirun, "-np", str(np_), *cmd]
    log = deck.folder / log_name
    t0 = time.time()
    last = first_step
    checkpoints = int(deck.meta.get("checkpoint_every_steps", 0) or 0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=deck.steps, initial=min(first_step, deck.steps), unit="step", desc=deck.folder.name,
                   file=sys.stderr, dynamic_ncols=True, mininterval=1.0)
    with open(log, "w", buffering=1) as fh:  # line-buffered: `status` reads it while the run goes on
        proc = subprocess.Popen(cmd, cwd=deck.folder, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                bufsize=1)
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                fh.write(line)
                m = THERMO_RE.match(line)
                if m:
                    step = int(m.group(1))
                    if bar is not None and step > last:
                        bar.update(min(step, deck.steps) - min(last, deck.steps))
                        bar.set_postfix_str(f"t = {step * deck.dt:.4g} of {deck.steps * deck.dt:.4g} s simulated",
                                            refresh=False)
                    last = max(last, step)
                    if checkpoints:
                        _prune_restarts(deck.folder, last)
                    if stop_after_step is not None and last > stop_after_step:
                        proc.kill()
                        break
                elif line.startswith("ERROR") and bar is not None:
                    bar.write(line.rstrip())
                if timeout is not None and time.time() - t0 > timeout:
                    proc.kill()
                    break
        finally:
            rc = proc.wait()
            if bar is not None:
                bar.close()
    return RunResult(rc, time.time() - t0, log, last)


def resume_deck(deck: Deck, exe: Path | None = None, np_: int = 1, progress: bool = True,
                stop_after_step: int | None = None) -> RunResult:
    """Continue an interrupted run of ``deck`` from its newest complete restart file with the deck's
    ``in.resume`` (output to ``log.run.resume.<step>``)."""
    resume = deck.meta.get("resume")
    if not resume or not (deck.folder / str(resume)).is_file():
        raise FileNotFoundError(f"{deck.folder}: the deck has no resume input (regenerate it)")
    found = latest_complete_restart(deck.folder, last_thermo_step(deck.folder))
    if found is None:
        raise FileNotFoundError(f"{deck.folder}: no complete restart file in {deck.folder / 'restart'}")
    step, path = found
    extra = ["-var", "restart_file", str(path.relative_to(deck.folder)), "-var", "resume_tag", str(step)]
    return run_deck(deck, exe, np_, progress, extra=extra, input_name=str(resume), log_name=f"log.run.resume.{step}",
                    first_step=step, stop_after_step=stop_after_step)


def measure_step_time(log: str | Path) -> dict[str, float]:
    """DEM cost from a finished LIGGGHTS log: seconds per step and microseconds per sphere-step.

    Uses the thermo lines ``step atoms ke cpu`` (the decks' thermo_style) and
    the 'Loop time of T on P procs for N steps with A atoms' lines.
    """
    tot_t = tot_steps = tot_atom_steps = 0.0
    procs = 1
    for line in Path(log).read_text(errors="replace").splitlines():
        m = re.match(r"Loop time of ([-+0-9.eE]+) on (\d+) procs for (\d+) steps with (\d+) atoms", line)
        if m:
            t, p, n, a = float(m.group(1)), int(m.group(2)), int(m.group(3)), int(m.group(4))
            tot_t += t
            tot_steps += n
            tot_atom_steps += n * a  # atoms at the end of the run: an upper bound while pouring
            procs = p
    if tot_steps == 0:
        raise ValueError(f"{log}: no 'Loop time' lines (did the run finish?)")
    return {"wall_s": tot_t, "steps": tot_steps, "procs": procs, "s_per_step": tot_t / tot_steps,
            "us_per_sphere_step": 1e6 * tot_t * procs / max(tot_atom_steps, 1.0)}


@dataclass
class CostEstimate:
    lbm_core_h: float
    dem_core_h: float
    lattice_nodes: int
    lbm_steps: int
    dem_steps: int
    n_spheres: int

    @property
    def core_h(self) -> float:
        return self.lbm_core_h + self.dem_core_h

    def summary(self) -> str:
        return (f"{self.core_h:.0f} core-hours (LBM {self.lbm_core_h:.0f}: {self.lattice_nodes:,} nodes x "
                f"{self.lbm_steps:,} steps; DEM {self.dem_core_h:.0f}: {self.n_spheres:,} spheres x {self.dem_steps:,} steps)")


def lbm_time_step(dx: float, u_max: float, mach: float = 0.1) -> float:
    """dt_lbm such that u_max is ``mach`` times the lattice sound speed dx/dt/sqrt(3)."""
    return mach * dx / (u_max * 3**0.5)


def estimate_cost(lattice_nodes: int, sim_time: float, dx: float, dem_dt: float, n_spheres: int,
                  mlups_per_core: float, us_per_sphere_step: float, u_max: float = 0.5, mach: float = 0.1) -> CostEstimate:
    """Core-hours of a coupled run from measured LBM (MLUPS per core) and DEM (us per sphere-step) speeds.

    The LBM step follows from dx, u_max and the Mach number (fix lbm/fluid's
    ``u_max .. ma ..``); the coupling's own cost is counted in the LBM figure
    if mlups_per_core was measured with particles.
    """
    dt_lbm = max(lbm_time_step(dx, u_max, mach), dem_dt)
    n_lbm = int(round(sim_time / dt_lbm))
    n_dem = int(round(sim_time / dem_dt))
    lbm_s = lattice_nodes * n_lbm / (mlups_per_core * 1e6)
    dem_s = n_spheres * n_dem * us_per_sphere_step * 1e-6
    return CostEstimate(lbm_s / 3600, dem_s / 3600, lattice_nodes, n_lbm, n_dem, n_spheres)


def mlups_from_docs(path: str | Path) -> float | None:
    """First 'X MLUPS per core' (or 'MLUPS/core') figure in docs/performance.md, if any."""
    p = Path(path)
    if not p.exists():
        return None
    m = re.search(r"([0-9]+(?:\.[0-9]+)?)\s*MLUPS\s*(?:/|per)\s*core", p.read_text(), re.I)
    return float(m.group(1)) if m else None


@dataclass
class CoupledBench:
    """The whole coupled paper-flume LBM step (DEM sub-steps included) as benchmarks/bench_coupled_flume.py
    measured it: one BENCH line, its lattice and the fluid-alone speed of the same run."""

    ms_per_lbm_step: float
    ranks: int
    sk: float
    nodes: int
    fluid_mlups_per_core: float | None
    cpu: str
    source: Path

    @property
    def core_s_per_node_update(self) -> float:
        return 1e-3 * self.ms_per_lbm_step * self.ranks / self.nodes


def coupled_bench(results_dir: str | Path, sk: float = 0.7) -> CoupledBench | None:
    """The newest ``bench_coupled_flume_YYYY-MM-DD.txt`` in ``results_dir`` (the benchmark's own output; the
    files with other names are studies of one knob): its last BENCH line at this Sk with the most ranks (a file
    holds runs in the order they were made; the last is the current code)."""
    files = sorted(f for f in Path(results_dir).glob("bench_coupled_flume_*.txt")
                   if re.fullmatch(r"bench_coupled_flume_\d{4}-\d{2}-\d{2}\.txt", f.name))
    if not files:
        return None
    nodes = 0
    fluid: dict[int, float] = {}
    best: CoupledBench | None = None
    for line in files[-1].read_text(errors="replace").splitlines():
        m = re.search(r"lattice (\d+) x (\d+) x (\d+)", line)
        if m:
            nodes = int(m.group(1)) * int(m.group(2)) * int(m.group(3))
        m = re.match(r"\s*(\d+) grid .*fluid alone\s+[0-9.]+ ms/step \(([0-9.]+) MLUPS\)", line)
        if m:
            fluid[int(m.group(1))] = float(m.group(2)) / int(m.group(1))
        if line.startswith("BENCH "):
            rec = json.loads(line[6:])
            if rec.get("kind") != "coupled_flume" or abs(float(rec["sk"]) - sk) > 1e-9 or not nodes:
                continue
            r = int(rec["ranks"])
            if best is None or r >= best.ranks:
                best = CoupledBench(float(rec["ms_per_lbm_step"]), r, float(rec["sk"]), nodes, fluid.get(r),
                                    str(rec.get("cpu", "")), files[-1])
    return best


def measure_lbm_speed(log: str | Path) -> dict[str, float]:
    """Coupled-run speed from a liggghts_lbm log: lattice updates per second per core (MLUPS/core).

    Reads 'lattice A x B x C nodes', 'dt_lbm = ... = N DEM step(s)' (fix lbm/fluid's
    setup lines) and the 'Loop time' lines; everything (DEM, coupling, output)
    is charged to the lattice updates, so this is the figure to extrapolate
    coupled runs with.
    """
    text = Path(log).read_text(errors="replace")
    m = re.search(r"lattice (\d+) x (\d+) x (\d+) nodes", text)
    e = re.search(r"dt_lbm = [-+0-9.eE]+ s = (\d+) DEM step", text)
    if not m or not e:
        raise ValueError(f"{log}: no lbm/fluid setup lines")
    nodes = int(m.group(1)) * int(m.group(2)) * int(m.group(3))
    every = int(e.group(1))
    dem = measure_step_time(log)
    lbm_steps = dem["steps"] / every
    return {"nodes": nodes, "lbm_steps": lbm_steps, "wall_s": dem["wall_s"], "procs": dem["procs"],
            "mlups_per_core": nodes * lbm_steps / (dem["wall_s"] * dem["procs"]) / 1e6}
