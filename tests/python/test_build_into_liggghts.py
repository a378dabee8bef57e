"""The styles compiled into a LIGGGHTS 3.8.0 source tree (tools/build_into_liggghts.sh) behave as in the
project driver: the same thermo output, to round-off, on the demo deck and on a sphere and a multisphere
body settling in fluid (1 and 2 ranks); a stock tutorial deck gives the stock binary's thermo output.

Slow: the first run fetches the LIGGGHTS source and builds it (about 6 min on 2 cores); later runs
rebuild only what changed. The built tree stays in build/liggghts-src and build/liggghts-tree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import BUILD_DIR, REPO
from test_coupling_fix import run, thermo, write_deck

pytestmark = [pytest.mark.slow, pytest.mark.liggghts]

TREE_BUILD = BUILD_DIR / "liggghts-tree"
TUTORIALS = BUILD_DIR / "liggghts-src" / "LIGGGHTS-PUBLIC-3.8.0" / "examples" / "LIGGGHTS" / "Tutorials_public"


@pytest.fixture(scope="module")
def tree_liggghts() -> Path:
    proc = subprocess.run(["bash", str(REPO / "tools" / "build_into_liggghts.sh")], capture_output=True, text=True,
                          errors="replace", timeout=3 * 3600, env={**os.environ,
                                                                   "LBM_TREE_BUILD_DIR": str(TREE_BUILD)})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    exe = TREE_BUILD / "liggghts"
    assert exe.is_file()
    return exe


def assert_same_thermo(a: str, b: str, min_rows: int) -> None:
    ta, tb = thermo(a), thermo(b)
    assert ta.shape == tb.shape and ta.shape[0] >= min_rows, (ta.shape, tb.shape)
    np.testing.assert_allclose(ta, tb, rtol=1e-10, atol=1e-14)


def test_styles_are_registered_through_fixstyle(tree_liggghts):
    style_fix = (BUILD_DIR / "liggghts-src" / "LIGGGHTS-PUBLIC-3.8.0" / "src" / "style_fix.h").read_text()
    assert '#include "fix_lbm_fluid.h"' in style_fix and '#include "fix_lbm_couple.h"' in style_fix
    out = subprocess.run([str(tree_liggghts), "-h"], capture_output=True, text=True, errors="replace", timeout=60)
    assert "lbm/fluid" in out.stdout and "lbm/couple" in out.stdout


def test_demo_deck(tree_liggghts, liggghts_lbm, tmp_path):
    logs = []
    for exe in (liggghts_lbm, tree_liggghts):
        folder = tmp_path / exe.parent.name
        folder.mkdir()
        proc = subprocess.run([str(exe), "-in", str(REPO / "inputs" / "demo" / "in.demo"), "-var", "repo", str(REPO),
                               "-log", "log.liggghts"], cwd=folder, capture_output=True, text=True, errors="replace",
                              timeout=1800)
        assert proc.returncode == 0, proc.stdout[-3000:]
        logs.append(proc.stdout)
    assert_same_thermo(*logs, min_rows=10)


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("multisphere", [False, True], ids=["sphere", "multisphere"])
def test_settling_body(tree_liggghts, liggghts_lbm, tmp_path, ranks, multisphere):
    deck = write_deck(tmp_path, "in.settle", multisphere=multisphere, couple="shrink 0 buoyancy yes", run=1500,
                      thermo=100)
    ours = run(liggghts_lbm, deck, ranks).stdout
    tree = run(tree_liggghts, deck, ranks).stdout
    t = thermo(tree)
    assert t[-1, 3] < -1e-3  # the body is falling: a real coupled run, not a body at rest
    assert_same_thermo(ours, tree, min_rows=15)


def test_stock_tutorial_deck(tree_liggghts, liggghts_stock, tmp_path):
    """LIGGGHTS's packing tutorial (radius growth, walls, VTK dump) gives the stock binary's thermo output."""
    logs = []
    for exe in (liggghts_stock, tree_liggghts):
        folder = tmp_path / exe.parent.name
        shutil.copytree(TUTORIALS / "packing", folder)
        proc = subprocess.run([str(exe), "-in", "in.packing", "-log", "log.liggghts"], cwd=folder,
                              capture_output=True, text=True, errors="replace", timeout=1800)
        assert proc.returncode == 0, proc.stdout[-3000:]
        assert list((folder / "post").glob("packing_*.vtk")), "the VTK dump style wrote nothing"
        logs.append(proc.stdout)
    assert_same_thermo(*logs, min_rows=20)
