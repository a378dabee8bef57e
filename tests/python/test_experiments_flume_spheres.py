"""The glass-sphere reference flume deck (paper 3.1): plain sphere atoms
(LIGGGHTS' particletemplate/multisphere refuses one sphere), nve/sphere, a
per-atom body dump with the multisphere body dump's column names; it runs on
liggghts_lbm and the flume analysis reads it."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest

from lbmdem.experiments import decks, pipelines


def sphere_flume(tmp_path, sim_time=0.004):
    fl = decks.FluidSpec(dx=1e-3, shrink=0.0, u_max=0.5, bulk_tau=1.0)
    return decks.flume_deck(tmp_path / "sp", [], fl, 0.05, n_grains=6, L=0.03, W=0.011, H=0.05, sim_time=sim_time,
                            sphere_diameter=4e-3, rho_s=2500.0, dump_body_every_s=0.001)


def test_sphere_flume_deck_uses_plain_spheres(tmp_path):
    d = sphere_flume(tmp_path)
    t = d.input.read_text()
    assert "particletemplate/sphere" in t and "radius constant 0.002" in t and "density constant 2500" in t
    assert "particletemplate/multisphere" not in t and "fix integr all nve/sphere" in t
    assert "fix integr all multisphere" not in t and "orientation random" not in t
    assert "compute cx all property/atom x y z" in t and "multisphere property" not in t
    assert "particles_in_region 6" in t and d.meta["spheres"] and d.meta["n_spheres_total"] == 6


@pytest.mark.liggghts
def test_sphere_flume_runs_and_is_analysed(tmp_path, liggghts_lbm):
    d = sphere_flume(tmp_path)
    r = subprocess.run([str(liggghts_lbm), "-in", d.input.name, "-log", "log.liggghts"], cwd=d.folder,
                       capture_output=True, text=True, errors="replace", timeout=300)
    assert r.returncode == 0, r.stdout[-3000:]
    # the deck's bulk_viscosity (from FluidSpec.dt_lbm) gives the fix's dt_lbm bulk_tau = 1
    m = re.search(r"bulk_tau = ([0-9.eE+-]+)", r.stdout)
    assert m and float(m.group(1)) == pytest.approx(1.0, abs=1e-5)
    s = pipelines.body_series(d)
    assert s["x"].shape[1] == 6 and len(s["t"]) >= 3
    assert np.allclose(s["quat"][..., 0], 1.0)  # spheres: identity orientation
    # released at rest in still water: slowly sinking (sub-mm in 4 ms), nothing flung around
    assert np.all(np.abs(s["v"][-1]) < 0.1) and np.all(np.abs(s["omega"][-1]) < 50.0)


def test_flume_deck_removes_insert_pack_once_filled(tmp_path):
    d = sphere_flume(tmp_path, sim_time=0.2)
    t = d.input.read_text()
    every = int(re.search(r"insert_every (\d+)", t).group(1))
    passes = int(re.search(r"variable fill_pass loop (\d+)", t).group(1))
    # the refill loop never runs past the end of the run, and the run ends at the deck's step count
    assert 1 + passes * every <= d.steps and f"run {d.steps} upto" in t
    assert t.index("label fill_done") < t.index("unfix ins") < t.index(f"run {d.steps} upto")
    short = sphere_flume(tmp_path / "short", sim_time=0.004)  # shorter than two refills: no loop
    ts = short.input.read_text()
    assert "fill_loop" not in ts and "unfix ins" in ts


@pytest.mark.liggghts
@pytest.mark.parametrize("threshold,passes_run", [(6, 0), (7, 3)])
def test_flume_fill_loop_runs_in_liggghts(tmp_path, liggghts_lbm, threshold, passes_run):
    """All 6 spheres go in at the first insertion, so the loop ends at once; with an unreachable
    count (7) it refills until its pass limit and still ends exactly at the deck's last step."""
    d = sphere_flume(tmp_path, sim_time=0.2)
    d.input.write_text(d.input.read_text().replace('>= 6"', f'>= {threshold}"'))
    r = subprocess.run([str(liggghts_lbm), "-in", d.input.name, "-log", "log.liggghts"], cwd=d.folder,
                       capture_output=True, text=True, errors="replace", timeout=300)
    assert r.returncode == 0, r.stdout[-3000:]
    log = (d.folder / "log.liggghts").read_text()
    every = int(re.search(r"insert_every (\d+)", log).group(1))
    assert len(re.findall(rf"^run {every}$", log, flags=re.M)) == passes_run
    assert re.search(r"^unfix ins$", log, flags=re.M)
    loops = re.findall(r"Loop time of \S+ on \d+ procs for (\d+) steps with (\d+) atoms", log)
    assert sum(int(n) for n, _ in loops) == d.steps and all(int(a) == 6 for _, a in loops)


@pytest.mark.liggghts
def test_flume_with_template_batches_fills_batch_by_batch(tmp_path, liggghts_lbm, repo, monkeypatch):
    """Library grains in three template batches (as the paper decks: LIGGGHTS' template init stays small,
    and the long run has no template left): each batch is inserted by its own fill loop, then its
    insertion fix, distribution and templates are unfixed; all grains end up in the flume."""
    from lbmdem.experiments import library

    monkeypatch.setattr(decks, "TEMPLATE_BATCH", 2)
    lib = library.load_library(repo / "multisphere_templates", limit=5)
    fl = decks.FluidSpec(dx=1e-3, shrink=0.7, u_max=0.5, bulk_tau=1.0)
    d = decks.flume_deck(tmp_path / "fl", lib, fl, 0.05, n_grains=5, max_uses=1, L=0.03, W=0.011, H=0.05,
                         sim_time=0.3, dump_body_every_s=0.01)
    t = d.input.read_text()
    assert [tt["batch"] for tt in d.meta["templates"]] == [1, 1, 2, 2, 3]
    for k, cum in ((1, 2), (2, 4), (3, 5)):
        assert f"label fill_done{k}" in t and f"particles_in_region {cum} " in t
    assert t.count("unfix pdd") == 3 and t.count("unfix ins") == 3
    r = subprocess.run([str(liggghts_lbm), "-in", d.input.name, "-log", "log.liggghts"], cwd=d.folder,
                       capture_output=True, text=True, errors="replace", timeout=600)
    assert r.returncode == 0, r.stdout[-3000:]
    loops = re.findall(r"Loop time of \S+ on \d+ procs for (\d+) steps with (\d+) atoms", r.stdout)
    assert sum(int(n) for n, _ in loops) == d.steps
    s = pipelines.body_series(d)
    assert s["x"].shape[1] == 5 and sorted(set(int(v) for v in s["type"])) <= [1, 2, 3, 4, 5]


@pytest.mark.liggghts
def test_interrupted_flume_run_resumes_to_the_uninterrupted_result(tmp_path, liggghts_lbm):
    """The main run writes a restart file every 0.004 s here; a run killed after its second one and
    continued with ``resume_deck`` (in.resume, the newest complete restart) ends where the straight run
    ends: same bodies, positions and velocities to the dumps' 6 digits (the default geometry_tolerance:
    the cache is in the restart file), and the older restart files are pruned to two."""
    from lbmdem.experiments import runner

    def deck(folder):
        fl = decks.FluidSpec(dx=1e-3, shrink=0.0, u_max=0.5, bulk_tau=1.0)
        return decks.flume_deck(folder, [], fl, 0.05, n_grains=6, L=0.03, W=0.011, H=0.05, sim_time=0.03,
                                sphere_diameter=4e-3, rho_s=2500.0, dump_body_every_s=0.002, checkpoint_every_s=0.004)

    straight, broken = deck(tmp_path / "straight"), deck(tmp_path / "broken")
    ck = int(straight.meta["checkpoint_every_steps"])
    assert ck > 0 and (straight.folder / "in.resume").is_file()
    r = runner.run_deck(straight, liggghts_lbm, progress=False)
    assert r.returncode == 0, r.log.read_text()[-3000:]
    assert len(runner.restart_files(straight.folder)) == 2  # pruned to the two newest
    r = runner.run_deck(broken, liggghts_lbm, progress=False, stop_after_step=2 * ck + 1)
    assert r.returncode != 0 and r.last_step < straight.steps  # killed part-way
    r = runner.resume_deck(broken, liggghts_lbm, progress=False)
    assert r.returncode == 0, r.log.read_text()[-3000:]
    assert r.log.name.startswith("log.run.resume.")
    a, b = pipelines.body_series(straight), pipelines.body_series(broken)
    assert a["t"][-1] == b["t"][-1] and np.array_equal(a["ids"], b["ids"])
    np.testing.assert_array_equal(a["x"][-1], b["x"][-1])
    np.testing.assert_array_equal(a["v"][-1], b["v"][-1])


def test_seed_gives_another_realization(tmp_path):
    """--seed N changes the insertion seeds of the flume, settling and repose decks; seed 1 keeps the primes the
    shipped decks were written with (base + 1 onwards), and neighbouring seeds never share them."""
    import re

    from lbmdem.experiments.library import primes_above

    fl = decks.FluidSpec(dx=1e-3, shrink=0.0, u_max=0.5, bulk_tau=1.0)
    seeds = {}
    for seed in (1, 2, 3):
        d = decks.flume_deck(tmp_path / f"s{seed}", [], fl, 0.05, n_grains=6, L=0.03, W=0.011, H=0.05,
                             sim_time=0.004, sphere_diameter=4e-3, rho_s=2500.0, seed=seed)
        seeds[seed] = re.findall(r"insert/pack seed (\d+)", d.input.read_text())
    assert seeds[1] == [str(p) for p in primes_above(67867967 + 1, 1)]
    assert len({s[0] for s in seeds.values()}) == 3
    assert decks.run_seeds(100, 2, 3) == primes_above(101, 4)[1:]
    with pytest.raises(ValueError):
        decks.run_seeds(100, 0, 1)
