"""tools/build_into_liggghts.sh refuses what it must not touch, before anything is built: a folder that
is not a LIGGGHTS tree, and a file of the same name as one of the project's that it did not write."""

from __future__ import annotations

import subprocess
from pathlib import Path

from conftest import REPO

SCRIPT = REPO / "tools" / "build_into_liggghts.sh"


def run(tree: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), str(tree)], capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "LBM_TREE_BUILD_DIR": str(tree / "build")})


def test_refuses_a_folder_that_is_not_a_liggghts_tree(tmp_path):
    (tmp_path / "src").mkdir()
    r = run(tmp_path)
    assert r.returncode != 0 and "is not a LIGGGHTS 3.x tree" in r.stderr, r.stderr
    assert not (tmp_path / "build").exists()


def test_never_overwrites_a_file_it_did_not_write(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("lammps.h", "fix_multisphere.h"):
        (src / name).write_text("// a LIGGGHTS header\n")
    # a line the script would rewrite for GCC >= 11, had it not refused first
    utils = "return static_cast< std::ostringstream & >(( std::ostringstream() << std::dec << a ) ).str();\n"
    (src / "utils.h").write_text(utils)
    mine = src / "lbm_solver.h"
    mine.write_text("// the user's own lbm_solver.h\n")
    r = run(tmp_path)
    assert r.returncode != 0 and "lbm_solver.h exists and was not written by this script" in r.stderr, r.stderr
    assert mine.read_text() == "// the user's own lbm_solver.h\n"
    assert not (src / "fix_lbm_fluid.h").exists()  # nothing copied
    assert (src / "utils.h").read_text() == utils and not (src / "utils.h.before_liggghts_lbm").exists()
    assert not (src / ".liggghts_lbm_files").exists()
    assert not (tmp_path / "build").exists()
