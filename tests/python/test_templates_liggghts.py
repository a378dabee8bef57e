"""LIGGGHTS 3.8 (stock Debian binary) reads a generated template; its Monte Carlo mass agrees
with our voxel union volume x density within 1 %."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from lbmdem.templates.library import deck_fragment, write_library
from lbmdem.templates.pipeline import FitOptions, fit_grain

DENSITY = 2650.0

DECK = """atom_style sphere
atom_modify map array sort 0 0
boundary f f f
newton off
communicate single vel yes
processors 1 1 1
units si
region reg block -0.05 0.05 -0.05 0.05 -0.05 0.05 units box
create_box 1 reg
thermo_style custom step atoms
thermo 1
neighbor 0.002 bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype 1.e7
fix m2 all property/global poissonsRatio peratomtype 0.45
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.3
fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
pair_style gran model hertz tangential history
pair_coeff * *
timestep 1e-6
{fragment}
region ins block -0.03 0.03 -0.03 0.03 -0.03 0.03 units box
fix ins all insert/pack seed 32452843 distributiontemplate pdd insert_every once overlapcheck yes &
    region ins particles_in_region {n} ntry_mc 10000
fix integr all multisphere
run 1
"""

MASS_RE = re.compile(r"inserted (\d+) particle templates \(mass ([0-9.eE+-]+)\)")


def run_deck(exe: Path, tmp: Path, fragment: str, n: int = 1) -> float:
    deck = tmp / "in.onegrain"
    deck.write_text(DECK.format(fragment=fragment, n=n))
    out = subprocess.run([str(exe), "-in", deck.name, "-log", "log.liggghts"], cwd=tmp, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    m = MASS_RE.search(out.stdout)
    assert m, out.stdout[-2000:]
    assert int(m.group(1)) == n
    return float(m.group(2))


@pytest.fixture(scope="module")
def library(tmp_path_factory, gravel_sh_dir):
    from lbmdem.templates.sh import read_sh_file

    res = fit_grain(read_sh_file(gravel_sh_dir / "IN-coarse-anm-00013.dat").voxelise(90), FitOptions(20))
    lib = tmp_path_factory.mktemp("lib")
    write_library(lib, [res], {"kind": "test"})
    return lib, res


def test_liggghts_mc_mass_matches_union_volume(liggghts_stock, library, tmp_path):
    lib, res = library
    frag = deck_fragment(lib, 1, density=DENSITY, ntry=1000000, relative_to=tmp_path)
    assert "spheres file IN-coarse-anm-00013.multisphere" not in frag  # relative path to the library
    mass = run_deck(liggghts_stock, tmp_path, frag)
    ours = DENSITY * res.descriptors["union_volume"]
    assert mass == pytest.approx(ours, rel=0.01)


def test_liggghts_uses_our_mass(liggghts_stock, library, tmp_path):
    lib, res = library
    frag = deck_fragment(lib, 1, density=DENSITY, ntry=20000, use_mass=True, relative_to=tmp_path)
    assert "use_density" in frag
    mass = run_deck(liggghts_stock, tmp_path, frag)
    assert mass == pytest.approx(DENSITY * res.descriptors["union_volume"], rel=1e-5)


def test_liggghts_batched_templates(liggghts_stock, library, tmp_path):
    """The many-templates workaround: define, insert and unfix templates batch by batch."""
    import dataclasses

    lib, res = library
    lib2 = tmp_path / "lib2"
    twins = [dataclasses.replace(res, name=f"grain{i}") for i in range(3)]
    write_library(lib2, twins, {"kind": "test"})
    regions = "\n".join(f"region slab{b} block -0.03 0.03 -0.03 0.03 {-0.075 + 0.03 * b:.3f} {-0.045 + 0.03 * b:.3f} units box"
                        for b in (1, 2, 3))
    insert = ("fix {id} all insert/pack seed {seed} distributiontemplate {dist} insert_every once overlapcheck yes "
              "region slab{b} particles_in_region {n} ntry_mc 10000")
    frag = deck_fragment(lib2, 5, density=DENSITY, ntry=20000, use_mass=True, relative_to=tmp_path, batch_size=1,
                         insert=insert, run="run 1")
    assert frag.count("scale 1 type 1 ") == 3  # types restart at 1 in every batch
    deck = tmp_path / "in.batched"
    body = DECK.format(fragment=regions + "\nfix integr all multisphere\n" + frag, n=0).split("region ins block")[0]
    deck.write_text(body + "run 1\n")
    out = subprocess.run([str(liggghts_stock), "-in", deck.name, "-log", "none"], cwd=tmp_path,
                         capture_output=True, text=True, errors="replace", timeout=60)
    assert out.returncode == 0, out.stdout[-2000:]
    hits = MASS_RE.findall(out.stdout)
    assert [int(n) for n, _ in hits] == [2, 2, 1]
    assert sum(float(m) for _, m in hits) == pytest.approx(5 * DENSITY * res.descriptors["union_volume"], rel=1e-5)
    atoms = re.findall(r"^\s*\d+\s+(\d+)\s*$", out.stdout, re.M)
    assert int(atoms[-1]) == 5 * len(res.radii)  # all five bodies are still there after the unfixes


def test_screen_none_reads_a_template_file_with_comments(liggghts_lbm, library, tmp_path):
    """Stock LIGGGHTS 3.8 writes a note to the (null) screen for each comment line of a template file and
    segfaults under ``-screen none``; the project driver silences the screen without the crash."""
    lib, _ = library
    frag = deck_fragment(lib, 1, density=DENSITY, ntry=20000, use_mass=True, relative_to=tmp_path)
    template = next(lib.glob("*.multisphere"))
    assert template.read_text().lstrip().startswith("#")  # the case that crashes the stock binary
    (tmp_path / "in.onegrain").write_text(DECK.format(fragment=frag, n=1))
    out = subprocess.run([str(liggghts_lbm), "-in", "in.onegrain", "-log", "log.liggghts", "-screen", "none"],
                         cwd=tmp_path, capture_output=True, text=True, errors="replace", timeout=60)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert out.stdout == ""
    m = MASS_RE.search((tmp_path / "log.liggghts").read_text())
    assert m and int(m.group(1)) == 1
