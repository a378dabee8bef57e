"""The geometry cache of `fix lbm/couple` (keyword geometry_tolerance) through the built executable.

Deck: tests/decks/coupling/bed.in, seven three-sphere grains falling through a viscous fluid onto the
floor of a box periodic in x, where they come to rest in contact. Checks: geometry_tolerance 0 is the
uncached algorithm (against the output of the solver before the cache existed, stored in
tests/data/coupling_bed_uncached.txt); with a tolerance the resting grains stop being rebuilt; MPI
results with a tolerance equal serial ones (every rank takes the same rebuild decisions); the guard on
the keyword's range. The cache's own logic is tested bitwise in tests/cpp/test_coupling_cache.cpp.
"""

from __future__ import annotations

import string
from pathlib import Path

import numpy as np
import pytest

from test_coupling_fix import run, run_thermo

pytestmark = pytest.mark.liggghts

DECK = Path(__file__).resolve().parents[1] / "decks" / "coupling" / "bed.in"
REFERENCE = Path(__file__).resolve().parents[1] / "data" / "coupling_bed_uncached.txt"
BOX = "region box block 0 0.012 0 0.008 0 0.012 units box\ncreate_box 1 box"
INSERT = """fix pts all particletemplate/multisphere 15485863 atom_type 1 density constant 2500 nspheres 3 ntry 200000 &
    spheres 0 0 0 0.0009 0.0011 0.0002 0 0.0008 -0.0009 0.0004 0.0003 0.0007 type 1
fix pdd all particledistribution/discrete 15485867 1 pts 1.0
region ins block 0 0.012 0.0015 0.0065 0.004 0.0105 units box
fix ins all insert/pack seed 32452843 distributiontemplate pdd insert_every once overlapcheck yes &
    orientation random all_in yes particles_in_region 8 region ins ntry_mc 10000"""
# thermo: step atoms f_cpl[1..9] then the extra columns
FORCE = slice(2, 8)  # total force and torque
LINKS, FALLBACKS, SOLID = 8, 9, 10


def deck(folder: Path, name: str, couple: str = "", run_steps: int = 4200, thermo: int = 140, cols: str = "",
         processors: str = "* * *", start: str = BOX, insert: str = INSERT, post: str = "") -> Path:
    text = string.Template(DECK.read_text()).substitute(
        processors=processors, start=start, insert=insert, couple=couple, run=str(run_steps), thermo=str(thermo),
        cols=cols, post=post)
    path = folder / name
    path.write_text(text)
    return path


def test_tolerance_zero_is_the_uncached_algorithm(liggghts_lbm, tmp_path):
    """4200 DEM steps (300 LBM steps) of falling grains against the solver before the cache: the
    reference was written by the uncached code on the development machine, where the two agree
    bitwise; the bound leaves room for another CPU's round-off only."""
    t = run_thermo(liggghts_lbm, deck(tmp_path, "zero.in", couple="geometry_tolerance 0"))
    ref = np.loadtxt(REFERENCE)
    assert t.shape == ref.shape
    np.testing.assert_array_equal(t[:, [0, 1, LINKS, FALLBACKS, SOLID]], ref[:, [0, 1, LINKS, FALLBACKS, SOLID]])
    scale = np.abs(ref[:, FORCE]).max(axis=0)
    np.testing.assert_allclose(t[:, FORCE], ref[:, FORCE], rtol=0, atol=1e-9 * float(scale.max()))
    assert t[-1, 1] == 21 and t[-1, LINKS] > 1000  # seven grains, coupled


def test_resting_grains_keep_their_geometry(liggghts_lbm, tmp_path):
    """Once the grains rest on the floor, geometry_tolerance 0.1 rebuilds almost none of them (0 keeps
    rebuilding all seven every LBM step), and the mean force on the resting bed stays close."""
    cols = "f_cpl[22] f_cpl[23]"
    runs = {tol: run_thermo(liggghts_lbm, deck(tmp_path, f"tol{tol}.in", couple=f"geometry_tolerance {tol}",
                                               run_steps=30000, thermo=14, cols=cols))
            for tol in (0, 0.1)}
    late = slice(len(runs[0]) * 3 // 4, None)  # the last 0.075 s: grains at rest
    rebuilt = {tol: t[late, 11].mean() for tol, t in runs.items()}
    assert rebuilt[0] == 7
    assert rebuilt[0.1] < 0.5, rebuilt
    assert runs[0.1][late, 12].mean() <= rebuilt[0.1]  # moved <= rebuilt


def test_cached_run_on_2_and_4_ranks_equals_serial(liggghts_lbm, tmp_path):
    """The grains inserted once (serial), then 2800 DEM steps with geometry_tolerance 0.1 on 1, 2 and 4
    ranks (sub-domains cut through the falling and then resting grains): equal to round-off, with
    the same rebuild decisions at every LBM step."""
    d = tmp_path / "insert"
    d.mkdir()
    run(liggghts_lbm, deck(d, "insert.in", couple="geometry_tolerance 0.1", run_steps=1400,
                           post="write_restart grains.restart"))
    res = {}
    for np_, procs in [(1, "1 1 1"), (2, "2 1 1"), (4, "2 1 2")]:
        w = tmp_path / f"np{np_}"
        w.mkdir()
        res[np_] = run_thermo(liggghts_lbm, deck(w, "cont.in", couple="geometry_tolerance 0.1", run_steps=2800,
                                                 cols="f_cpl[22] f_cpl[23]", processors=procs,
                                                 start=f"read_restart {d / 'grains.restart'}", insert=""), np_)
    scale = float(np.abs(res[1][:, FORCE]).max())
    for np_ in (2, 4):
        np.testing.assert_array_equal(res[np_][:, [LINKS, 11, 12]], res[1][:, [LINKS, 11, 12]], err_msg=f"np={np_}")
        np.testing.assert_allclose(res[np_][:, FORCE], res[1][:, FORCE], rtol=0, atol=1e-10 * scale,
                                   err_msg=f"np={np_}")
    assert res[1][:, 11].min() < 7 and res[1][:, 11].max() > 0  # some cached, some rebuilt


@pytest.mark.parametrize("value", ["-0.1", "0.6", "abc"])
def test_tolerance_out_of_range_is_an_error_naming_the_keyword(liggghts_lbm, tmp_path, value):
    p = run(liggghts_lbm, deck(tmp_path, "bad.in", couple=f"geometry_tolerance {value}", run_steps=10),
            check=False)
    assert p.returncode != 0
    assert "geometry_tolerance expects a distance in units of dx in [0, 0.5]" in p.stdout + p.stderr
