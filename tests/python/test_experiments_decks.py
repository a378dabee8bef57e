"""Template libraries, deck generators, runner, cost estimate and the experiments CLI."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from lbmdem.experiments import decks, library, runner
from lbmdem.experiments.cli import build_parser_for_pipeline


@pytest.fixture(scope="module")
def lib():
    return library.synthetic_library(6, seed=3)


def test_synthetic_library_is_gravel_like(lib):
    d = np.array([e.template.d_o for e in lib])
    sf = np.array([e.S_f for e in lib])
    assert np.all((d > 2.5e-3) & (d < 6e-3)) and abs(d.mean() - 3.9e-3) < 0.6e-3
    assert np.all((sf > 0.4) & (sf < 0.95))
    assert all(e.template.n == 20 for e in lib)


def test_choose_respects_max_uses(lib):
    picks = library.choose(lib, 17, max_uses=3)
    assert sum(c for _, c in picks) == 17 and max(c for _, c in picks) <= 3
    with pytest.raises(ValueError):
        library.choose(lib, 19, max_uses=3)
    assert library.primes_above(10000, 3) == [10007, 10009, 10037]


def test_load_library_with_metadata(tmp_path, lib):
    for e in lib[:3]:
        library.write_template(tmp_path / f"{e.name}.txt", e.template.centers, e.template.radii)
    with open(tmp_path / "metadata.csv", "w") as fh:
        fh.write("name,volume,d_o,S_f\n")
        for e in lib[:3]:
            fh.write(f"{e.name},1e-8,2.7e-3,0.5\n")
    got = library.load_library(tmp_path)
    assert len(got) == 3 and got[0].template.volume == 1e-8 and got[0].S_f == 0.5 and got[0].template.d_o == 2.7e-3
    with pytest.raises(FileNotFoundError):
        library.load_library(tmp_path / "nope")


def test_repose_deck_contents(tmp_path, lib):
    d = decks.repose_deck(tmp_path / "rep", lib, n_grains=12, table_radius=0.01, pour_time=0.2, settle_time=0.1)
    text = d.input.read_text()
    for kw in ("hooke/stiffness", "kn peratomtypepair 2 2000", "kt peratomtypepair 2 571.4", "gamman_abs",
               "coefficientFriction peratomtypepair 2 0.8", "density constant 2471", "fix integr all multisphere",
               "particledistribution/discrete", "orientation random"):
        assert kw in text, kw
    assert len(list((tmp_path / "rep" / "templates").glob("*.txt"))) == len(d.meta["templates"])
    d2 = decks.Deck.load(tmp_path / "rep")
    assert d2.steps == d.steps and d2.dt == d.dt and d2.meta["n_grains"] == 12
    assert sum(t["count"] for t in d.meta["templates"]) == 12


def test_fluid_decks_contents(tmp_path, lib):
    fl = decks.FluidSpec(dx=1e-3, shrink=0.7)
    s = decks.settling_deck(tmp_path / "set", lib[0], fl, box=(0.03, 0.03, 0.09), release_height=0.07, sim_time=0.1)
    t = s.input.read_text()
    assert "lbm/fluid dx 0.001 nu 1e-06 rho 1000" in t and "boundary x periodic boundary y periodic boundary z noslip" in t
    assert "lbm/couple fluid lbm shrink 0.7 buoyancy yes" in t and "boundary p p f" in t
    f = decks.flume_deck(tmp_path / "fl", lib, fl, 0.05, n_grains=10, L=0.03, W=0.011, H=0.05, sim_time=0.1)
    with pytest.raises(ValueError):
        decks.flume_deck(tmp_path / "bad", lib, fl, 0.05, n_grains=10, L=0.0305, W=0.011, H=0.05)
    t = f.input.read_text()
    th = np.arctan(0.05)
    assert f"vector {np.sin(th):.10g} 0 {-np.cos(th):.10g}" in t
    assert f"boundary y navier {decks.FLUME_NAVIER_SLIP_DX * 1e-3:g} boundary zlo noslip boundary zhi freeslip" in t
    assert f.meta["navier_slip"] == pytest.approx(decks.FLUME_NAVIER_SLIP_DX * 1e-3)
    fb = decks.flume_deck(tmp_path / "flb", lib, fl, 0.05, n_grains=10, L=0.03, W=0.011, H=0.05, sim_time=0.1,
                          navier_slip=0.0021)
    assert "boundary y navier 0.0021 boundary zlo" in fb.input.read_text()
    for bad in (-1e-4, 0.006):  # a negative slip length, or one beyond the half width
        with pytest.raises(ValueError, match="navier_slip"):
            decks.flume_deck(tmp_path / "bad_b", lib, fl, 0.05, n_grains=10, L=0.03, W=0.011, H=0.05, navier_slip=bad)
    assert "gravity_from grav downslope x" in t and "particles_in_region 10" in t
    # ranks split the flume along x only (LIGGGHTS' default cuts the height for 2 ranks: the bed on one rank)
    assert "\nprocessors * 1 1\nregion domain" in t
    assert "\nprocessors * 1 1\nread_restart" in (f.folder / "in.resume").read_text()
    assert "interpolation" not in t  # Bouzidi, the default of lbm/couple
    fs = decks.FluidSpec(dx=1e-3, shrink=0.7, interpolation="simple")
    f2 = decks.flume_deck(tmp_path / "fl2", lib, fs, 0.05, n_grains=10, L=0.03, W=0.011, H=0.05, sim_time=0.1)
    assert "lbm/couple fluid lbm shrink 0.7 buoyancy yes interpolation simple" in f2.input.read_text()
    assert "precision" not in t  # double, the default of lbm/fluid
    f3 = decks.flume_deck(tmp_path / "fl3", lib, decks.FluidSpec(dx=1e-3, shrink=0.7, precision="single"), 0.05,
                          n_grains=10, L=0.03, W=0.011, H=0.05, sim_time=0.1)
    assert "precision single" in f3.input.read_text()
    sp = decks.flume_deck(tmp_path / "sp", [], fl, 0.05, n_grains=10, L=0.03, W=0.011, H=0.05, sim_time=0.1,
                          sphere_diameter=4e-3, rho_s=2500.0)
    assert "density constant 2500" in sp.input.read_text() and sp.meta["spheres"]


def test_runner_progress_with_fake_executable(tmp_path, lib):
    d = decks.repose_deck(tmp_path / "rep", lib, n_grains=6, table_radius=0.01, pour_time=0.1, settle_time=0.05)
    fake = tmp_path / "fake_liggghts"
    fake.write_text("#!/bin/sh\necho '    Step    Atoms  KinEng CPU'\nfor s in 0 100 200; do echo \"  $s  10  0.0  0.1\"; done\n"
                    "echo 'Loop time of 2.0 on 1 procs for 200 steps with 10 atoms'\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    res = runner.run_deck(d, fake, progress=True)
    assert res.returncode == 0 and res.last_step == 200
    m = runner.measure_step_time(res.log)
    assert m["s_per_step"] == pytest.approx(0.01) and m["us_per_sphere_step"] == pytest.approx(1000.0)


def test_cost_estimate_arithmetic():
    c = runner.estimate_cost(1_000_000, 1.0, 1e-3, 1e-5, 1000, mlups_per_core=10.0, us_per_sphere_step=1.0, u_max=0.5,
                             mach=0.1)
    dt = 0.1 * 1e-3 / (0.5 * 3**0.5)
    assert c.lbm_steps == round(1.0 / dt) and c.dem_steps == 100000
    assert c.lbm_core_h == pytest.approx(1e6 * c.lbm_steps / 1e7 / 3600)
    assert c.dem_core_h == pytest.approx(1000 * 1e5 * 1e-6 / 3600)


@pytest.mark.parametrize("sub", ["repose", "settling", "calibrate-sk", "flume", "orientation", "transport", "analyse",
                                 "pipeline", "cost"])
def test_cli_help(sub, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser_for_pipeline().parse_args([sub, "--help"])
    assert e.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_cli_writes_decks(tmp_path, repo):
    env = dict(os.environ, PYTHONPATH=str(repo / "scripts"))
    for args in (["repose", "--grains", "6", "--library", str(tmp_path / "none")],):
        r = subprocess.run([sys.executable, "-m", "lbmdem", "experiments", *args, "--out", str(tmp_path / "o")],
                           env=env, capture_output=True, text=True, timeout=300)
        # an explicit library that does not exist is an error, not a silent fallback
        assert r.returncode != 0 and "does not exist" in r.stderr
    p = build_parser_for_pipeline()
    ns = p.parse_args(["repose", "--grains", "6", "--out", str(tmp_path / "rep"), "--library", str(tmp_path / "lib")])
    library.synthetic_library(3, tmp_path / "lib")
    assert ns.func(ns) == 0 and (tmp_path / "rep" / "in.repose").exists()
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "fl"), "--library", str(tmp_path / "lib")])
    assert ns.func(ns) == 0 and (tmp_path / "fl" / "S0.05_sk0.7" / "in.flume").exists()
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "flb"), "--library", str(tmp_path / "lib"),
                       "--navier-slip", "0.0007"])
    assert ns.func(ns) == 0 and "boundary y navier 0.0007 " in (tmp_path / "flb" / "S0.05_sk0.7" / "in.flume").read_text()
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "flc"), "--library", str(tmp_path / "lib"),
                       "--navier-slip", "0.01"])
    with pytest.raises(SystemExit, match="--navier-slip 0.01"):
        ns.func(ns)
    ns = p.parse_args(["settling", "--grains", "1", "--out", str(tmp_path / "st"), "--library", str(tmp_path / "lib")])
    assert ns.func(ns) == 0 and len(list((tmp_path / "st").rglob("in.settling"))) == 5
    # --collision / --magic reach fix lbm/fluid; the default writes neither; --magic needs TRT
    assert "collision" not in (tmp_path / "fl" / "S0.05_sk0.7" / "in.flume").read_text()
    ns = p.parse_args(["settling", "--grains", "1", "--study", "sk", "--out", str(tmp_path / "stb"), "--library",
                       str(tmp_path / "lib"), "--collision", "bgk"])
    assert ns.func(ns) == 0
    assert all("collision bgk" in f.read_text() for f in (tmp_path / "stb").rglob("in.settling"))
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "flm"), "--library", str(tmp_path / "lib"),
                       "--magic", "0.01"])
    assert ns.func(ns) == 0 and "magic 0.01" in (tmp_path / "flm" / "S0.05_sk0.7" / "in.flume").read_text()
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "flx"), "--library", str(tmp_path / "lib"),
                       "--collision", "bgk", "--magic", "0.01"])
    with pytest.raises(SystemExit, match="--magic applies to --collision trt only"):
        ns.func(ns)
    with pytest.raises(SystemExit):
        p.parse_args(["flume", "--magic", "0"])
    # an explicit --collision wins over --target-error's map
    ns = p.parse_args(["flume", "--grains", "6", "--out", str(tmp_path / "flt"), "--library", str(tmp_path / "lib"),
                       "--collision", "bgk", "--target-error", "0.05"])
    assert ns.func(ns) == 0 and "collision bgk" in (tmp_path / "flt" / "S0.05_sk0.7" / "in.flume").read_text()


def test_decks_read_templates_from_the_library_folder(tmp_path):
    """Library files are referenced through the deck variable ``lib`` (relative to the deck folder), not
    copied; a library entry whose spheres differ from its file gets a copy in templates/."""
    from lbmdem.analysis.multisphere import Template
    from lbmdem.experiments.pipelines import deck_templates

    library.synthetic_library(3, tmp_path / "shapes" / "lib")
    lib = library.load_library(tmp_path / "shapes" / "lib")
    d = decks.repose_deck(tmp_path / "runs" / "rep", lib, n_grains=6, table_radius=0.01, pour_time=0.1,
                          settle_time=0.05)
    text = d.input.read_text()
    assert "variable lib index ../../shapes/lib" in text
    assert text.count("spheres file ${lib}/syn_") == 3 and not (d.folder / "templates").exists()
    for info, t in zip(d.meta["templates"], deck_templates(d)):
        src = next(e for e in lib if e.name == info["name"]).template
        assert np.array_equal(t.centers, src.centers) and np.array_equal(t.radii, src.radii)
    scaled = [library.LibraryEntry(Template(e.name, e.template.centers * 1.1, e.template.radii * 1.1), e.path, e.S_f)
              for e in lib]
    d2 = decks.repose_deck(tmp_path / "runs" / "rep2", scaled, n_grains=6, table_radius=0.01, pour_time=0.1,
                           settle_time=0.05)
    assert d2.input.read_text().count("spheres file templates/syn_") == 3
    assert len(list((d2.folder / "templates").glob("*.txt"))) == 3


def test_a_copied_run_folder_finds_its_templates_or_says_where_they_are(tmp_path):
    """A run folder copied away from its deck (run with ``-var lib DIR``) breaks the deck's relative template
    paths: the analysis then takes the files from ``library`` by name, and a multi-sphere template found
    nowhere is an error naming the option, never a sphere in its place."""
    import shutil

    from lbmdem.experiments.pipelines import deck_templates

    library.synthetic_library(3, tmp_path / "shapes" / "lib")
    lib = library.load_library(tmp_path / "shapes" / "lib")
    d = decks.repose_deck(tmp_path / "runs" / "rep", lib, n_grains=6, table_radius=0.01, pour_time=0.1,
                          settle_time=0.05)
    moved = tmp_path / "elsewhere" / "deep" / "rep"
    shutil.copytree(d.folder, moved)
    dm = decks.Deck.load(moved)
    with pytest.raises(FileNotFoundError, match="--library"):
        deck_templates(dm)
    for info, t in zip(dm.meta["templates"], deck_templates(dm, tmp_path / "shapes" / "lib")):
        src = next(e for e in lib if e.name == info["name"]).template
        assert t.n == info["n_spheres"] > 1 and np.array_equal(t.radii, src.radii)


def test_shipped_decks_find_their_templates(repo):
    """Every generated deck in inputs/ names template files that exist, through its own ``lib`` variable,
    and inputs/ stays small (no per-deck copies of the library)."""
    import re

    tracked = subprocess.run(["git", "ls-files", "inputs"], cwd=repo, capture_output=True, text=True)
    files = ([repo / f for f in tracked.stdout.split()] if tracked.returncode == 0 and tracked.stdout
             else [p for p in (repo / "inputs").rglob("*") if p.is_file()])  # run output is not tracked
    size = sum(p.stat().st_size for p in files if p.exists())
    assert size < 5e6, f"inputs/ holds {size / 1e6:.1f} MB"
    n_files = 0
    for deck in (repo / "inputs").rglob("in.*"):
        text = deck.read_text()
        variables = dict(re.findall(r"^variable\s+(\w+)\s+(?:index|string)\s+(\S+)", text, re.M))
        for name in re.findall(r"spheres file (\S+)", text):
            while "${" in name:
                name = re.sub(r"\$\{(\w+)\}", lambda m: variables[m.group(1)], name)
            path = deck.parent / name
            assert path.is_file(), f"{deck}: {name}"
            n_files += 1
    assert n_files > 1000


def test_shipped_paper_flume_decks_leave_mach_headroom(repo):
    """The paper flume decks' dt_lbm, as fix lbm/fluid derives it from their ``u_max ... ma`` and DEM time
    step, keeps the flow's measured peaks below the guard's default Mach 0.3: 1.31 m/s at S = 0.05 (the
    1.0-1.2 s spin-up of the S0.05 Sk 0.7 run, where u_max 0.5 ma 0.15 stopped at Mach 0.30), scaled
    with Chezy's sqrt(S) to the other slopes, times 1.3 for the peaks still to come."""
    import math
    import re

    from lbmdem.experiments.scales import flume_u_max, params

    p = params("paper", "flume")
    assert flume_u_max(p, 0.05) == p["u_max"] and flume_u_max(params("quick", "flume"), 0.1) == 1.0
    folders = sorted((repo / "inputs").glob("flume*/paper/S*"))
    assert len(folders) == 16
    cs = 1.0 / math.sqrt(3.0)
    for folder in folders:
        S = float(re.match(r"S([0-9.]+)_", folder.name).group(1))
        for name in ("in.flume", "in.resume"):
            text = (folder / name).read_text()
            u_max, ma = map(float, re.search(r"u_max (\S+) ma (\S+)", text).groups())
            dem_dt = float(re.search(r"^timestep (\S+)", text, re.M).group(1))
            assert u_max == pytest.approx(flume_u_max(p, S)) and ma == p["mach"], folder
            # the node-local mass fix (`yes`) pumped a bed pore node to the guard (docs/coupling.md, "Limitations")
            assert re.search(r"^fix couple .* mass_conserving global", text, re.M), folder
            # the side walls' slip length is the generator's default (docs/experiments.md, "Where the drive goes")
            b = float(re.search(r"boundary y navier (\S+)", text).group(1))
            assert b == pytest.approx(decks.FLUME_NAVIER_SLIP_DX * p["dx"]), folder
            dt = decks.FluidSpec(dx=p["dx"], u_max=u_max, mach=ma).dt_lbm(dem_dt)
            peak = 1.3 * 1.31 * math.sqrt(S / 0.05)
            assert peak * dt / p["dx"] / cs < 0.3, f"{folder}: Mach {peak * dt / p['dx'] / cs:.3f} at {peak:.2f} m/s"


def test_cost_prices_the_flume_with_the_measured_coupled_step(tmp_path, capsys):
    """`experiments cost` reads the newest plain bench_coupled_flume_DATE.txt (not a study of one knob): its last
    BENCH line at Sk 0.7 with the most ranks, on that run's lattice, priced per node update."""
    head = ("CPU: X (avx2), 2 logical CPUs; lattice 240 x 21 x 300 (dx 0.5 mm), 6 DEM steps per LBM step\n"
            "    2 grid x single: fluid alone     6.00 ms/step (252.0 MLUPS), DEM alone 4.39 ms per LBM step\n")
    rec = {"kind": "coupled_flume", "ranks": 2, "grains": 1000, "sk": 0.7, "ms_per_lbm_step": 25.0, "cpu": "X"}
    (tmp_path / "bench_coupled_flume_2026-01-01.txt").write_text(head + "BENCH " + json.dumps(rec) + "\n")
    (tmp_path / "bench_coupled_flume_2026-01-02.txt").write_text(
        head + "BENCH " + json.dumps({**rec, "ms_per_lbm_step": 30.0}) + "\n"
        + "BENCH " + json.dumps({**rec, "ranks": 1, "ms_per_lbm_step": 50.0}) + "\n"
        + "BENCH " + json.dumps({**rec, "sk": 0.0, "ms_per_lbm_step": 40.0}) + "\n")
    (tmp_path / "bench_coupled_flume_skin_2026-02-01.txt").write_text(
        head + "BENCH " + json.dumps({**rec, "ms_per_lbm_step": 1.0}) + "\n")
    b = runner.coupled_bench(tmp_path)
    assert b is not None and (b.ms_per_lbm_step, b.ranks, b.nodes) == (30.0, 2, 240 * 21 * 300)
    assert b.fluid_mlups_per_core == pytest.approx(126.0) and b.core_s_per_node_update == pytest.approx(6e-2 / 1512000)
    ns = build_parser_for_pipeline().parse_args(["cost", "--bench-results", str(tmp_path), "--dem-dt", "7.9e-6"])
    assert ns.func(ns) == 0
    out = capsys.readouterr().out
    # 40 s at 6 x 7.9e-6 s per LBM step = 843 882 LBM steps of 30 ms on 2 ranks
    assert "843,882 LBM steps x 30.0 ms on 2 ranks" in out and f"{843882 * 0.06 / 3600:.1f} core-hours" in out
    assert runner.coupled_bench(tmp_path / "none") is None
