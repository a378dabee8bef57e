"""lbmdem experiments status: a run's progress, speed, Mach and restart read from its folder."""

from __future__ import annotations

import json
import os
import time

import pytest

from lbmdem.experiments.cli import build_parser_for_pipeline
from lbmdem.experiments.status import format_status, read_segments, run_status

LOG = """LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0)
  dt_lbm = 4.74e-05 s = 6 DEM step(s)
    Step    Atoms         KinEng            CPU         lbm[5]         lbm[6]
       1     3760  4.7042593e-12              0  1.1610346e-05  1.9064004e-06
    6330     7600  0.00056479081      16.859923     0.27925619    0.045853425
Loop time of 16.86 on 2 procs for 6329 steps with 7600 atoms
    Step    Atoms         KinEng            CPU         lbm[5]         lbm[6]
   12000    20000  0.0015129858              0     0.52362265     0.08597801
WARNING: something LIGGGHTS says between two thermo lines
   18000    20000  0.0012498634           21.0     0.91        0.1500
mpirun: Forwarding signal 18 to job
   24000    20000  0.0012498634           42.0     0.80        0.1300
"""


def _folder(tmp_path, log: str, restarts=(6000, 12000, 18000)):
    d = tmp_path / "run"
    (d / "restart").mkdir(parents=True)
    (d / "deck.json").write_text(json.dumps({"folder": ".", "input": "in.flume", "steps": 60000, "dt": 1e-5,
                                             "meta": {"experiment": "flume"}}))
    (d / "in.flume").write_text("fix lbm all lbm/fluid dx 0.0005 nu 1e-06 mach_limit 0.25\n")
    for s in restarts:
        (d / "restart" / f"flume.{s}.restart").write_bytes(b"x")
    (d / "log.flume").write_text(log)
    return d


def test_thermo_tables_survive_interleaved_lines():
    seg = read_segments(LOG)
    assert [len(s.rows) for s in seg] == [2, 3]
    assert seg[1].column("f_lbm[6]") == [0.08597801, 0.15, 0.13] and seg[1].column("Step") == [12000, 18000, 24000]


def test_status_of_a_run_in_progress(tmp_path):
    st = run_status(_folder(tmp_path, LOG))
    assert st.step == 24000 and st.sim_time == pytest.approx(0.24) and st.fraction == pytest.approx(0.4)
    assert st.every == 6
    # the last table: 12000 DEM steps = 2000 LBM steps in 42 s
    assert st.ms_per_lbm_step == pytest.approx(21.0)
    assert st.hours_to_go == pytest.approx(36000 / 6 * 21.0 / 3.6e6)
    assert (st.max_mach, st.max_mach_step, st.last_mach, st.max_speed) == (0.15, 18000, 0.13, 0.91)
    assert st.mach_limit == 0.25
    # 18000 is complete (a later step was printed), so is every older one
    assert st.restart is not None and st.restart[0] == 18000
    assert st.state.startswith("running") and not st.errors
    text = format_status(st, 2)
    assert "60 % of it" in text and "--resume" in text and "t = 0.240 s of 0.6 s" in text


def test_status_of_a_stopped_run(tmp_path, capsys):
    err = ("ERROR: Fix lbm/fluid: max Mach number 0.30388498 (speed 1.1104308 m/s) at LBM step 13100 "
           "exceeds the limit 0.3 (mach_limit)")
    d = _folder(tmp_path, LOG + err + "\n", restarts=(6000, 24000))
    old = time.time() - 7200
    os.utime(d / "log.flume", (old, old))
    st = run_status(d)
    assert st.state == "stopped with an error" and st.errors == [err]
    # 24000 is the last printed step, so its restart file may be incomplete
    assert st.restart is not None and st.restart[0] == 6000
    p = build_parser_for_pipeline()
    ns = p.parse_args(["status", str(d)])
    assert ns.func(ns) == 1
    out = capsys.readouterr().out
    assert "stopped with an error" in out and "max Mach number 0.30388498" in out
    ns = p.parse_args(["status", str(tmp_path / "nothing")])
    assert ns.func(ns) == 2


def test_status_of_a_finished_run(tmp_path):
    """LIGGGHTS 3.8 ends a run with its loop statistics and prints no ``Total wall time``: a run whose last
    table was closed by ``Loop time of`` at the deck's last step is finished; one still at its last row is not."""
    tail = ("   60000    20000  0.0012498634           90.0     0.80        0.1300\n"
            "Loop time of 90 on 2 procs for 48000 steps with 20000 atoms\n"
            "Neighbor list builds = 34\nDangerous builds = 0\n")
    d = _folder(tmp_path, LOG + tail)
    old = time.time() - 60
    os.utime(d / "log.flume", (old, old))
    st = run_status(d)
    assert st.finished and st.step == 60000 and st.state == "finished"
    (d / "log.flume").write_text(LOG + tail.split("Loop")[0])  # the last row written, the run not closed
    os.utime(d / "log.flume", (old, old))
    st = run_status(d)
    assert not st.finished and st.state.startswith("running (or stopped")
    short = _folder(tmp_path / "short", LOG + "Loop time of 42 on 2 procs for 12000 steps with 20000 atoms\n")
    os.utime(short / "log.flume", (old, old))
    assert run_status(short).finished and run_status(short).state != "finished"  # closed, but at 24000 of 60000


def test_resume_picks_the_restart_status_reports(tmp_path):
    """A run started by hand logs to log.flume, not log.run*: the resume rule must still see how far it got,
    and so continue from the same restart file ``status`` names (18000, not the older 12000)."""
    from lbmdem.experiments.runner import last_thermo_step, latest_complete_restart

    d = _folder(tmp_path, LOG)
    (d / "stdout.txt").write_text("    Step    Atoms         KinEng            CPU\n   24600    20000  0.001  50.0\n")
    assert last_thermo_step(d) == 24600
    assert latest_complete_restart(d, last_thermo_step(d)) == run_status(d).restart
    assert run_status(d).restart is not None and run_status(d).restart[0] == 18000


def test_status_sees_the_run_process_and_a_restart_past_the_log(tmp_path):
    """LIGGGHTS' log lags (block-buffered): a restart file past its last thermo row sets the step reached,
    and a process working in the folder on an input (-in) makes the run "running" whatever the log's age."""
    import subprocess
    import sys

    d = _folder(tmp_path, LOG, restarts=(6000, 24000, 30000))
    old = time.time() - 7200
    os.utime(d / "log.flume", (old, old))
    st = run_status(d)
    assert st.step == 30000 and st.step_from_restart and st.state == "not running"
    assert st.restart is not None and st.restart[0] == 24000  # 30000 may still be being written
    assert "the log lags" in format_status(st)
    (d / "log.run.resume.6000").write_text("ERROR: an earlier attempt that failed\n")  # older than the run
    os.utime(d / "log.run.resume.6000", (old - 60, old - 60))
    assert run_status(d).state == "stopped with an error"
    fake = d / "fake_liggghts"
    fake.write_text("#!/bin/sh\nread line\n")  # waits on its stdin without forking (a fork shares the cmdline)
    fake.chmod(0o755)
    proc = subprocess.Popen([str(fake), "-in", "in.flume"], cwd=d, stdin=subprocess.PIPE)
    wrapper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)", "-in", "in.flume"], cwd=d)
    try:
        for _ in range(200):  # until the child has its cwd and command line (a loaded machine can take seconds)
            st = run_status(d)
            if st.pids:
                break
            time.sleep(0.05)
        assert st.pids == [proc.pid] and st.state == f"running (pid {proc.pid})", (st.pids, proc.pid, st.state)
    finally:
        proc.kill()
        wrapper.kill()
        proc.wait()
        wrapper.wait()


def test_resume_averages_over_the_window_of_the_decks_own_scale(monkeypatch, tmp_path):
    """`flume --resume` of a paper deck analyses it over the paper's window (the last 30 of 40 s), not
    over --scale's default (quick: from 1 s, which took in the fill's tail: q* 5.5e-5 instead of -2e-7)."""
    from pathlib import Path

    from lbmdem.experiments import pipelines, runner
    from lbmdem.experiments.scales import params

    class Done:
        returncode, wall_s, log = 0, 1.0, "log"

    seen: list[float] = []

    def fake_analysis(folder, t_average_from=10.0, **kw):
        seen.append(t_average_from)
        return {"slope": 0.05, "tau_star": 0.1, "q_star": 0.0, "t_average_from": t_average_from}

    monkeypatch.setattr(runner, "resume_deck", lambda *a, **k: Done())
    monkeypatch.setattr(runner, "find_executable", lambda *a, **k: Path("liggghts_lbm"))
    monkeypatch.setattr(pipelines, "analyse_flume", fake_analysis)
    repo = Path(__file__).resolve().parents[2]
    for scale in ("paper", "quick"):
        deck = sorted((repo / "inputs" / "flume" / scale).glob("S0.0*_sk0.7"))[0]
        ns = build_parser_for_pipeline().parse_args(["flume", "--resume", str(deck)])
        assert ns.func(ns) == 0
        assert seen[-1] == params(scale, "flume")["t_average_from"], scale
    assert seen == [10.0, 1.0]
