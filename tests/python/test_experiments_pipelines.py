"""Pipelines from deck folders + dumps to the paper's numbers: synthetic dumps with known answers, and a
tiny real repose run on stock LIGGGHTS."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from lbmdem.analysis.dump import make_frame, write_dump
from lbmdem.analysis.multisphere import matrix_to_quat, random_rotations
from lbmdem.analysis.settling import exponential_approach
from lbmdem.experiments import decks, library, pipelines

BODY_COLS = ["c_cid", "c_ctype", "c_cx[1]", "c_cx[2]", "c_cx[3]", "c_cv[1]", "c_cv[2]", "c_cv[3]",
             "c_cq[1]", "c_cq[2]", "c_cq[3]", "c_cq[4]", "c_cw[1]", "c_cw[2]", "c_cw[3]", "c_cf[1]", "c_cf[2]", "c_cf[3]"]


def _body_frame(step, ids, types, x, v, q, box):
    n = len(ids)
    cols = {"c_cid": ids, "c_ctype": types, "c_cx[1]": x[:, 0], "c_cx[2]": x[:, 1], "c_cx[3]": x[:, 2],
            "c_cv[1]": v[:, 0], "c_cv[2]": v[:, 1], "c_cv[3]": v[:, 2], "c_cq[1]": q[:, 0], "c_cq[2]": q[:, 1],
            "c_cq[3]": q[:, 2], "c_cq[4]": q[:, 3]}
    for c in BODY_COLS[12:]:
        cols[c] = np.zeros(n)
    return make_frame(step, cols, box=box, kind="ENTRIES")


@pytest.fixture(scope="module")
def lib():
    return library.synthetic_library(3, seed=11)


def test_settling_pipeline_recovers_terminal_velocity_and_calibrates(tmp_path, lib):
    folders = []
    w_of = {0.0: 0.25, 0.35: 0.265, 0.7: 0.29}
    for sk, w0 in w_of.items():
        for k, e in enumerate(lib):
            d = decks.settling_deck(tmp_path / f"sk{sk}" / e.name, e, decks.FluidSpec(dx=1e-3, shrink=sk),
                                    box=(0.03, 0.03, 0.09), release_height=0.075, sim_time=0.3, dt=1e-5)
            w = w0 + 0.01 * (k - 1)
            frames = []
            for step in range(1, 30001, 100):
                t = (step - 1) * d.dt
                z = float(exponential_approach(np.array([t]), w, 0.02, 0.075)[0])
                frames.append(_body_frame(step, np.array([1]), np.array([1]), np.array([[0, 0, max(z, 0.002)]]),
                                          np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), [[-0.015, 0.015]] * 2 + [[0, 0.09]]))
            write_dump(d.folder / "post" / "bodies.1.dump", frames)
            folders.append(d.folder)
    res = pipelines.analyse_settling(folders, tmp_path / "ana", target=0.28)
    rows = {r["Sk"]: r for r in res["table"]}
    for sk, w0 in w_of.items():
        assert rows[sk]["w_s_mean"] == pytest.approx(w0, rel=0.01)
    assert rows[0.7]["C_star"] == pytest.approx(rows[0.7]["C_D_settle"] * np.mean([e.S_f for e in lib]) / rows[0.7]["C_o"])
    assert 0.35 < res["calibration"]["Sk"] < 0.7
    assert any(p.endswith("settling_vs_sk.png") for p in res["figures"])
    # each run carries Dietrich's natural-grain velocity for its d_o and S_f; 'dietrich' as the target
    # is their mean over the distinct grains
    from lbmdem.analysis.settling import dietrich_natural_velocity

    runs = [r for r in res["runs"] if "error" not in r]
    grains = {r["grain"]: (r["d_o"], r["S_f"]) for r in runs}
    assert len(grains) == len(lib)
    wd = np.mean([dietrich_natural_velocity(d, sf) for d, sf in grains.values()])
    assert all(r["w_dietrich"] == pytest.approx(dietrich_natural_velocity(r["d_o"], r["S_f"])) for r in runs)
    assert pipelines.resolve_target("dietrich", runs) == pytest.approx(wd) and pipelines.resolve_target(0.3, runs) == 0.3
    assert rows[0.0]["w_dietrich_mean"] == pytest.approx(wd)


def test_flume_pipeline_flux_bed_and_orientation(tmp_path, lib):
    fl = decks.FluidSpec(dx=1e-3, shrink=0.7)
    n = 6
    d = decks.flume_deck(tmp_path / "fl", lib, fl, 0.05, n_grains=n, L=0.04, W=0.011, H=0.06, sim_time=4.0, dt=1e-4,
                         dump_body_every_s=0.01, dump_atom_every_s=1.0)
    tpl = pipelines.deck_templates(d)
    types = np.array([t["type"] for t in d.meta["templates"] for _ in range(t["count"])])
    ids = np.arange(1, n + 1)
    rng = np.random.default_rng(0)
    M = random_rotations(n, seed=5)  # body principal frame -> template frame offset (unknown to the analysis)
    box = [[0, 0.04], [0, 0.011], [0, 0.06]]
    spin = 2 * np.pi * 5.0  # grains 4, 5 spin at 5 turns/s about y while in the dilute layer
    frames, atoms = [], []
    for step in range(1, 40001, 100):
        t = (step - 1) * d.dt
        x = np.zeros((n, 3))
        x[:, 1] = 0.0055
        x[:, 0] = 0.005 + 0.005 * np.arange(n)
        x[:, 2] = [0.005, 0.01, 0.015, 0.02, 0.03, 0.03]  # bed (0..2 stationary, 3 is the bed surface), 4, 5 moving
        v = np.zeros((n, 3))
        v[4:, 0] = 0.2
        x[4:, 0] = np.mod(x[4:, 0] + 0.2 * t, 0.04)
        Rt = np.stack([np.eye(3)] * n)
        a = spin * t
        Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        Rt[4:] = Ry
        Rq = np.einsum("mij,mkj->mik", Rt, M)  # R_true = Rq M  ->  Rq = R_true M^T
        frames.append(_body_frame(step, ids, types, x, v, matrix_to_quat(Rq), box))
        if (step - 1) % 10000 == 0:
            cols = {"id": [], "type": [], "mol": [], "x": [], "y": [], "z": [], "vx": [], "vy": [], "vz": [], "radius": []}
            aid = 1
            for b in range(n):
                tp = tpl[types[b] - 1]
                pos = x[b] + (tp.centers - tp.reference) @ Rt[b].T
                for k in range(tp.n):
                    for c, val in zip(("id", "type", "mol", "x", "y", "z", "vx", "vy", "vz", "radius"),
                                      (aid, 1, b + 1, *pos[k], *v[b], tp.radii[k])):
                        cols[c].append(val)
                    aid += 1
            atoms.append(make_frame(step, cols, box=box))
    write_dump(d.folder / "post" / "bodies.1.dump", frames)
    for fr in atoms:
        write_dump(d.folder / "post" / f"atoms.{fr.timestep}.dump", [fr])
    # the fluid's profile with the wall faces' force: 60 layers of 40 x 11 fluid nodes; above the bed
    # surface (z = 0.02: layers 20..59) the walls take 0.7 of the drive, so the bed takes 0.3 of it
    S, dxf = 0.05, 1e-3
    per_layer = 1000.0 * 9.81 * S / np.sqrt(1 + S * S) * dxf ** 3 * 440
    lines = ["# fix lbm lbm/fluid plane-averaged profile along z: index position[m] ux uy uz [m/s] rho[kg/m^3] "
             "fluid_nodes wall_fx wall_fy wall_fz [N]"]
    for step in (5001, 20001, 39001):  # one before the window (t = 0.5 s): not counted
        lines.append(f"# lbm_step {step} timestep {step}")
        for k in range(60):
            fx = (0.7 if step > 10000 else 5.0) * per_layer if k >= 20 else 0.1 * per_layer
            lines.append(f"{k} {(k + 0.5) * dxf} 0.1 0 0 1000 440 {fx} 0 {-1e-3}")
    (d.folder / "post" / "profile.txt").write_text("\n".join(lines) + "\n")
    res = pipelines.analyse_flume(d.folder, t_average_from=1.0)
    sb = res["stress_budget"]
    assert sb["n_profiles"] == 2
    assert sb["tau_b"] == pytest.approx(0.3 * 40 * per_layer / (0.04 * 0.011), rel=1e-9)
    assert sb["bed_fraction"] == pytest.approx(0.3, rel=1e-9)
    vol = np.array([tpl[k - 1].volume for k in types])
    assert res["q_s"] == pytest.approx(vol[4:].sum() * 0.2 / (0.04 * 0.011), rel=1e-6)
    assert res["z_bed"] == pytest.approx(0.02)
    assert res["H"] == pytest.approx(0.04)
    o = res["orientation"]
    assert o["counts"]["dilute"] == 2 * 300 and o["counts"]["bed"] == 3 * 300  # grain 3 at z = 0 is 'dense'
    assert o["ascending_descending"]["n_ascending"] == 0
    # rotation about y: e_i . y constant; no flights (the grains never land) -> NaN
    assert np.isnan(o["flight_time_s"])
    mp = np.array(o["mean_projection"]["bed"])
    axes_bed = np.abs(np.stack([tpl[k - 1].axes for k in types[:3]]))
    assert mp == pytest.approx(axes_bed.mean(0), abs=0.06)  # PDF bin centres: coarse check
    assert (tmp_path / "fl" / "analysis" / "orientation_pdfs.png").exists()
    assert (tmp_path / "fl" / "analysis" / "timelapse.pdf").exists()
    # the CLI writes one run's analysis to --out itself, several runs' to --out/<run folder name>
    from lbmdem.experiments.cli import build_parser_for_pipeline

    ns = build_parser_for_pipeline().parse_args(["analyse", "flume", str(d.folder), "--out", str(tmp_path / "ana"),
                                    "--t-from", "1.0"])
    assert ns.func(ns) == 0
    again = json.loads((tmp_path / "ana" / "results.json").read_text())
    assert again["q_s"] == pytest.approx(res["q_s"]) and again["z_bed"] == pytest.approx(res["z_bed"])
    from lbmdem.experiments.cli import _run_analysis_folder

    assert _run_analysis_folder(None, "runs/S0.1", 2) is None
    assert _run_analysis_folder("o", "runs/S0.1", 2) == Path("o") / "S0.1"


def test_body_series_keeps_the_runs_bodies(tmp_path, lib):
    """Bodies present in at least half the frames are the run's: a body inserted
    late (insert/pack topping up the region) is left out, frames still lacking
    one of the run's bodies are skipped."""
    d = decks.flume_deck(tmp_path / "fl", lib, decks.FluidSpec(dx=1e-3, shrink=0.7), 0.05, n_grains=3, L=0.04,
                         W=0.011, H=0.06, sim_time=1.0, dt=1e-4, dump_body_every_s=0.01)
    box = [[0, 0.04], [0, 0.011], [0, 0.06]]
    frames = []
    for k, step in enumerate(range(1, 10001, 100)):  # 100 frames
        ids = [1, 2, 3] if k >= 10 else [1, 2]  # body 3 inserted at frame 10
        if k >= 70:
            ids = ids + [4]  # a late newcomer
        ids_a = np.array(ids)
        x = np.column_stack([0.005 * ids_a, np.full(ids_a.size, 0.005), np.full(ids_a.size, 0.01)])
        frames.append(_body_frame(step, ids_a, np.ones(ids_a.size, int), x, np.zeros((ids_a.size, 3)),
                                  np.tile([1.0, 0, 0, 0], (ids_a.size, 1)), box))
    write_dump(d.folder / "post" / "bodies.1.dump", frames)
    s = pipelines.body_series(d)
    assert list(s["ids"]) == [1, 2, 3]
    assert s["x"].shape == (90, 3, 3) and s["t"][0] == pytest.approx(1001 * d.dt)
    assert s["x"][-1, :, 0] == pytest.approx([0.005, 0.01, 0.015])


@pytest.mark.liggghts
def test_tiny_repose_run_on_stock_liggghts(tmp_path, lib, liggghts_stock):
    d = decks.repose_deck(tmp_path / "rep", lib, n_grains=6, table_radius=0.008, pour_time=0.1, settle_time=0.05,
                          n_stages=2, dump_every_s=0.02)
    r = subprocess.run([str(liggghts_stock), "-in", d.input.name], cwd=d.folder, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout[-2000:]
    # body reconstruction from the sphere dump agrees with LIGGGHTS' own body data
    s = pipelines.body_series(d)
    assert s["x"].shape[1] >= 1
    M = pipelines.body_frame_offsets(d, s, pipelines.deck_templates(d))
    assert np.allclose(np.einsum("mji,mjk->mik", M, M), np.eye(3), atol=1e-4)  # dumps carry 6 digits
    assert (d.folder / "post" / "final.dump").exists()


def test_fluid_density_history_weights_layers_by_fluid_nodes(tmp_path):
    lines = ["# fix lbm lbm/fluid plane-averaged profile along z: index position[m] ux uy uz [m/s] rho[kg/m^3] fluid_nodes"]
    for step, (r0, r1) in ((10, (1000.0, 1000.0)), (20, (990.0, 1020.0)), (30, (float("nan"), 980.0))):
        lines.append(f"# lbm_step {step} timestep {step * 5}")
        # layer 2 is all solid (0 fluid nodes): its density is not counted
        lines += [f"0 0.00025 0.1 0 0 {r0} 30", f"1 0.00075 0.1 0 0 {r1} 10", "2 0.00125 0 0 0 5000 0"]
    (tmp_path / "p.txt").write_text("\n".join(lines) + "\n")
    steps, rho = pipelines.fluid_density_history(tmp_path / "p.txt")
    assert steps.tolist() == [50, 100, 150]
    assert rho == pytest.approx([1000.0, (990.0 * 30 + 1020.0 * 10) / 40, 980.0])  # NaN layer skipped
    assert pipelines.fluid_density_history(tmp_path / "none.txt") is None


def test_read_profile_and_lbm_speed(tmp_path):
    from lbmdem.experiments.runner import measure_lbm_speed

    lines = ["# fix lbm lbm/fluid plane-averaged profile along z: index position[m] ux uy uz [m/s] rho[kg/m^3] fluid_nodes"]
    for step, u in ((100, 1.0), (200, 2.0), (300, 4.0)):
        lines.append(f"# lbm_step {step // 10} timestep {step}")
        lines += [f"0 0.00025 {u} 0 0 1000 0", f"1 0.00075 {u} 0 0 1000 12", f"2 0.00125 {2 * u} 0 0 1000 12"]
    (tmp_path / "p.txt").write_text("\n".join(lines) + "\n")
    z, u = pipelines.read_profile(tmp_path / "p.txt", tmin_step=200)
    assert z.tolist() == [0.00075, 0.00125] and u.tolist() == [3.0, 6.0]
    assert pipelines.read_profile(tmp_path / "missing.txt") is None
    (tmp_path / "log").write_text("fix lbm/fluid: D3Q19 TRT lattice 10 x 10 x 10 nodes, dx = 0.001 m\n"
                                  "  dt_lbm = 0.0001 s = 5 DEM step(s)\n"
                                  "Loop time of 2.0 on 1 procs for 1000 steps with 20 atoms\n")
    sp = measure_lbm_speed(tmp_path / "log")
    assert sp["lbm_steps"] == 200 and sp["mlups_per_core"] == pytest.approx(1000 * 200 / 2.0 / 1e6)


def test_profile_of_a_resumed_run_joins_its_files(tmp_path):
    """An interrupted run printed blocks at 100, 200, 300 before it was killed; resumed from its restart
    at step 200, it writes profile.200.txt (300, 400): the blocks are 100, 200 of the first file and
    300, 400 of the resumed one (the first file's 300 came after the restart and is superseded)."""
    def write(name, blocks):
        lines = ["# profile"]
        for step, u in blocks:
            lines += [f"# lbm_step {step // 10} timestep {step}", f"0 0.00025 {u} 0 0 1000 12"]
        (tmp_path / name).write_text("\n".join(lines) + "\n")

    write("profile.txt", [(100, 1.0), (200, 2.0), (300, 99.0)])
    write("profile.200.txt", [(300, 3.0), (400, 4.0)])
    blocks = pipelines.read_profile_blocks(tmp_path / "profile.txt")
    assert [b[0] for b in blocks] == [100, 200, 300, 400]
    assert [float(b[1][0, 2]) for b in blocks] == [1.0, 2.0, 3.0, 4.0]
    write("profile.350.txt", [(400, 5.0)])  # a second resume, from step 350
    assert [float(b[1][0, 2]) for b in pipelines.read_profile_blocks(tmp_path / "profile.txt")] == [1, 2, 3, 5]


@pytest.mark.liggghts
def test_batched_templates_with_exact_masses_map_bodies_to_their_templates(tmp_path, repo, liggghts_stock,
                                                                            monkeypatch):
    """Templates defined in batches (types 1..K again in every batch, so that LIGGGHTS' template init stays
    small) with the library's exact mass and inertia: the repose deck pours one batch per stage; every body's
    dumped mass is its template's rho_s V (no Monte Carlo), which deck_types uses to find its template."""
    lib = library.load_library(repo / "multisphere_templates", limit=7)
    assert all(e.inertia is not None for e in lib)  # the shipped library carries its inertia
    monkeypatch.setattr(decks, "TEMPLATE_BATCH", 3)
    d = decks.repose_deck(tmp_path / "rep", lib, n_grains=7, max_uses=1, table_radius=0.008, pour_time=0.1,
                          settle_time=0.02, dump_every_s=0.02)
    text = d.input.read_text()
    assert text.count("mass ") >= 7 and "inertia_tensor" in text and "use_density" in text
    assert text.count("unfix pdd") == 3 and text.count("type 1 mass") == 3  # types restart at 1 per batch
    assert [t["batch"] for t in d.meta["templates"]] == [1, 1, 1, 2, 2, 2, 3]
    r = subprocess.run([str(liggghts_stock), "-in", d.input.name], cwd=d.folder, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout[-2000:]
    assert r.stdout.count("inserted 1 particle templates") + 2 * r.stdout.count("inserted 2 particle templates") \
        + 3 * r.stdout.count("inserted 3 particle templates") == 7  # all seven went in
    s = pipelines.body_series(d)
    n = s["x"].shape[1]
    assert n >= 5  # a grain or two may roll off the small table (and leave the box)
    fr = [f for f in pipelines.iter_frames(str(d.folder / d.dumps["bodies"])) if f.n == n][-1].sorted_by("c_cid")
    info = d.meta["templates"]
    for ct, m, t in zip(fr["c_ctype"], fr["c_cm"], s["type"]):
        tpl = info[int(t) - 1]
        assert tpl["batch_type"] == int(ct)
        assert float(m) == pytest.approx(float(tpl["mass"]), rel=5e-6)  # the exact mass (6 digits in the dump)
