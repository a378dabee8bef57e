"""Glass-sphere repose pile (``lbmdem experiments repose --spheres``): the deck, the sphere count, the CLI's
output folder, and the repose analysis on sphere-pile dumps (no multisphere bodies, no ``mol`` column)."""

from __future__ import annotations

import json
import math
import re
import subprocess

import numpy as np
import pytest

from lbmdem.analysis.dump import make_frame, read_frames, write_dump
from lbmdem.analysis.repose import synthetic_cone
from lbmdem.experiments import cli, decks, library, pipelines
from lbmdem.experiments.cli import build_parser_for_pipeline
from lbmdem.experiments.scales import SCALES, params


@pytest.fixture(scope="module")
def lib():
    return library.synthetic_library(6, seed=5)


def _sphere_deck(folder, n=37, **kw):
    p = params("quick", "repose")
    kw = {"table_radius": p["table_radius"], "pour_time": p["pour_time"], "settle_time": p["settle_time"],
          "n_stages": p["n_stages"], **kw}
    return decks.repose_deck(folder, [], n_grains=n, sphere_diameter=p["sphere_diameter"], rho_s=p["sphere_rho"], **kw)


def test_repose_scales_carry_the_flume_glass_spheres():
    for scale, entries in SCALES.items():
        r = entries["repose"]
        assert r["sphere_diameter"] == 4.0e-3 and r["sphere_rho"] == 2500.0, scale
        if "flume" in entries:  # one source: the glass-sphere flume's values
            assert (r["sphere_diameter"], r["sphere_rho"]) == (entries["flume"]["sphere_diameter"],
                                                               entries["flume"]["sphere_rho"])


def test_sphere_deck_contents(tmp_path):
    d = _sphere_deck(tmp_path / "sph", n=37)
    text = d.input.read_text()
    for kw in ("hooke/stiffness", "kn peratomtypepair 2 2000 2000 2000 2000", "kt peratomtypepair 2 571.4",
               "gamman_abs peratomtypepair 2 0.03", "gammat_abs peratomtypepair 2 0.03",
               "coefficientFriction peratomtypepair 2 0.8 0.8 0.8 0.8", "particletemplate/sphere",
               "density constant 2500", "radius constant 0.002", "fix integr grains nve/sphere",
               "group grains type 1", "create_atoms 2 region table", "set type 2 diameter 0.0032",
               "region table cylinder z 0 0 0.018", "write_dump all custom post/final.dump id type x y z radius",
               "post/atoms.*.dump id type x y z"):
        assert kw in text, kw
    assert "multisphere" not in text.replace("no fix multisphere", "")  # no fix/compute multisphere, no templates
    assert " mol " not in text  # plain sphere atoms have no molecule id
    assert sum(int(v) for v in re.findall(r"insert/rate/region .* nparticles (\d+)", text)) == 37
    assert all("grains insert/rate/region" in ln for ln in text.splitlines() if "insert/rate/region" in ln)
    assert not (tmp_path / "sph" / "templates").exists()
    d2 = decks.Deck.load(tmp_path / "sph")
    assert "bodies" not in d2.dumps and d2.dumps["atoms"] == "post/atoms.*.dump" and d2.dumps["final"]
    m = d2.meta
    assert m["spheres"] is True and m["n_grains"] == 37 and m["rho_s"] == 2500.0 and m["d_mean"] == 4.0e-3
    assert m["solid_volume"] == pytest.approx(37 * math.pi / 6 * 4e-3**3)
    # time step from the sphere's contact time (kn = 2000 N/m)
    assert d2.dt == pytest.approx(decks.contact_time(2500 * math.pi / 6 * 4e-3**3, 2000.0) / 25, rel=0.05)


def test_sphere_count_matches_the_grain_pile_volume(lib):
    g = decks.grain_pile(lib, 17, max_uses=3, seed=1)
    picks = library.choose(lib, 17, 3, 1)
    assert g["solid_volume"] == pytest.approx(sum(lib[i].template.volume * n for i, n in picks))
    n = decks.spheres_for_volume(g["solid_volume"], 4e-3)
    v1 = math.pi / 6 * 4e-3**3
    assert abs(n * v1 - g["solid_volume"]) <= 0.5 * v1


def test_cli_spheres_count_folder_and_no_overwrite(tmp_path, monkeypatch, lib):
    p = build_parser_for_pipeline()
    libdir = tmp_path / "lib"
    library.synthetic_library(6, libdir, seed=5)
    # default folder inputs/repose/<scale>_spheres, beside (not over) the grain deck's inputs/repose/<scale>
    monkeypatch.setattr(cli, "REPO", tmp_path)
    ns = p.parse_args(["repose", "--spheres", "--library", str(libdir)])
    assert ns.func(ns) == 0
    d = decks.Deck.load(tmp_path / "inputs" / "repose" / "quick_spheres")
    q = params("quick", "repose")
    full = library.load_library(libdir)
    g = decks.grain_pile(library.filter_sizes(full), q["n_grains"], cli._max_uses(library.filter_sizes(full),
                                                                                      q["n_grains"], q["max_uses"]), 1)
    assert d.meta["n_grains"] == decks.spheres_for_volume(g["solid_volume"], 4e-3)
    assert d.meta["table_sphere_r"] == decks.table_roughness(g["d_mean"])
    assert not (tmp_path / "inputs" / "repose" / "quick").exists()
    # --grains sets the sphere count directly; a grain deck's folder is not written over with spheres
    ns = p.parse_args(["repose", "--grains", "5", "--out", str(tmp_path / "g"), "--library", str(libdir)])
    assert ns.func(ns) == 0
    before = (tmp_path / "g" / "in.repose").read_text()
    ns = p.parse_args(["repose", "--spheres", "--grains", "9", "--out", str(tmp_path / "g")])
    assert ns.func(ns) == 2 and (tmp_path / "g" / "in.repose").read_text() == before
    ns = p.parse_args(["repose", "--spheres", "--grains", "9", "--out", str(tmp_path / "s")])
    assert ns.func(ns) == 0 and decks.Deck.load(tmp_path / "s").meta["n_grains"] == 9


def _sphere_pile_frame(step, angle, table_r, seed=0):
    """A synthetic glass-sphere pile (4 mm spheres, a cone of the given angle) on the deck's table spheres."""
    x, y, z, r = synthetic_cone(angle, radius=0.05, n=6000, sphere_r=2e-3, noise=0.2e-3, apex_round=0.1, toe=4,
                                seed=seed)
    z = z + table_r  # the table's top (roughness spheres centred on z = 0)
    g = np.arange(-0.018, 0.0181, 2 * table_r)
    tx, ty = (a.ravel() for a in np.meshgrid(g, g))
    n_t = tx.size
    cols = {"id": np.arange(1, n_t + x.size + 1), "type": np.r_[np.full(n_t, 2), np.ones(x.size)],
            "x": np.r_[tx, x], "y": np.r_[ty, y], "z": np.r_[np.zeros(n_t), z],
            "radius": np.r_[np.full(n_t, table_r), r]}
    return make_frame(step, cols, box=[[-0.06, 0.06], [-0.06, 0.06], [-0.01, 0.05]])


def test_repose_analysis_on_a_synthetic_sphere_pile(tmp_path):
    d = _sphere_deck(tmp_path / "sph", n=6000, table_radius=0.05)
    table_r = float(d.meta["table_sphere_r"])
    write_dump(d.folder / "post" / "final.dump", [_sphere_pile_frame(d.steps, 24.0, table_r, seed=2)])
    assert not read_frames(d.folder / "post" / "final.dump")[0].has("mol")
    res = pipelines.analyse_repose(d.folder)
    assert res["angle_deg"] == pytest.approx(24.0, abs=1.5) and 0 < res["stderr_deg"] < 2.0
    assert res["spheres"] is True and res["n_bodies_on_table"] == 6000 + 6000 // 20
    assert res["mu_s"] == pytest.approx(math.tan(math.radians(res["angle_deg"])))
    saved = json.loads((d.folder / "analysis" / "results.json").read_text())
    assert saved["angle_deg"] == pytest.approx(res["angle_deg"])
    # a run stopped before write_dump: the last periodic atom dump is used
    (d.folder / "post" / "final.dump").unlink()
    write_dump(d.folder / "post" / "atoms.1000.dump", [_sphere_pile_frame(1000, 40.0, table_r, seed=3)])
    write_dump(d.folder / "post" / "atoms.2000.dump", [_sphere_pile_frame(2000, 30.0, table_r, seed=4)])
    assert pipelines.analyse_repose(d.folder)["angle_deg"] == pytest.approx(30.0, abs=1.5)
    # every sphere rolled off the table: a clear error, not a crash in the fit
    fr = _sphere_pile_frame(3000, 30.0, table_r)
    keep = fr["type"] == 2
    write_dump(d.folder / "post" / "final.dump", [make_frame(3000, {c: fr[c][keep] for c in fr.columns},
                                                             box=fr.box)])
    with pytest.raises(ValueError, match="no poured spheres"):
        pipelines.analyse_repose(d.folder)


@pytest.mark.liggghts
def test_tiny_sphere_pour_on_stock_liggghts(tmp_path, liggghts_stock):
    d = _sphere_deck(tmp_path / "sph", n=12, table_radius=0.012, pour_time=0.12, settle_time=0.05, n_stages=2,
                     dump_every_s=0.02)
    r = subprocess.run([str(liggghts_stock), "-in", d.input.name], cwd=d.folder, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout[-2000:]
    assert "atoms in group grains" in r.stdout and "ERROR" not in r.stdout
    fin = read_frames(d.folder / "post" / "final.dump")[-1]
    assert not fin.has("mol") and not list((d.folder / "post").glob("bodies.*"))
    tab = fin["type"] == 2
    assert np.all(fin["z"][tab] == 0.0)  # the table is frozen (nve/sphere acts on group grains only)
    assert np.allclose(fin["radius"][~tab], 2e-3)
    atoms = read_frames(str(d.folder / d.dumps["atoms"]))
    assert len(atoms) > 3 and max(int((f["type"] == 1).sum()) for f in atoms) > 0
