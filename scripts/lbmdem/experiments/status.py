"""Where a long run stands: ``lbmdem experiments status RUN_DIR...``.

Reads what a deck folder already holds -- deck.json (total steps, DEM time step), the LIGGGHTS logs
(``log.*`` and ``stdout*.txt``: thermo tables, fix lbm/fluid's ``dt_lbm = ... = N DEM step(s)`` line, ERROR lines, the
``Loop time of`` that closes each ``run``) and the restart files -- and reports the step and simulated time reached,
the recent speed in ms per LBM step with the time still to go, the largest fluid speed and Mach
number the thermo output saw (the flume decks print ``f_lbm[5] f_lbm[6]``) against the deck's Mach
limit, the newest complete restart file and the command that continues from it. Nothing is run or
written; a run in progress is read while it writes.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from lbmdem.analysis.thermo import Segment, read_segments
from lbmdem.experiments.decks import Deck
from lbmdem.experiments.runner import latest_complete_restart, restart_files, run_logs

DT_LBM_RE = re.compile(r"dt_lbm = [-+0-9.eE]+ s = (\d+) DEM step")
MACH_LIMIT_RE = re.compile(r"mach_limit\s+([0-9.eE+-]+)")
MACH_LIMIT_DEFAULT = 0.3  # fix lbm/fluid's default (docs/fix_lbm_fluid.md)
RECENT_ROWS = 6  # thermo rows of the last run segment that set the recent speed


@dataclass
class RunStatus:
    folder: Path
    total_steps: int
    dt: float
    every: int | None  # DEM steps per LBM step
    step: int
    segments: list[Segment]
    ms_per_lbm_step: float | None  # recent speed (last segment's last thermo rows)
    max_speed: float | None  # m/s, over all thermo rows that carry f_lbm[5]
    max_mach: float | None
    max_mach_step: int | None
    last_mach: float | None
    mach_limit: float
    restart: tuple[int, Path] | None
    errors: list[str]
    finished: bool  # the newest log's last run command ended (its table closed by "Loop time of")
    log_age_s: float | None  # seconds since the newest log was written
    experiment: str = ""  # deck.json meta "experiment"
    pids: list[int] = field(default_factory=list)  # LIGGGHTS processes working in the folder now
    step_from_restart: bool = False  # the newest restart file is past the logs' last thermo row

    @property
    def sim_time(self) -> float:
        return self.step * self.dt

    @property
    def fraction(self) -> float:
        return self.step / self.total_steps if self.total_steps else 0.0

    @property
    def hours_to_go(self) -> float | None:
        if self.ms_per_lbm_step is None or not self.every:
            return None
        return max(self.total_steps - self.step, 0) / self.every * self.ms_per_lbm_step / 3.6e6

    @property
    def state(self) -> str:
        if self.pids:  # before the errors: an earlier attempt's log may hold some
            return "running (pid " + ", ".join(map(str, self.pids)) + ")"
        if self.errors:
            return "stopped with an error"
        if self.finished and self.step >= self.total_steps:
            return "finished"
        if self.log_age_s is not None and self.log_age_s < 900:
            return "running (or stopped within the last 15 minutes)"
        return "not running"


def recent_ms_per_lbm_step(segments: list[Segment], every: int | None) -> float | None:
    """ms per LBM step from the last rows of the newest table with a CPU column and >= 2 rows."""
    if not every:
        return None
    for seg in reversed(segments):
        steps, cpu = seg.column("Step"), seg.column("CPU")
        if steps is None or cpu is None or len(steps) < 2:
            continue
        k0 = max(0, len(steps) - 1 - RECENT_ROWS)
        ds, dc = steps[-1] - steps[k0], cpu[-1] - cpu[k0]
        if ds > 0 and dc > 0:
            return 1e3 * dc / (ds / every)
    return None


LAUNCHERS = ("mpirun", "mpiexec", "orterun", "stdbuf", "timeout", "nohup")


def running_processes(folder: Path) -> list[int]:
    """Processes whose working directory is ``folder`` and whose command line reads an input (``-in``):
    the LIGGGHTS ranks of a run (launchers and Python wrappers left out). Empty where /proc is not there."""
    proc = Path("/proc")
    if not proc.is_dir():
        return []
    target = folder.resolve()
    out = []
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            if Path(os.readlink(d / "cwd")).resolve() != target:
                continue
            argv = [a.decode(errors="replace") for a in (d / "cmdline").read_bytes().split(b"\0") if a]
        except OSError:
            continue
        if not argv or "-in" not in argv:
            continue
        exe = os.path.basename(argv[0])
        if exe in LAUNCHERS or exe.startswith("python"):
            continue
        out.append(int(d.name))
    return sorted(out)


def run_status(folder: str | Path) -> RunStatus:
    folder = Path(folder)
    deck = Deck.load(folder)
    logs = run_logs(folder)
    segments: list[Segment] = []
    errors: list[str] = []
    every: int | None = None
    finished = False
    for log in logs:
        text = log.read_text(errors="replace")
        m = DT_LBM_RE.search(text)
        if m:
            every = int(m.group(1))
        errors += [ln.strip() for ln in text.splitlines() if ln.startswith("ERROR")]
        # of the newest log, read last: LIGGGHTS 3.8 prints no ``Total wall time``; a run is over when
        # its last table was closed by ``Loop time of``
        own = read_segments(text)
        segments += own
        finished = bool(own) and own[-1].closed
    step = int(max((s.rows[-1][0] for s in segments), default=0))
    # LIGGGHTS' -log file is block-buffered: a restart file written since its last thermo row is the
    # better lower bound on the step reached (the file of that step may still be being written)
    files = restart_files(folder)
    step_from_restart = bool(files) and files[-1][0] > step
    if step_from_restart:
        step = files[-1][0]
    max_speed = max_mach = last_mach = None
    max_mach_step = None
    for seg in segments:
        speed, mach, steps = seg.column("f_lbm[5]"), seg.column("f_lbm[6]"), seg.column("Step")
        if speed:
            max_speed = max([*speed, *([max_speed] if max_speed is not None else [])])
        if mach and steps:
            k = max(range(len(mach)), key=mach.__getitem__)
            if max_mach is None or mach[k] > max_mach:
                max_mach, max_mach_step = mach[k], int(steps[k])
            last_mach = mach[-1]
    limit = MACH_LIMIT_DEFAULT
    for name in (deck.input.name, "in.resume"):
        p = folder / name
        if p.is_file():
            m = MACH_LIMIT_RE.search(p.read_text(errors="replace"))
            if m:
                limit = float(m.group(1))
                break
    age = time.time() - logs[-1].stat().st_mtime if logs else None
    return RunStatus(folder, deck.steps, deck.dt, every, step, segments, recent_ms_per_lbm_step(segments, every),
                     max_speed, max_mach, max_mach_step, last_mach, limit, latest_complete_restart(folder, step),
                     errors, finished, age, str(deck.meta.get("experiment", "")), running_processes(folder),
                     step_from_restart)


def format_status(s: RunStatus, np_hint: int = 2) -> str:
    lines = [f"{s.folder}: {s.state}",
             f"  step {s.step} of {s.total_steps} ({100 * s.fraction:.1f} %), t = {s.sim_time:.3f} s of "
             f"{s.total_steps * s.dt:.3g} s" + (" (at least: the newest restart file; the log lags)"
                                                 if s.step_from_restart else "")]
    if s.ms_per_lbm_step is not None:
        h = s.hours_to_go
        lines.append(f"  speed {s.ms_per_lbm_step:.1f} ms per LBM step ({s.every} DEM steps) over the last thermo "
                     f"rows; {h:.2f} h to go at that speed")
    if s.max_mach is not None:
        lines.append(f"  largest fluid speed {s.max_speed:.3g} m/s; largest Mach {s.max_mach:.3f} at step "
                     f"{s.max_mach_step} (limit {s.mach_limit:g}, {100 * s.max_mach / s.mach_limit:.0f} % of it), "
                     f"latest {s.last_mach:.3f}")
    else:
        lines.append("  no Mach column in the thermo output (f_lbm[6]); the guard still checks every check_every steps")
    if s.restart:
        rs, rp = s.restart
        resume = (f"; continue with `lbmdem experiments flume --resume {s.folder} --np {np_hint}`"
                  if s.experiment == "flume" else "")
        lines.append(f"  newest complete restart {rp.relative_to(s.folder)} (t = {rs * s.dt:.3f} s){resume}")
    else:
        lines.append("  no complete restart file yet")
    lines += [f"  {e}" for e in s.errors[:3]]
    return "\n".join(lines)
