"""Repose, settling, drag, Sk calibration and flume reductions on synthetic data with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from lbmdem.analysis import calibration, flume, repose, settling


@pytest.mark.parametrize("angle", [30.0, 37.0, 45.0])
def test_repose_angle_of_noisy_cones(angle):
    x, y, z, r = repose.synthetic_cone(angle, noise=0.3e-3, apex_round=0.1, toe=6, seed=int(angle))
    res = repose.repose_angle(x + 0.01, y - 0.02, z + 0.005, r)  # off-centre, raised table
    assert res.angle_deg == pytest.approx(angle, abs=1.0)
    assert 0 < res.stderr_deg < 1.0
    assert res.sector_angles_deg.size == 8
    assert res.center == pytest.approx([0.01, -0.02], abs=3e-3)


def test_repose_angle_exact_cone_and_errors():
    x, y, z, r = repose.synthetic_cone(37.0, n=40000, seed=3)
    res = repose.repose_angle(x, y, z, r, center=(0.0, 0.0))
    assert res.angle_deg == pytest.approx(37.0, abs=0.5)
    with pytest.raises(ValueError):
        repose.repose_angle(np.zeros(3), np.zeros(3), np.zeros(3))


def test_terminal_velocity_from_exponential_approach():
    t = np.linspace(0, 0.6, 601)
    w, tau = 0.286, 0.03
    z = settling.exponential_approach(t, w, tau, z0=0.17)
    fit = settling.terminal_velocity(t, z, z_floor=0.0, bottom_margin=0.005)
    assert fit.reached
    assert fit.w_s == pytest.approx(w, rel=0.01)  # 2% tolerance on the local velocity
    assert fit.t_start == pytest.approx(-tau * np.log(0.02), rel=0.15)
    rng = np.random.default_rng(0)
    zn = z + rng.normal(scale=2e-5, size=z.size)
    fitn = settling.terminal_velocity(t, zn, tol=0.05)
    assert fitn.w_s == pytest.approx(w, rel=0.01) and fitn.stderr < 0.003


def test_terminal_velocity_not_reached_and_landing():
    t = np.linspace(0, 0.05, 51)
    fit = settling.terminal_velocity(t, settling.exponential_approach(t, 0.3, 0.5, 0.1), tol=0.001)
    assert not fit.reached
    # grain lands at z = 0.0 at t ~ 0.5 s: samples after are ignored
    t = np.linspace(0, 1.0, 1001)
    z = np.maximum(settling.exponential_approach(t, 0.2, 0.02, 0.1), 0.0)
    f2 = settling.terminal_velocity(t, z, z_floor=0.0, bottom_margin=0.004)
    assert f2.w_s == pytest.approx(0.2, rel=0.01) and f2.t_end < 0.5


def test_drag_coefficients_reproduce_paper_numbers():
    # paper 2.3: d_o = 4.1 mm, w_o = 0.436 m/s, C_o = 0.42
    co, wo = settling.sphere_drag_coefficient(4.1e-3)
    assert wo == pytest.approx(0.436, abs=0.002) and co == pytest.approx(0.42, abs=0.01)
    for m in ("ferguson-church", "clift-gauvin"):
        c2, w2 = settling.sphere_drag_coefficient(4.1e-3, method=m)
        assert w2 == pytest.approx(0.436, rel=0.08)
    cd = settling.drag_coefficient(0.3, 4e-3)  # 4 x 1.471 x 9.81 x 4e-3 / (3 x 0.3^2) = 0.23089 / 0.27
    assert cd == pytest.approx(0.85514, abs=1e-5)
    s = settling.c_star(0.286, 3.9e-3, 0.67)
    assert s.C_star == pytest.approx(s.C_D_settle * 0.67 / s.C_o)
    assert 1.2 < s.C_star < 1.7
    assert settling.clift_gauvin_cd(1e3) == pytest.approx(0.47, abs=0.03)


def test_sk_calibration_table_and_callable():
    rng = np.random.default_rng(1)
    n = 480
    base = rng.normal(0.25, 0.03, n)
    sk = np.array([0.0, 0.3, 0.55, 0.7, 0.85])
    ws = base[None, :] + 0.05 * sk[:, None] ** 2  # monotone, mean w_s(Sk) = 0.25 + 0.05 Sk^2
    mean0 = base.mean()
    target = mean0 + 0.05 * 0.7**2
    cal = calibration.calibrate_sk_table(sk, ws, target, n_boot=300)
    assert cal.sk == pytest.approx(0.70, abs=0.01)
    expected_se = base.std() / np.sqrt(n) / (2 * 0.05 * 0.7)  # delta method
    assert cal.stderr == pytest.approx(expected_se, rel=0.3)
    assert cal.ci95[0] < 0.70 < cal.ci95[1]
    cal2 = calibration.calibrate_sk_callable(lambda s: 0.25 + 0.05 * s**2, 0.25 + 0.05 * 0.49, (0.0, 0.9))
    assert cal2.sk == pytest.approx(0.7, abs=2e-3) and len(cal2.evaluations) < 20
    with pytest.raises(ValueError):
        calibration.calibrate_sk_callable(lambda s: 0.25, 0.3)
    with pytest.raises(ValueError):
        calibration.calibrate_sk_table(sk, ws, 1.0, n_boot=10)


def test_flux_of_known_value_and_time_average():
    vol = np.full(1000, 3e-8)
    vx = np.zeros((50, 1000))
    vx[:, :100] = 0.2  # 100 grains moving at 0.2 m/s
    q = flume.sediment_flux(vol[None, :], vx, 0.12, 0.0105)
    assert q == pytest.approx(np.full(50, 100 * 3e-8 * 0.2 / (0.12 * 0.0105)))
    m, se = flume.time_average(np.arange(50.0), q, t_start=10)
    assert m == pytest.approx(q[0])


def test_bed_surface_highest_stationary_grain():
    t = np.arange(0, 10, 0.05)
    n = 4
    pos = np.zeros((t.size, n, 3))
    pos[..., 2] = [0.01, 0.02, 0.03, 0.05]
    pos[:, 3, 0] = 0.1 * t  # highest grain moves: not stationary
    pos[:, 2, 0] = 1e-3 * np.sin(t)  # creeps by ~1 mm per 1.5 s > d_o/300
    d_o = 3.9e-3
    bs = flume.bed_surface(t, pos, d_o)
    assert bs.z_bed == pytest.approx(0.02)
    pos[:, 2, 0] = 1e-6 * np.sin(t)  # below the threshold: stationary
    assert flume.bed_surface(t, pos, d_o).z_bed == pytest.approx(0.03)


def test_bed_surface_of_a_fully_mobile_bed_from_concentration():
    """No grain stationary (the whole bed creeps): the half-concentration level,
    shifted by r/sqrt(2), gives the top layer's centroid elevation."""
    d = 4e-3
    r = d / 2
    L, W = 0.04, 0.008
    nx, ny, nz = 10, 2, 5
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = np.stack([(ii + 0.5) * d, (jj + 0.5) * d, r + kk * d], -1).reshape(-1, 3)
    z_top_c = r + (nz - 1) * d
    t = np.arange(0.0, 2.0, 0.01)
    rng = np.random.default_rng(3)
    cen = np.repeat(base[None], t.size, axis=0)
    cen[..., 0] += 1e-3 * t[:, None]  # creep: 1 mm/s, far above d/300 per window
    cen[..., 2] += 1e-5 * rng.normal(size=cen.shape[:2])
    vol = np.full(base.shape[0], np.pi / 6 * d**3)
    with pytest.raises(ValueError):
        flume.bed_surface(t, cen, d, window=0.3)
    z = flume.bed_surface_from_concentration(cen, vol, L, W, d)
    assert z == pytest.approx(z_top_c, abs=0.1 * d)
    # a few saltating grains above do not move it much
    salt = np.zeros((t.size, 4, 3))
    salt[..., 2] = z_top_c + 3 * d + 2 * d * np.sin(np.linspace(0, 20, t.size))[:, None]
    z2 = flume.bed_surface_from_concentration(np.concatenate([cen, salt], 1), np.concatenate([vol, vol[:4]]), L, W, d)
    assert z2 == pytest.approx(z_top_c, abs=0.15 * d)
    # reduce_flume_run falls back to it and says so
    vx = np.full((t.size, base.shape[0]), 1e-3)
    pt = flume.reduce_flume_run(t, vol, vx, cen, S=0.05, L=L, W=W, z_top=0.06, d=d, t_average_from=0.5, window=0.3)
    assert pt.bed_method == "concentration" and pt.z_bed == pytest.approx(z, abs=0.05 * d)


def test_shear_stress_dimensionless_numbers_and_mu_star():
    # numbers worked by hand from eqs. 1, 2, 4, 5 and 7 of the paper (g = 9.81, rho_s 2471, rho_f 1000):
    # flow depth H = 0.1 m over the bed, W = 10.5 mm, S = 0.05: hydraulic radius
    # H W / (2 H + W) = 1.05e-3 / 0.2105 = 4.98812e-3 m; x 2.41 x 1000 x 9.81 x 0.05 = 5.8965 Pa
    H, W, S = 0.1, 0.0105, 0.05
    tb = flume.bed_shear_stress(S, H, W)
    assert tb == pytest.approx(5.8965, abs=5e-4)
    d = 3.9e-3  # tau* = 5.8965 / (1471 x 9.81 x 3.9e-3) = 0.10477, between the paper's two runs (0.113, 0.147)
    assert flume.shields(tb, d) == pytest.approx(0.10477, abs=5e-5)
    # q* = 1e-5 / (3.9e-3 x sqrt(1.471 x 9.81 x 3.9e-3)) = 1e-5 / (3.9e-3 x 0.23725) = 0.010808
    assert flume.einstein(1e-5, d) == pytest.approx(0.010808, abs=2e-6)
    # mu* = (tan 37 - 0.05) / (tan 24 - 0.05) = (0.75355 - 0.05) / (0.44523 - 0.05) = 1.78012
    mu_s, mu_o = flume.friction_from_repose(37.0), flume.friction_from_repose(24.0)
    assert mu_s == pytest.approx(0.75355, abs=1e-5) and mu_o == pytest.approx(0.44523, abs=1e-5)
    assert flume.mu_star(mu_s, mu_o, S) == pytest.approx(1.78012, abs=1e-5)
    assert flume.collapse(0.1, 1.4, 1.8) == pytest.approx(0.077778, abs=1e-6)  # 0.1 x 1.4 / 1.8


def test_transport_fit_recovers_sphere_parameters():
    rng = np.random.default_rng(2)
    tau = np.linspace(0.06, 0.25, 12)
    q = flume.transport_law(tau, 5.7, 0.045) * (1 + 0.03 * rng.normal(size=tau.size))
    fit = flume.fit_transport_law(tau, q)
    assert fit.alpha_o == pytest.approx(5.7, rel=0.1) and fit.tau_co == pytest.approx(0.045, abs=0.005)
    assert fit.alpha_err > 0


def test_reduce_flume_run_end_to_end():
    t = np.arange(0, 40, 0.1)
    n = 50
    vol = np.full(n, 3e-8)
    vx = np.zeros((t.size, n))
    vx[:, 40:] = 0.1
    cen = np.zeros((t.size, n, 3))
    cen[..., 2] = np.linspace(0.0, 0.05, n)
    cen[:, 40:, 2] = 0.06
    cen[:, 40:, 0] = 0.1 * t[:, None]
    pt = flume.reduce_flume_run(t, vol, vx, cen, S=0.04, L=0.12, W=0.0105, z_top=0.15, d=3.9e-3)
    assert pt.z_bed == pytest.approx(0.05 * 39 / 49)
    assert pt.H == pytest.approx(0.15 - pt.z_bed)
    assert pt.q_s == pytest.approx(10 * 3e-8 * 0.1 / (0.12 * 0.0105))
    assert pt.tau_star == pytest.approx(float(flume.shields(flume.bed_shear_stress(0.04, pt.H, 0.0105), 3.9e-3)))


def test_dietrich_natural_grain_velocity():
    """Dietrich (1982) with shape and roundness: CSF = 1, P = 6 is exactly the sphere
    curve; flatter or more angular grains settle slower; for natural gravel (CSF ~ 0.65-0.72,
    P = 3.5) it agrees with the independent fit of Ferguson & Church (2004) for nominal
    diameters (C1 = 20, C2 = 1.1) within 6 %."""
    for d in (0.5e-3, 4.1e-3, 2e-2):
        assert settling.dietrich_natural_velocity(d, 1.0, 6.0) == settling.dietrich_velocity(d)
    w = [settling.dietrich_natural_velocity(4e-3, csf) for csf in (0.4, 0.55, 0.7, 0.85, 1.0)]
    assert np.all(np.diff(w) > 0)
    wp = [settling.dietrich_natural_velocity(4e-3, 0.7, p) for p in (2.0, 3.5, 6.0)]
    assert np.all(np.diff(wp) > 0)
    for d, csf in ((3.86e-3, 0.653), (4.67e-3, 0.724), (4.1e-3, 0.67), (8e-3, 0.7)):
        fc = settling.ferguson_church_velocity(d, c1=20.0, c2=1.1)
        assert settling.dietrich_natural_velocity(d, csf) == pytest.approx(fc, rel=0.06)
    with pytest.raises(ValueError, match="Corey"):
        settling.dietrich_natural_velocity(4e-3, 0.1)
    with pytest.raises(ValueError, match="roundness"):
        settling.dietrich_natural_velocity(4e-3, 0.7, 7.0)


def test_bed_stress_budget_of_a_known_column():
    """A column of 4 layers, bed surface between layers 1 and 2: the water above (2 x 10 fluid nodes)
    gets rho g sin(theta) dx^3 x 20 of drive, the walls there take 0.25 of it; so the bed takes
    tau_b = 0.75 drive / (L W). The layers below the surface (walls, pores) do not enter."""
    dx, L, W, S = 1e-3, 0.01, 0.004, 0.05
    sin_t = S / np.sqrt(1 + S * S)
    per_node = 1000.0 * 9.81 * sin_t * dx ** 3
    drive_above = per_node * 20
    blocks = []
    for noise in (-0.01, 0.01):  # two profiles, the walls' force fluctuating about its mean
        rows = np.zeros((4, 10))
        rows[:, 0] = np.arange(4)
        rows[:, 1] = (np.arange(4) + 0.5) * dx
        rows[:, 6] = [4, 6, 10, 10]
        rows[:, 7] = [5e-7, 1e-7, (0.125 + noise) * drive_above, (0.125 - noise) * drive_above]
        blocks.append(rows)
    sb = flume.bed_stress_budget(blocks, z_bed=2e-3, S=S, dx=dx, L=L, W=W)
    assert sb.n_profiles == 2
    assert sb.drive_above == pytest.approx(drive_above, rel=1e-12)
    assert sb.faces_above == pytest.approx(0.25 * drive_above, rel=1e-12)
    assert sb.tau_b == pytest.approx(0.75 * drive_above / (L * W), rel=1e-12)
    assert sb.bed_fraction == pytest.approx(0.75, rel=1e-12)
    assert sb.drive_below == pytest.approx(per_node * 10, rel=1e-12) and sb.faces_below == pytest.approx(6e-7)
    with pytest.raises(ValueError, match="wall faces"):
        flume.bed_stress_budget([b[:, :7] for b in blocks], 2e-3, S, dx, L, W)  # profiles before the columns
    # the same column speeding up: u_x above the surface rises by 0.01 m/s between the profiles, 0.5 s
    # apart, so 1000 dx^3 x 20 x 0.02 N of its drive goes to its own acceleration, not to the bed
    blocks[1][2:, 2] += 0.01
    sb = flume.bed_stress_budget(blocks, z_bed=2e-3, S=S, dx=dx, L=L, W=W, times=np.array([1.0, 1.5]))
    rate = 1000.0 * dx ** 3 * 20 * 0.01 / 0.5
    assert sb.momentum_rate == pytest.approx(rate, rel=1e-9)
    assert sb.tau_b == pytest.approx((0.75 * drive_above - rate) / (L * W), rel=1e-9)
