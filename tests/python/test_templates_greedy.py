"""Greedy multisphere covering: analytic shapes (issue 4 tests)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lbmdem.templates.grain import Grain
from lbmdem.templates.greedy import ball_counts, ball_offsets, greedy_spheres, squared_edt
from lbmdem.templates.pipeline import FitOptions, fit_grain


def lattice(shape: tuple[int, int, int]) -> np.ndarray:
    return np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), axis=-1).astype(float)


def ball_mask(shape, centre, radius) -> np.ndarray:
    p = lattice(shape)
    return ((p - np.asarray(centre)) ** 2).sum(-1) <= radius**2


def assert_inside(mask: np.ndarray, fit) -> None:
    """No sphere pokes outside: every voxel centre within r is a grain voxel, and r is below the
    distance to the nearest background voxel centre."""
    bg = cKDTree(np.argwhere(~mask))
    dist, _ = bg.query(fit.centres.astype(float))
    assert np.all(fit.radii < dist)
    for c, d2 in zip(fit.centres, fit.d2):
        b = ball_offsets(int(d2))
        k = b.shape[0] // 2
        sub = mask[c[0] - k:c[0] + k + 1, c[1] - k:c[1] + k + 1, c[2] - k:c[2] + k + 1]
        assert sub[b].all()


def test_ball_counts_match_masks():
    counts = ball_counts(60)
    for q in (1, 2, 5, 17, 60):
        assert counts[q] == ball_offsets(q).sum()


def test_squared_edt_is_integer_exact():
    m = ball_mask((21, 21, 21), (10, 10, 10), 8.0)
    d2 = squared_edt(m)
    assert d2.dtype == np.int64
    bg = np.argwhere(~m)
    pts = np.argwhere(m)[::37]
    ref = ((pts[:, None, :] - bg[None, :, :]) ** 2).sum(-1).min(axis=1)
    assert np.array_equal(d2[tuple(pts.T)], ref)


def test_sphere_gives_one_sphere_of_right_radius():
    R = 12.3
    m = ball_mask((31, 31, 31), (15, 15, 15), R)
    fit = greedy_spheres(m, n_spheres=5)
    assert len(fit.radii) == 1  # grain fully covered by the first sphere: greedy stops
    assert fit.covered_fraction == 1.0
    assert np.array_equal(fit.centres[0], [15, 15, 15])
    assert abs(fit.radii[0] - R) < 0.5
    assert_inside(m, fit)


def test_two_overlapping_spheres():
    shape = (60, 34, 34)
    m = ball_mask(shape, (18, 17, 17), 12.0) | ball_mask(shape, (38, 17, 17), 9.5)
    fit = greedy_spheres(m, n_spheres=20)
    assert len(fit.radii) == 2
    assert fit.covered_fraction == 1.0
    got = sorted(map(tuple, fit.centres))
    assert got == [(18, 17, 17), (38, 17, 17)]
    assert np.allclose(sorted(fit.radii), [9.5, 12.0], atol=0.5)
    assert_inside(m, fit)


@pytest.fixture(scope="module")
def ellipsoid() -> tuple[Grain, tuple[float, float, float]]:
    ax = (40.3, 27.1, 16.6)
    shape = tuple(int(2 * a + 5) for a in ax)
    p = lattice(shape) - (np.array(shape) - 1) / 2
    m = ((p / np.array(ax)) ** 2).sum(-1) <= 1.0
    # exact surface samples, as SH and mesh inputs provide them (reference["surface_points"])
    t, f = np.meshgrid(np.linspace(0, np.pi, 91), np.linspace(0, 2 * np.pi, 180), indexing="ij")
    surf = np.stack([ax[0] * np.sin(t) * np.cos(f), ax[1] * np.sin(t) * np.sin(f), ax[2] * np.cos(t)], -1)
    surf = surf.reshape(-1, 3) * 1.0e-4 + (np.array(shape) - 1) / 2 * 1.0e-4
    return Grain("ellipsoid", m, 1.0e-4, reference={"surface_points": surf}), ax


def test_ellipsoid_corey_and_coverage_rising(ellipsoid):
    grain, (a, b, c) = ellipsoid
    res = fit_grain(grain, FitOptions(n_spheres=20))
    d = res.descriptors
    sf = c / np.sqrt(a * b)
    assert d["Sf_scan"] == pytest.approx(sf, rel=0.01)
    for got, want in zip((d["a_scan"], d["b_scan"], d["c_scan"]), (a, b, c)):
        assert got == pytest.approx(2 * want * 1e-4, rel=1e-3)
    # voxels only: extents are quantised to about half a voxel per side (c = 33 voxels here)
    vox = fit_grain(Grain("ellipsoid-voxels", grain.mask, grain.voxel_size), FitOptions(n_spheres=1)).descriptors
    assert vox["Sf_scan"] == pytest.approx(sf, rel=0.03)
    for got, want in zip((vox["a_scan"], vox["b_scan"], vox["c_scan"]), (a, b, c)):
        assert got == pytest.approx(2 * want * 1e-4, abs=1.5e-4)
    frac = np.cumsum(res.extra["gains"]) / d["n_voxels_scan"]
    assert np.all(np.diff(frac) > 0)  # covered fraction rises with N
    assert frac[0] < frac[4] < frac[19] <= 1.0
    assert 0.75 < d["volume_ratio"] < 1.0
    assert d["volume_ratio"] == pytest.approx(frac[-1])
    # scan volume vs analytic ellipsoid (centre classification is unbiased)
    assert d["scan_volume"] == pytest.approx(4 / 3 * np.pi * a * b * c * 1e-12, rel=0.01)


def test_target_fraction_stops_early(ellipsoid):
    grain, _ = ellipsoid
    fit = greedy_spheres(grain.padded().mask, n_spheres=50, target_fraction=0.6)
    assert fit.covered_fraction >= 0.6
    assert np.cumsum(fit.gains)[-2] < 0.6 * fit.n_grain


def test_pruning_does_not_change_the_answer(ellipsoid):
    grain, _ = ellipsoid
    m = grain.padded().mask[::2, ::2, ::2]  # keep it small: exact greedy evaluates many centres
    exact = greedy_spheres(m, n_spheres=10, prune_tolerance=0.0)
    pruned = greedy_spheres(m, n_spheres=10)
    assert pruned.n_candidates < exact.n_candidates
    assert np.array_equal(np.cumsum(pruned.gains), np.cumsum(exact.gains))


def test_rotated_box_edges_within_one_voxel():
    edges = np.array([40.0, 25.0, 12.0])
    rot = Rotation.from_euler("zyx", [27, 41, -18], degrees=True).as_matrix()
    n = 52
    p = lattice((n, n, n)) - (n - 1) / 2
    q = p @ rot  # coordinates in the box frame
    m = np.all(np.abs(q) <= edges / 2, axis=-1)
    res = fit_grain(Grain("box", m, 1.0), FitOptions(n_spheres=20))
    d = res.descriptors
    got = np.array([d["a_scan"], d["b_scan"], d["c_scan"]])
    assert np.all(np.abs(got - edges) <= 1.0)
    e1 = np.array([d["scan_e1_x"], d["scan_e1_y"], d["scan_e1_z"]])
    assert abs(abs(e1 @ rot[:, 0]) - 1) < 1e-2  # long axis recovered
    # the multisphere lies inside the box: its extents cannot exceed the edges (+1 voxel)
    assert np.all(np.array([d["a_ms"], d["b_ms"], d["c_ms"]]) <= edges + 1.0)


def test_no_sphere_outside_irregular_grain(gravel_sh_dir):
    from lbmdem.templates.sh import read_sh_file

    g = read_sh_file(gravel_sh_dir / "IN-coarse-anm-00013.dat").voxelise(50).padded()
    fit = greedy_spheres(g.mask, n_spheres=20)
    assert len(fit.radii) == 20
    assert_inside(g.mask, fit)
    # coverage is submodular, so the greedy's gains (voxels newly covered by each sphere) never grow;
    # the lazy evaluation (stale gains are upper bounds, Minoux 1978) must give the same sequence
    assert np.all(np.diff(fit.gains) <= 0), fit.gains
    assert (fit.covered & ~g.mask).sum() == 0
