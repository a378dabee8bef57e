"""End-to-end tests of `fix lbm/fluid` through the built liggghts_lbm executable.

Decks: tests/decks/fluid/fluid_box.in (+ fluid_restart.in), filled in with
string.Template and written to tmp_path. Covers: channel flows against their
analytic profiles (SI inputs), the fix's global vector in thermo, VTK output,
MPI equality on 1/2/4 ranks, restart equality (also across rank counts) and
every input/runtime guard with its message.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import string
import subprocess
import zlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from lbmdem.analysis.thermo import read_segments

pytestmark = pytest.mark.liggghts

DECKS = Path(__file__).resolve().parents[1] / "decks" / "fluid"
MPIRUN = shutil.which("mpirun")

# --------------------------------------------------------------------------
# helpers


def write_deck(tmp_path: Path, name: str, template: str = "fluid_box.in", **subs) -> Path:
    defaults = dict(processors="* * *", pre="", post="", thermo="100")
    defaults.update(subs)
    text = string.Template((DECKS / template).read_text()).substitute(defaults)
    path = tmp_path / name
    path.write_text(text)
    return path


def run(exe: Path, deck: Path, np_: int = 1, check: bool = True, timeout: float = 180):
    cmd = [str(exe), "-in", deck.name, "-log", deck.stem + ".log"]
    env = dict(os.environ)
    if np_ > 1:
        if MPIRUN is None:
            pytest.skip("mpirun not installed")
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMPI_MCA_rmaps_base_oversubscribe="1")
        cmd = [MPIRUN, "-np", str(np_), "--oversubscribe"] + cmd
    proc = subprocess.run(cmd, cwd=deck.parent, capture_output=True, text=True, errors="replace", timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n{proc.stderr[-2000:]}")
    return proc


def thermo(log_text: str) -> np.ndarray:
    """Rows of the thermo tables of all runs, in order (lbmdem.analysis.thermo: rows as wide as their header;
    anything else between them is skipped, such as the line LIGGGHTS 3.8's error handler prints from freed
    memory one time in five after an ERROR line)."""
    return np.array([r for seg in read_segments(log_text) for r in seg.rows])


def read_profile(path: Path) -> dict[int, np.ndarray]:
    """profile file -> {lbm_step: array (n, 7): index pos ux uy uz rho count}."""
    out, cur = {}, None
    for line in path.read_text().splitlines():
        m = re.match(r"# lbm_step (\d+)", line)
        if m:
            cur = int(m.group(1))
            out[cur] = []
        elif line and not line.startswith("#"):
            out[cur].append([float(v) for v in line.split()])
    return {k: np.array(v) for k, v in out.items()}


def _vtk_block(data: bytes, off: int, compressor: str | None) -> bytes:
    """One appended array at ``off`` (UInt64 headers): raw, or VTK's compressed layout
    (n_blocks, block size, last block size, n_blocks compressed sizes, then the blocks)."""
    if compressor is None:
        nbytes = int(np.frombuffer(data[off : off + 8], "<u8")[0])
        return data[off + 8 : off + 8 + nbytes]
    nb, bs, last = (int(v) for v in np.frombuffer(data[off : off + 24], "<u8"))
    sizes = np.frombuffer(data[off + 24 : off + 24 + 8 * nb], "<u8").astype(int)
    pos, out = off + 24 + 8 * nb, []
    for k, size in enumerate(sizes):
        raw = last if (k == nb - 1 and last) else bs
        chunk = data[pos : pos + size]
        pos += size
        if compressor == "vtkZLibDataCompressor":
            out.append(zlib.decompress(chunk))
        elif compressor == "vtkLZ4DataCompressor":
            import lz4.block  # test dependency (pyproject [test])

            out.append(lz4.block.decompress(chunk, uncompressed_size=raw))
        else:
            raise ValueError(f"unknown compressor {compressor}")
    return b"".join(out)


def read_vti_global(pvti: Path) -> dict[str, np.ndarray]:
    """Merge the pieces of a .pvti (appended binary, UInt64 headers, raw or
    compressed) into global cell arrays shaped (nz, ny, nx[, ncomp]); an
    independent check of what VTK's writer put in the files."""
    root = ET.parse(pvti).getroot()
    whole = [int(v) for v in root.find("PImageData").get("WholeExtent").split()]
    n = [whole[1] - whole[0], whole[3] - whole[2], whole[5] - whole[4]]
    result: dict[str, np.ndarray] = {}
    for piece in root.iter("Piece"):
        src = pvti.parent / piece.get("Source")
        data = src.read_bytes()
        head, _, _ = data.partition(b"<AppendedData")
        start = data.index(b"_", data.index(b"<AppendedData")) + 1
        xml = head.decode()
        compressor = (re.search(r'compressor="([^"]+)"', xml) or [None, None])[1]
        ext = [int(v) for v in re.search(r'<Piece Extent="([^"]+)"', xml).group(1).split()]
        pn = [ext[1] - ext[0], ext[3] - ext[2], ext[5] - ext[4]]
        for m in re.finditer(r"<DataArray ([^>]*)>", xml):
            attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
            dtype = {"Float32": "<f4", "Float64": "<f8", "UInt8": "u1"}[attrs["type"]]
            ncomp = int(attrs.get("NumberOfComponents", "1"))
            arr = np.frombuffer(_vtk_block(data, start + int(attrs["offset"]), compressor), dtype)
            shape = (pn[2], pn[1], pn[0]) + ((ncomp,) if ncomp > 1 else ())
            arr = arr.reshape(shape)
            name = attrs["Name"]
            if name not in result:
                result[name] = np.zeros((n[2], n[1], n[0]) + ((ncomp,) if ncomp > 1 else ()), dtype)
            result[name][ext[4] : ext[5], ext[2] : ext[3], ext[0] : ext[1]] = arr
    return result


def rel_l2(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# Channel: 2 x 20 x 2 nodes, dx = 0.5 mm, walls across y (box faces), water.
DX = 5e-4
NU = 1e-6
H = 20 * DX
CHANNEL_BOX = f"0 {2*DX} 0 {H} 0 {2*DX}"
Y = (np.arange(20) + 0.5) * DX


# --------------------------------------------------------------------------
# (2) channel flows vs analytic profiles, SI inputs; (6) fix vector in thermo


def test_poiseuille_u_max_derived_dt(tmp_path, liggghts_lbm):
    """Body force by `acceleration`, dt_lbm derived from `u_max ... ma`, every
    derived from the DEM timestep; plane-averaged profile vs the analytic
    parabola u = a/(2 nu) y (H - y) (walls at the box faces y = 0, H)."""
    a = 1.6e-5  # m/s^2 -> u_max = a H^2 / (8 nu) = 2e-4 m/s
    deck = write_deck(
        tmp_path,
        "pois.in",
        boundary="p f p",
        box=CHANNEL_BOX,
        timestep="0.00625",
        fluid=f"dx {DX} nu {NU} rho 1000 u_max 2e-4 ma 0.02 acceleration {a} 0 0 boundary y noslip "
        "profile 1000 prof.txt y vtk 5000 out/pois double",
        thermo="5000",
        run="20000",
    )
    proc = run(liggghts_lbm, deck)
    out = proc.stdout
    # derived parameters printed at setup: ulat = 0.02/sqrt(3) -> dt 0.0289 s -> every 4 (floor) -> 0.025 s
    assert "dt_lbm = 0.025 s = 4 DEM step(s)" in out
    assert "tau = 0.8," in out
    assert "expected Mach = " in out
    prof = read_profile(tmp_path / "prof.txt")
    last = prof[max(prof)]
    assert max(prof) == 5000
    exact = a / (2 * NU) * Y * (H - Y)
    err = rel_l2(last[:, 2], exact)
    print(f"Poiseuille relative L2 error {err:.3e}")
    assert err < 1e-3
    assert np.allclose(last[:, 1], Y)
    # VTK: same field, double precision
    v = read_vti_global(tmp_path / "out" / "pois_5000.pvti")
    ux = v["velocity"][..., 0]
    assert ux.shape == (2, 20, 2)
    assert rel_l2(ux.mean(axis=(0, 2)), exact) < 1e-3
    assert np.all(v["node_type"] == 0)
    # (6) the fix vector in thermo: mass, momentum, max speed, Mach, steps, mean velocity
    t = thermo(proc.stdout)
    assert t.shape[1] == 12
    final = t[-1]
    vol = 2 * DX * H * 2 * DX
    assert final[1] == pytest.approx(1000 * vol, rel=1e-9)  # mass [kg]
    umean = exact.mean()
    assert final[2] == pytest.approx(1000 * vol * umean, rel=2e-3)  # momentum x
    assert abs(final[3]) < 1e-15 and abs(final[4]) < 1e-15
    assert final[5] == pytest.approx(exact.max(), rel=2e-3)  # max speed
    assert final[6] == pytest.approx(exact.max() * 0.025 / DX * math.sqrt(3), rel=2e-3)  # max Mach
    assert final[7] == 5000  # LBM steps
    assert final[8] == pytest.approx(umean, rel=2e-3)


@pytest.mark.parametrize("gravity_first", [True, False], ids=["gravity_before", "gravity_after"])
def test_poiseuille_gravity_from_downslope(tmp_path, liggghts_lbm, gravity_first):
    """Flume-style driving: tilted `fix gravity`, only its downslope x
    component drives the fluid (`gravity_from grav downslope x`); walls across
    z (bed-normal direction), so the large bed-normal part would be applied
    across the walls if it were not dropped. The gravity fix may be defined
    before or after the fluid fix."""
    g, vx, vz = 9.81, 1.6e-5, -9.81  # vector (vx, 0, vz), normalised by fix gravity
    ax = g * vx / math.hypot(vx, vz)
    grav = f"fix grav all gravity {g} vector {vx} 0 {vz}"
    deck = write_deck(
        tmp_path,
        "grav.in",
        boundary="p p f",
        box=f"0 {2*DX} 0 {2*DX} 0 {H}",
        timestep="0.025",
        pre=grav if gravity_first else "",
        fluid=f"dx {DX} nu {NU} every 1 gravity_from grav downslope x boundary zlo noslip boundary zhi noslip "
        "profile 5000 prof.txt z",
        thermo="5000" if gravity_first else "5000\n" + grav,
        run="5000",
    )
    proc = run(liggghts_lbm, deck)
    assert "(from fix grav)" in proc.stdout
    m = re.search(r"body acceleration = \(([^,]+), ([^,]+), ([^)]+)\)", proc.stdout)
    assert float(m.group(1)) == pytest.approx(ax, rel=1e-5)
    assert float(m.group(2)) == 0 and float(m.group(3)) == 0
    last = read_profile(tmp_path / "prof.txt")[5000]
    exact = ax / (2 * NU) * Y * (H - Y)
    assert rel_l2(last[:, 2], exact) < 1e-3
    assert np.abs(last[:, 4]).max() < 1e-12  # no bed-normal flow
    # the wall faces' force (columns 7-9, N): the two walls take the drive rho a V, half each
    # (steady to the profile's 1e-3), in their own layers only
    drive = 1000.0 * ax * (2 * DX) * (2 * DX) * H
    assert last[0, 7] + last[-1, 7] == pytest.approx(drive, rel=2e-3)
    assert last[0, 7] == pytest.approx(last[-1, 7], rel=1e-9)
    assert np.all(last[1:-1, 7:10] == 0.0)


def test_couette_moving_wall(tmp_path, liggghts_lbm):
    """`boundary yhi moving U 0 0`: linear profile u = U y / H."""
    U = 1e-4
    deck = write_deck(
        tmp_path,
        "couette.in",
        boundary="p f p",
        box=CHANNEL_BOX,
        timestep="0.025",
        fluid=f"dx {DX} nu {NU} dt_lbm 0.025 boundary ylo noslip boundary yhi moving {U} 0 0 profile 5000 prof.txt y",
        thermo="5000",
        run="5000",
    )
    run(liggghts_lbm, deck)
    last = read_profile(tmp_path / "prof.txt")[5000]
    assert rel_l2(last[:, 2], U * Y / H) < 1e-3


def test_hydrostatic_density_deviation(tmp_path, liggghts_lbm):
    """f_fl[11] = max |rho/rho0 - 1|: a closed column under a body force
    settles to the barometric profile rho ~ exp(-g y / cs^2) (lattice units);
    the thermo value must equal the VTK density field's maximum and the
    analytic one (mass-conserving normalisation)."""
    a_lattice = 1e-4
    dt = 0.025
    a = a_lattice * DX / dt**2  # SI acceleration giving a_lattice
    deck = write_deck(
        tmp_path,
        "hydro.in",
        boundary="p f p",
        box=CHANNEL_BOX,
        timestep=str(dt),
        fluid=f"dx {DX} nu {NU} every 1 acceleration 0 {-a} 0 boundary y noslip vtk 4000 out/h double",
        thermo="4000",
        run="4000",
    )
    proc = run(liggghts_lbm, deck)
    t = thermo(proc.stdout)
    dev = t[-1][11]
    rho = read_vti_global(tmp_path / "out" / "h_4000.pvti")["density"]
    assert dev == pytest.approx(np.abs(rho / 1000.0 - 1.0).max(), rel=1e-9)
    yl = np.arange(20) + 0.5
    prof = np.exp(-3.0 * a_lattice * yl)
    exact = np.abs(prof / prof.mean() - 1.0).max()
    print(f"max density deviation {dev:.6e}, barometric {exact:.6e}")
    assert dev == pytest.approx(exact, rel=0.02)
    assert t[0][11] == pytest.approx(0.0, abs=1e-14)  # uniform start


def test_vtk_compressors_hold_the_same_field(tmp_path, liggghts_lbm):
    """vtk_compression lz4 (default), zlib and none: the pieces name their compressor and decode to the
    same arrays; the Poiseuille field in them is the analytic one."""
    a = 1.6e-5
    fields = {}
    for comp in ("default", "zlib", "none"):
        extra = "" if comp == "default" else f" vtk_compression {comp}"
        deck = write_deck(tmp_path, f"{comp}.in", boundary="p f p", box=CHANNEL_BOX, timestep="0.025",
                          fluid=f"dx {DX} nu {NU} every 1 acceleration {a} 0 0 boundary y noslip "
                                f"vtk 3000 out/{comp}{extra}", thermo="3000", run="3000")
        run(liggghts_lbm, deck)
        head = (tmp_path / "out" / f"{comp}_3000_0.vti").read_bytes()[:600].decode(errors="replace")
        want = {"default": 'compressor="vtkLZ4DataCompressor"', "zlib": 'compressor="vtkZLibDataCompressor"'}
        assert (want[comp] in head) if comp in want else ("compressor=" not in head), head
        fields[comp] = read_vti_global(tmp_path / "out" / f"{comp}_3000.pvti")
    for comp in ("zlib", "none"):
        for name in ("velocity", "density", "node_type"):
            assert np.array_equal(fields[comp][name], fields["default"][name]), (comp, name)
    ux = fields["default"]["velocity"][..., 0].mean(axis=(0, 2))
    assert rel_l2(ux, a / (2 * NU) * Y * (H - Y)) < 0.02  # 3000 of the ~4 tau_visc steps to steady state


def test_half_channel_freeslip(tmp_path, liggghts_lbm):
    """`boundary yhi freeslip`: the lower half of a channel of height 2H."""
    a = 4e-6
    deck = write_deck(
        tmp_path,
        "free.in",
        boundary="p f p",
        box=CHANNEL_BOX,
        timestep="0.025",
        fluid=f"dx {DX} nu {NU} every 1 acceleration {a} 0 0 boundary ylo noslip boundary yhi freeslip "
        "profile 20000 prof.txt y",
        thermo="20000",
        run="20000",
    )
    run(liggghts_lbm, deck)
    last = read_profile(tmp_path / "prof.txt")[20000]
    exact = a / (2 * NU) * Y * (2 * H - Y)
    assert rel_l2(last[:, 2], exact) < 1e-3


def test_navier_slip_channel(tmp_path, liggghts_lbm):
    """`boundary y navier b`: u_t = b du_t/dn at the walls (box faces), so
    u = a/(2 nu) (y (H - y) + b H)."""
    a, b = 1.6e-5, 2 * DX
    deck = write_deck(
        tmp_path,
        "navier.in",
        boundary="p f p",
        box=CHANNEL_BOX,
        timestep="0.025",
        fluid=f"dx {DX} nu {NU} every 1 acceleration {a} 0 0 boundary y navier {b} profile 10000 prof.txt y",
        thermo="10000",
        run="10000",
    )
    run(liggghts_lbm, deck)
    last = read_profile(tmp_path / "prof.txt")[10000]
    exact = a / (2 * NU) * (Y * (H - Y) + b * H)
    err = rel_l2(last[:, 2], exact)
    print(f"Navier-slip channel relative L2 error {err:.3e}")
    assert err < 1e-3


# --------------------------------------------------------------------------
# (3) MPI equality on 1, 2 and 4 ranks

# Two decks with 3D flow: a closed cavity with a moving lid (walls on all six
# faces, bulk viscosity) and a periodic-x duct with a tilted body force and an initial swirl.
MPI_CASES = {
    "cavity": dict(
        boundary="f f f",
        box=f"0 {6*DX} 0 {5*DX} 0 {4*DX}",
        fluid=f"dx {DX} nu {NU} dt_lbm 0.025 boundary zhi moving 2e-4 1e-4 0 acceleration 0 1e-5 -1e-5 "
        "bulk_viscosity 2e-6 vtk 200 out/f double check_every 50",  # bulk_tau 1.4
        grids={1: "1 1 1", 2: "2 1 1", 4: "2 2 1"},
    ),
    "duct": dict(
        boundary="p f f",
        box=f"0 {6*DX} 0 {5*DX} 0 {7*DX}",
        fluid=f"dx {DX} nu {NU} dt_lbm 0.025 collision bgk Cs 0.1 acceleration 2e-5 0 1e-5 init_velocity 0 1e-4 -1e-4 "
        "boundary ylo freeslip boundary yhi navier 0.001 boundary zlo noslip boundary zhi moving 1e-4 0 0 "
        "vtk 200 out/f double check_every 50 profile 100 prof.txt z",
        grids={1: "1 1 1", 2: "1 1 2", 4: "4 1 1"},
    ),
}
# the same duct with single-precision populations (exact copies in either precision)
MPI_CASES["duct_single"] = dict(MPI_CASES["duct"], fluid=MPI_CASES["duct"]["fluid"] + " precision single")


@pytest.mark.parametrize("case", sorted(MPI_CASES))
def test_mpi_equality(tmp_path, liggghts_lbm, case):
    c = MPI_CASES[case]
    results = {}
    for np_, grid in c["grids"].items():
        d = tmp_path / f"np{np_}"
        d.mkdir()
        deck = write_deck(
            d, "mpi.in", boundary=c["boundary"], box=c["box"], timestep="0.025", fluid=c["fluid"],
            processors=grid, thermo="100", run="200",
        )
        proc = run(liggghts_lbm, deck, np_=np_)
        assert f"{grid.replace(' ', ' x ')} ranks" in proc.stdout
        prof = read_profile(d / "prof.txt") if (d / "prof.txt").exists() else None
        results[np_] = (thermo(proc.stdout), read_vti_global(d / "out" / "f_200.pvti"), prof)
    t1, v1, p1 = results[1]
    assert np.abs(v1["velocity"]).max() > 1e-6  # a non-trivial flow
    for np_ in (2, 4):
        t, v, p = results[np_]
        if p1 is not None:  # the wall faces' force per layer: sums over ranks, equal to round-off
            assert np.abs(p1[200][:, 7]).max() > 0.0
            np.testing.assert_allclose(p[200][:, 7:10], p1[200][:, 7:10], rtol=1e-11, atol=1e-22)
        # populations are updated by exact copies: fields are bitwise equal
        np.testing.assert_array_equal(v["velocity"], v1["velocity"])
        np.testing.assert_array_equal(v["density"], v1["density"])
        np.testing.assert_array_equal(v["node_type"], v1["node_type"])
        # global sums are reduced in another order: equal to round-off
        np.testing.assert_allclose(t, t1, rtol=1e-12, atol=1e-20)


# --------------------------------------------------------------------------
# (4) restart equality: 2N steps == N steps, write_restart, read_restart, N steps


@pytest.mark.parametrize("precision,split", [("double", 200), ("single", 202)],
                         ids=["double_even_step", "single_odd_step"])
def test_restart_equality(tmp_path, liggghts_lbm, precision, split):
    """In-place streaming leaves the lattice in an even or odd phase: a restart
    written after 100 (even) or 101 (odd) LBM steps continues bitwise, in both
    storage precisions."""
    c = MPI_CASES["duct"]
    fluid = c["fluid"].replace("vtk 200", "vtk 100").replace("dt_lbm 0.025", "every 2") + f" precision {precision}"
    common = dict(boundary=c["boundary"], box=c["box"], timestep="0.0125", thermo="50")
    full = tmp_path / "full"
    full.mkdir()
    run(liggghts_lbm, write_deck(full, "full.in", fluid=fluid, run="400", **common))
    part = tmp_path / "part"
    part.mkdir()
    run(liggghts_lbm, write_deck(part, "a.in", fluid=fluid, run=str(split), post="write_restart fl.restart", **common))
    # continue on 2 ranks: the restart data are in global node order
    proc = run(
        liggghts_lbm,
        write_deck(part, "b.in", template="fluid_restart.in", restart="fl.restart", timestep="0.0125",
                   fluid=fluid, run=str(400 - split), thermo="50", processors="1 2 1"),
        np_=2,
    )
    assert f"fluid state read from the restart file ({split // 2} LBM steps done)" in proc.stdout
    vf = read_vti_global(full / "out" / "f_200.pvti")
    vr = read_vti_global(part / "out" / "f_200.pvti")
    np.testing.assert_array_equal(vr["velocity"], vf["velocity"])
    np.testing.assert_array_equal(vr["density"], vf["density"])
    tf = thermo((full / "full.log").read_text())
    tb = thermo(proc.stdout)
    final_full = tf[tf[:, 0] == 400][0]
    final_rest = tb[tb[:, 0] == 400][0]
    assert final_rest[7] == 200  # LBM steps done, continued from the restart
    np.testing.assert_allclose(final_rest, final_full, rtol=1e-12, atol=1e-20)


def test_restart_mismatch_is_an_error(tmp_path, liggghts_lbm):
    c = MPI_CASES["duct"]
    common = dict(boundary=c["boundary"], box=c["box"], timestep="0.025", thermo="50")
    run(liggghts_lbm, write_deck(tmp_path, "a.in", fluid=f"dx {DX} nu {NU} every 1", run="10",
                                 post="write_restart fl.restart", **common))
    proc = run(liggghts_lbm, write_deck(tmp_path, "b.in", template="fluid_restart.in", restart="fl.restart",
                                        timestep="0.025", fluid=f"dx {DX} nu {NU} every 2", run="10",
                                        thermo="10"), check=False)
    assert proc.returncode != 0
    assert "does not fit this fix (dt_lbm 0.025 s in the restart file, 0.05 s now)" in proc.stdout


# --------------------------------------------------------------------------
# (5) guards: each fires with its message

BASE = f"dx {DX} nu {NU}"
GUARDS = {
    "unknown_keyword": (dict(fluid=f"{BASE} every 1 visc 3"), "unknown keyword 'visc' (allowed: dx, nu,"),
    "bad_value": (dict(fluid=f"dx {DX} nu -1 every 1"), "keyword 'nu' expects a number > 0 [m^2/s], got -1"),
    "bad_collision": (dict(fluid=f"{BASE} every 1 collision mrt"), "keyword 'collision' expects trt or bgk, got 'mrt'"),
    "bad_face": (dict(fluid=f"{BASE} every 1 boundary top noslip"), "keyword 'boundary' expects a face (xlo, xhi"),
    "missing_value": (dict(fluid=f"{BASE} every"), "keyword 'every' expects an integer >= 1, but the argument list ended"),
    "box_not_multiple": (dict(box=f"0 {2*DX} 0 0.01013 0 {2*DX}", fluid=f"{BASE} every 1"),
                         "box length in y (0.01013 m, from 0 to 0.01013) is not a whole number of dx = 0.0005 m"),
    "tau_too_small": (dict(fluid=f"dx {DX} nu 1e-9 every 1"), "tau = 0.5003 is too close to 0.5 (minimum 0.5005 without LES"),
    "mach_expected": (dict(fluid=f"{BASE} dt_lbm 0.025 u_max 0.004"),
                      "expected Mach number 0.3464101615 (u_max 0.004 m/s, dt_lbm 0.025 s, dx 0.0005 m) exceeds the limit 0.3"),
    "mach_target": (dict(fluid=f"{BASE} u_max 0.1 ma 0.5"), "keyword 'u_max ma' expects a Mach number in (0, 0.3], got 0.5"),
    "mach_runtime": (dict(fluid=f"{BASE} every 1 acceleration 5e-2 0 0 boundary y noslip check_every 10"),
                     "max Mach number 1.0284052 (speed 0.011875 m/s) at LBM step 10 at node (i, j, k) = (0, 9, 0)"),
    "mach_runtime_names_density_and_bulk_hint": (
        dict(fluid=f"{BASE} every 1 acceleration 5e-2 0 0 boundary y noslip check_every 10"),
        "add 'bulk_viscosity 1.1111111e-06' (m^2/s, = dx^2 / (9 dt_lbm), bulk_tau 1)"),
    "nan_blowup": (dict(boundary="f f f", box=f"0 {8*DX} 0 {8*DX} 0 {8*DX}",
                        fluid=f"dx {DX} nu 1e-8 every 1 acceleration 0.05 0 0.05 check_every 500", run="500",
                        thermo="100"),
                   # thermo every 100 steps: the thermo output's diagnostics stop the run at the first NaN
                   # they see, long before the periodic check at step 500 (Mach 0.08 at step 0)
                   "NaN/Inf in the fluid at LBM step 100 at node (i, j, k) = (0, 0, 0) at (0.00025, 0.00025, 0.00025) m"),
    "not_commensurate": (dict(fluid=f"{BASE} dt_lbm 0.03"),
                         "dt_lbm = 0.03 s is not a whole multiple of the DEM timestep 0.025 s (ratio 1.2)"),
    "every_vs_dt": (dict(fluid=f"{BASE} dt_lbm 0.05 every 3"),
                    "dt_lbm = 0.05 s does not equal every 3 x DEM timestep 0.025 s = 0.075 s"),
    "periodic_dim_gets_wall": (dict(fluid=f"{BASE} every 1 boundary xlo noslip"),
                               "boundary xlo is a wall, but the LIGGGHTS box is periodic in x"),
    "wall_dim_gets_periodic": (dict(fluid=f"{BASE} every 1 boundary y periodic"),
                               "boundary ylo is periodic, but the LIGGGHTS box is not periodic in y"),
    "gravity_fix_missing": (dict(fluid=f"{BASE} every 1 gravity_from nograv downslope x"),
                            "gravity_from: no fix with ID 'nograv'"),
    "gravity_fix_wrong_style": (dict(pre="fix nve all nve/sphere", fluid=f"{BASE} every 1 gravity_from nve full"),
                                "gravity_from: fix 'nve' is of style nve/sphere, not gravity"),
    "acceleration_and_gravity": (dict(fluid=f"{BASE} every 1 acceleration 1 0 0 gravity_from g full"),
                                 "keywords 'acceleration' and 'gravity_from' exclude each other"),
    "moving_wall_too_fast": (dict(fluid=f"{BASE} every 1 boundary yhi moving 0.004 0 0"),
                             "boundary yhi moving: the wall speed is Mach 0.3464101615"),
    "shrink_wrapped_box": (dict(boundary="p m p", fluid=f"{BASE} every 1"),
                           "the box face ylo is shrink-wrapped (boundary s or m)"),
    "units_not_si": (dict(units="cgs", fluid=f"{BASE} every 1"), "Fix lbm/fluid requires 'units si'"),
    "bad_vtk_compression": (dict(fluid=f"{BASE} every 1 vtk 10 out/f vtk_compression gzip"),
                            "keyword 'vtk_compression' expects none, lz4 or zlib, got 'gzip'"),
    "mach_limit_above_one": (dict(fluid=f"{BASE} every 1 mach_limit 1.5"),
                             "keyword 'mach_limit' expects a number in (0, 1], got 1.5"),
}


@pytest.mark.parametrize("name", sorted(GUARDS))
def test_guard(tmp_path, liggghts_lbm, name):
    subs, message = GUARDS[name]
    args = dict(boundary="p f p", box=CHANNEL_BOX, timestep="0.025", run="20", thermo="10")
    args.update(subs)
    units = args.pop("units", None)
    deck = write_deck(tmp_path, "guard.in", **args)
    if units:
        deck.write_text(deck.read_text().replace("units\t\tsi", f"units\t\t{units}"))
    proc = run(liggghts_lbm, deck, check=False, timeout=60)
    assert proc.returncode != 0, proc.stdout[-2000:]
    errors = [line for line in proc.stdout.splitlines() if line.startswith("ERROR")]
    assert errors, proc.stdout[-2000:]
    assert message in errors[0], errors[0]


def test_guard_nan_names_cause(tmp_path, liggghts_lbm):
    """The NaN message of the periodic check names the step, the cell (i j k and
    SI position) and a likely cause; here tau is close to 0.5 and the node sits
    at the walls (thermo only at steps 0 and 500, so the check sees it first)."""
    deck = write_deck(tmp_path, "nan.in", boundary="f f f", box=f"0 {8*DX} 0 {8*DX} 0 {8*DX}",
                      timestep="0.025", fluid=f"dx {DX} nu 1e-8 every 1 acceleration 0.05 0 0.05 check_every 500",
                      run="500", thermo="1000")
    proc = run(liggghts_lbm, deck, check=False)
    err = [line for line in proc.stdout.splitlines() if line.startswith("ERROR")][0]
    assert "at LBM step 500" in err and "[DEM step 500]" in err
    assert "tau = 0.503 close to 0.5" in err
    assert "blow-up at a boundary (the node is next to the xlo, ylo, zlo wall(s)" in err


def test_no_nan_reaches_the_thermo_output(tmp_path, liggghts_lbm):
    """Between two periodic checks (here every 500 steps) a blow-up is caught by the thermo output's
    diagnostics: the run stops at the first thermo step with a non-finite node, naming it, and no
    thermo row holds a NaN. (tau = 0.503 and a small force: the flow goes from Mach 0.08 at step 0 to
    NaN before the thermo output at step 100; a thermo step in between would see Mach > 0.3 first and
    stop there, test_mach_seen_by_the_thermo_output_stops_the_run.)"""
    deck = write_deck(tmp_path, "nan.in", boundary="f f f", box=f"0 {8*DX} 0 {8*DX} 0 {8*DX}",
                      timestep="0.025", fluid=f"dx {DX} nu 1e-8 every 1 acceleration 0.05 0 0.05 check_every 500",
                      run="500", thermo="100")
    proc = run(liggghts_lbm, deck, check=False)
    assert proc.returncode != 0
    err = [line for line in proc.stdout.splitlines() if line.startswith("ERROR")][0]
    m = re.search(r"NaN/Inf in the fluid at LBM step (\d+) at node", err)
    assert m and int(m.group(1)) < 500 and "seen by the thermo output" in err, err
    rows = thermo(proc.stdout)
    assert len(rows) >= 1 and np.all(np.isfinite(rows)), rows[-3:]
    assert rows[-1][0] < int(m.group(1))  # the last printed row is from before the blow-up


def test_mach_seen_by_the_thermo_output_stops_the_run(tmp_path, liggghts_lbm):
    """A Mach number above mach_limit that the thermo output's diagnostics meet between two periodic
    checks stops the run there, naming it, instead of being printed: the same flow with the limit at 1
    prints rows above 0.3 (the reference), with the limit 0.3 no printed row exceeds it."""
    # channel of 20 nodes, tau 0.8, lattice force 6e-4: the centre speeds up by ~6e-4 per step and passes
    # Mach 0.3 (lattice speed 0.17) after ~300 steps, long before the steady Mach 0.5
    fluid = f"dx {DX} nu {NU} every 1 acceleration 4.8e-4 0 0 check_every 1000"
    common = dict(boundary="p f p", box=CHANNEL_BOX, timestep="0.025", run="600", thermo="10")
    free = thermo(run(liggghts_lbm, write_deck(tmp_path, "free.in", fluid=f"{fluid} mach_limit 1", **common)).stdout)
    over = free[free[:, 6] > 0.3]
    assert over.size, "the reference flow never passes Mach 0.3: raise its acceleration"
    proc = run(liggghts_lbm, write_deck(tmp_path, "limit.in", fluid=fluid, **common), check=False)
    assert proc.returncode != 0
    err = [line for line in proc.stdout.splitlines() if line.startswith("ERROR")][0]
    assert "exceeds the limit 0.3" in err and "seen by the thermo output" in err, err
    rows = thermo(proc.stdout)
    assert rows.size and np.all(rows[:, 6] <= 0.3)
    assert rows[-1][0] < over[0][0] + 10  # stopped at the first thermo step above the limit


def test_setup_summary_to_log(tmp_path, liggghts_lbm):
    """Derived tau, dt, lattice viscosity and expected Mach go to screen and log."""
    deck = write_deck(tmp_path, "sum.in", boundary="p f p", box=CHANNEL_BOX, timestep="0.0125",
                      fluid=f"{BASE} dt_lbm 0.025 u_max 1e-3 collision bgk", run="5", thermo="1")
    proc = run(liggghts_lbm, deck)
    # sub-cycling: one LBM step on every DEM step that is a multiple of 2
    t = thermo(proc.stdout)
    assert t[:, 0].tolist() == [0, 1, 2, 3, 4, 5]
    assert t[:, 7].tolist() == [0, 0, 1, 1, 2, 2]
    log = (tmp_path / "sum.log").read_text()
    for text in ("D3Q19 BGK lattice 2 x 20 x 2 nodes", "dt_lbm = 0.025 s = 2 DEM step(s)", "tau = 0.8",
                 "lattice viscosity = 0.1", "expected Mach = 0.0866025"):
        assert text in proc.stdout and text in log


def test_styles_survive_clear(tmp_path, liggghts_lbm):
    """`clear` builds a fresh Modify; the project's styles must still be known
    afterwards (style_registry.cpp). write_restart before any run initialises
    the fix (LIGGGHTS runs init()), so the restart holds the initial state."""
    deck = tmp_path / "clear.in"
    head = (DECKS / "fluid_box.in").read_text().split("$pre")[0]
    head = string.Template(head).substitute(boundary="p f p", processors="* * *", box=CHANNEL_BOX, timestep="0.025")
    deck.write_text(
        head
        + f"fix fl all lbm/fluid {BASE} every 1\nwrite_restart e.restart\nclear\n"
        + "read_restart e.restart\ntimestep 0.025\natom_modify sort 0 0\n"
        + f"fix fl all lbm/fluid {BASE} every 1\nthermo_style custom step f_fl[7]\nthermo 5\nrun 10\n"
    )
    proc = run(liggghts_lbm, deck)
    assert "fluid state read from the restart file (0 LBM steps done)" in proc.stdout
    t = thermo(proc.stdout)
    assert t[-1].tolist() == [10.0, 10.0]


def test_flume_example_deck(tmp_path, liggghts_lbm):
    """The documented flume example (paper section 3.1, fluid only) sets up as
    described: 240 x 21 x 300 nodes, tilted gravity's downslope component only,
    Navier side walls, no-slip bed, free-slip top; shortened to 2 LBM steps."""
    text = (DECKS / "flume_example.in").read_text()
    text = re.sub(r"^run\s+\d+", "run 22", text, flags=re.M).replace("vtk 1000 post/flume", "vtk 2 post/flume")
    deck = tmp_path / "flume.in"
    deck.write_text(text)
    proc = run(liggghts_lbm, deck, timeout=120)
    out = proc.stdout
    assert "lattice 240 x 21 x 300 nodes, dx = 0.0005 m" in out
    assert "dt_lbm = 5.5e-05 s = 11 DEM step(s)" in out
    assert "ylo=navier(b=0.0002 m) yhi=navier(b=0.0002 m) zlo=noslip zhi=freeslip" in out
    m = re.search(r"body acceleration = \(([^,]+), ([^,]+), ([^)]+)\)", out)
    assert float(m.group(1)) == pytest.approx(9.8 * math.sin(math.atan(0.01)), rel=1e-5)
    assert float(m.group(3)) == 0.0
    v = read_vti_global(tmp_path / "post" / "flume_2.pvti")
    ux = v["velocity"][..., 0]
    assert ux.shape == (300, 21, 240)
    assert ux.max() > 0 and np.isfinite(ux).all()
