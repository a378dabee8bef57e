"""Flume transport: flux, bed surface, bed shear stress and the shape-corrected relation.

Paper (Zhang et al. 2023) equations:
  (1) q* = q_s / (d sqrt(R g d)),  R = (rho_s - rho_f)/rho_f
  (2) tau* = tau_b / ((rho_s - rho_f) g d)
  (3) C* = C_D,settle S_f / C_o                     (see settling.py)
  (4) mu* = (mu_s - S)/(mu_o - S),  mu = tan(repose angle)
  (5) q* = alpha_o (tau* C*/mu* - tau*_co)^{3/2}
  (6) q_s = sum_i Vol_i V_i,x / (L W)               (DEM volume, not shrunk)
  (7) tau_b = 2.41 rho_f g S H W / (2H + W)
The bed surface is the elevation of the highest stationary grain, a grain being
stationary when it moves less than d_o/300 within a sliding 1.5 s window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import curve_fit

F = NDArray[np.float64]
G = 9.81


def sediment_flux(volume: F, vx: F, L: float, W: float) -> F:
    """Eq. 6, q_s = sum_i Vol_i V_i,x / (L W) (m^2/s).  Arrays (..., n_grains); sums the last axis."""
    return np.sum(np.asarray(volume, float) * np.asarray(vx, float), axis=-1) / (L * W)


def time_average(t: F, q: F, t_start: float | None = None, n_blocks: int = 10) -> tuple[float, float]:
    """Mean of a time series from t_start on, with a block-averaging standard error."""
    t = np.asarray(t, float)
    q = np.asarray(q, float)
    m = t >= (t_start if t_start is not None else t[0])
    qq = q[m]
    if qq.size == 0:
        raise ValueError("no samples after t_start")
    nb = max(min(n_blocks, qq.size // 2), 1)
    blocks = np.array([b.mean() for b in np.array_split(qq, nb)])
    se = float(np.std(blocks, ddof=1) / np.sqrt(nb)) if nb > 1 else float("nan")
    return float(qq.mean()), se


def stationary_mask(t: F, pos: F, threshold: float, window: float = 1.5) -> F:
    """stationary[k, i]: grain i moves less than ``threshold`` in the window [t_k, t_k + window].

    pos: (nt, n, 3) or (nt, n) (elevation only).  "Moves" is the largest
    distance from its position at t_k within the window.  Windows running past
    the end of the record are False.
    """
    t = np.asarray(t, float)
    p = np.asarray(pos, float)
    if p.ndim == 2:
        p = p[..., None]
    nt = t.size
    out = np.zeros(p.shape[:2], bool)
    j_end = np.searchsorted(t, t + window - 1e-12 * max(window, 1.0), side="left")
    for k in range(nt):
        j = j_end[k]
        if j >= nt and t[-1] < t[k] + window - 1e-9:
            continue
        seg = p[k:min(j, nt - 1) + 1]
        d = np.sqrt(((seg - p[k][None]) ** 2).sum(-1)).max(0)
        out[k] = d < threshold
    return out


@dataclass
class BedSurface:
    z_bed: float  # elevation of the highest stationary grain over the whole period (m)
    z_bed_t: F  # per-window bed elevation (NaN where no grain is stationary)
    stationary: NDArray[np.bool_]  # (nt, n)


def bed_surface(t: F, pos: F, d_o: float, window: float = 1.5, frac: float = 1.0 / 300.0) -> BedSurface:
    """Highest stationary grain (paper 3.3): pos (nt, n, 3) centroids, z = pos[..., 2]."""
    p = np.asarray(pos, float)
    z = p[..., 2] if p.ndim == 3 else p
    st = stationary_mask(t, p, frac * d_o, window)
    zz = np.where(st, z, -np.inf)
    zt = zz.max(axis=1)
    zt[~np.isfinite(zt)] = np.nan
    if not np.isfinite(zt).any():
        raise ValueError("no grain is stationary in any window: bed surface undefined")
    return BedSurface(float(np.nanmax(zt)), zt, st)


def solid_fraction_profile(centroids: F, volume: F, L: float, W: float, z_edges: F) -> F:
    """Time-mean solid volume fraction phi(z) at the centres of ``z_edges``.

    Each grain counts as its volume-equivalent sphere (radius from ``volume``)
    at its centroid, sliced by the horizontal planes: slice area
    pi (r^2 - (z - z_c)^2).  centroids (nt, n, 3) or (nt, n) elevations.
    """
    c = np.asarray(centroids, float)
    zc = c[..., 2] if c.ndim == 3 else c
    r = (3.0 * np.asarray(volume, float) / (4.0 * np.pi)) ** (1.0 / 3.0)
    zm = 0.5 * (np.asarray(z_edges, float)[1:] + np.asarray(z_edges, float)[:-1])
    area = np.clip(r[None, :, None] ** 2 - (zm[None, None, :] - zc[..., None]) ** 2, 0.0, None) * np.pi
    return area.sum(axis=1).mean(axis=0) / (L * W)


def bed_surface_from_concentration(centroids: F, volume: F, L: float, W: float, d_o: float) -> float:
    """Bed surface of a fully mobile bed (no grain passes the stationary test).

    The elevation at which the time-mean solid fraction phi(z) falls to half
    its bed value (its maximum, smoothed over d_o/2), minus r/sqrt(2): for a
    flat top layer of spheres of radius r the half-value plane lies r/sqrt(2)
    above their centres, so the result matches the paper's convention (the
    centroid of the highest stationary grain) where both apply.
    """
    c = np.asarray(centroids, float)
    zc = c[..., 2] if c.ndim == 3 else c
    dz = d_o / 20.0
    edges = np.arange(zc.min() - d_o, zc.max() + d_o + dz, dz)
    phi = solid_fraction_profile(c, volume, L, W, edges)
    k = max(int(round(0.5 * d_o / dz)), 1)
    smooth = np.convolve(phi, np.ones(k) / k, mode="same")
    half = 0.5 * smooth.max()
    zm = 0.5 * (edges[1:] + edges[:-1])
    top = int(np.nonzero(smooth >= half)[0].max())
    if top + 1 >= zm.size:
        return float(zm[top])
    # linear interpolation of the crossing between bins top and top + 1
    z_half = zm[top] + (smooth[top] - half) / (smooth[top] - smooth[top + 1]) * dz
    r = float(np.mean((3.0 * np.asarray(volume, float) / (4.0 * np.pi)) ** (1.0 / 3.0)))
    return float(z_half - r / np.sqrt(2.0))


def water_depth(z_top: float, z_bed: float) -> float:
    """H: flow depth above the bed surface (the domain's free-slip lid stands for the free surface)."""
    if z_top <= z_bed:
        raise ValueError(f"lid at {z_top} is not above the bed surface {z_bed}")
    return float(z_top - z_bed)


def bed_shear_stress(S: float | F, H: float | F, W: float, rho_f: float = 1000.0, g: float = G,
                     wall_factor: float = 2.41) -> F:
    """Eq. 7, tau_b = 2.41 rho_f g S H W / (2H + W) (Pa)."""
    H = np.asarray(H, float)
    return wall_factor * rho_f * g * np.asarray(S, float) * H * W / (2 * H + W)


@dataclass
class StressBudget:
    """The clear water's momentum budget above the bed surface (time means over the profiles)."""
    tau_b: float            # Pa: (drive of the water above the bed - force of the faces above it) / (L W)
    tau_b_err: float        # Pa, standard error over the profiles
    drive_above: float      # N: rho g sin(theta) x fluid volume above the bed surface
    faces_above: float      # N: the wall faces' x-force in the layers above it
    drive_below: float      # N
    faces_below: float      # N
    bed_fraction: float     # tau_b L W / drive_above: the share of the clear water's drive the bed takes
    n_profiles: int
    momentum_rate: float = 0.0  # N: d/dt of the x-momentum above the surface (fitted; 0 without times)


def bed_stress_budget(blocks: list[F], z_bed: float, S: float, dx: float, L: float, W: float,
                      rho_f: float = 1000.0, g: float = G, times: F | None = None) -> StressBudget:
    """Bed shear stress from the fluid's momentum budget (no wall-correction factor).

    ``blocks``: rows ``index z ux uy uz rho fluid_nodes wall_fx wall_fy wall_fz`` of fix lbm/fluid's
    ``profile N file z`` output (wall_f*: the fluid's force on the box's wall faces in the layer, N).
    The fluid is driven by the body force rho g sin(theta) per unit volume; in the time mean the
    water above the bed surface gives its drive to the side walls and the lid there and, through
    the bed surface, to the bed: tau_b = (drive above - faces above) / (L W), S = tan(theta).
    Grains above the surface (in transport) count as part of the bed. With ``times`` (s, one per
    block), the column's momentum change is taken off too: rho dx^3 sum(u_x fluid_nodes) above the
    surface, its slope fitted over the blocks (a flow still speeding up gives part of its drive to
    its own acceleration, not to the bed); without it, the window is taken as steady.
    """
    sin_t = S / np.sqrt(1.0 + S * S)
    taus, da, fa, db, fb, mom, tt = [], [], [], [], [], [], []
    for k, rows in enumerate(blocks):
        rows = np.asarray(rows, float)
        if rows.ndim != 2 or rows.shape[1] < 10 or not np.all(np.isfinite(rows[:, 7])):
            continue
        above = rows[:, 1] > z_bed
        drive = rho_f * g * sin_t * dx ** 3 * rows[:, 6]
        da.append(float(drive[above].sum()))
        fa.append(float(rows[above, 7].sum()))
        db.append(float(drive[~above].sum()))
        fb.append(float(rows[~above, 7].sum()))
        mom.append(float(rho_f * dx ** 3 * np.sum(rows[above, 2] * rows[above, 6])))
        tt.append(float(times[k]) if times is not None else 0.0)
        taus.append((da[-1] - fa[-1]) / (L * W))
    if not taus:
        raise ValueError("no profile carries the wall faces' force (fix lbm/fluid before 2026-12-24)")
    t = np.array(taus)
    dpdt = float(np.polyfit(tt, mom, 1)[0]) if times is not None and len(set(tt)) > 1 else 0.0
    t = t - dpdt / (L * W)
    err = float(t.std(ddof=1) / np.sqrt(t.size)) if t.size > 1 else float("nan")
    tau = float(t.mean())
    return StressBudget(tau, err, float(np.mean(da)), float(np.mean(fa)), float(np.mean(db)), float(np.mean(fb)),
                        tau * L * W / float(np.mean(da)), int(t.size), dpdt)


def shields(tau_b: float | F, d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, g: float = G) -> F:
    """Eq. 2, tau* = tau_b / ((rho_s - rho_f) g d)."""
    return np.asarray(tau_b, float) / ((rho_s - rho_f) * g * d)


def einstein(q_s: float | F, d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, g: float = G) -> F:
    """Eq. 1, q* = q_s / (d sqrt(R g d))."""
    R = (rho_s - rho_f) / rho_f
    return np.asarray(q_s, float) / (d * np.sqrt(R * g * d))


def friction_from_repose(angle_deg: float | F) -> F:
    """mu = tan(repose angle)."""
    return np.tan(np.radians(np.asarray(angle_deg, float)))


def mu_star(mu_s: float | F, mu_o: float | F, S: float | F) -> F:
    """Eq. 4, mu* = (mu_s - S)/(mu_o - S)."""
    return (np.asarray(mu_s, float) - S) / (np.asarray(mu_o, float) - S)


def transport_law(x: F, alpha_o: float, tau_co: float, exponent: float = 1.5) -> F:
    """Eq. 5 (x = tau* C*/mu*; for spheres C* = mu* = 1): alpha_o max(x - tau_co, 0)^1.5."""
    return alpha_o * np.clip(np.asarray(x, float) - tau_co, 0.0, None) ** exponent


@dataclass
class TransportFit:
    alpha_o: float
    tau_co: float
    alpha_err: float
    tau_err: float
    exponent: float
    n: int

    def summary(self) -> str:
        return (f"q* = {self.alpha_o:.2f}(+/-{self.alpha_err:.2f}) (x - {self.tau_co:.4f}(+/-{self.tau_err:.4f}))"
                f"^{self.exponent:g}  ({self.n} points)")


def fit_transport_law(tau: F, q: F, exponent: float = 1.5, p0: tuple[float, float] | None = None) -> TransportFit:
    """Least-squares alpha_o, tau*_co of eq. 5 with a fixed exponent.

    The fit is done on q*^(1/exponent) = alpha^(1/exponent) (tau - tau_c), a
    straight line in tau (points with q* > 0), then refined by a nonlinear fit
    in q* itself.
    """
    tau = np.asarray(tau, float)
    q = np.asarray(q, float)
    m = q > 0
    if m.sum() < 2:
        raise ValueError("need two or more points with q* > 0")
    y = q[m] ** (1.0 / exponent)
    b, a = np.polyfit(tau[m], y, 1)
    if b <= 0:
        raise ValueError("q* does not increase with tau*")
    alpha0, tc0 = b**exponent, -a / b
    if p0 is not None:
        alpha0, tc0 = p0
    f = lambda x, al, tc: transport_law(x, al, tc, exponent)  # noqa: E731
    try:
        popt, pcov = curve_fit(f, tau[m], q[m], p0=(alpha0, tc0), maxfev=20000)
        err = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(2, np.nan)
    except RuntimeError:
        popt, err = np.array([alpha0, tc0]), np.full(2, np.nan)
    return TransportFit(float(popt[0]), float(popt[1]), float(err[0]), float(err[1]), exponent, int(m.sum()))


def collapse(tau: F, c_star: float | F, mu_s: float | F) -> F:
    """Abscissa of eq. 5: tau* C*/mu*."""
    return np.asarray(tau, float) * np.asarray(c_star, float) / np.asarray(mu_s, float)


@dataclass
class FlumePoint:
    """One flume run reduced to the paper's dimensionless numbers."""

    S: float
    H: float
    z_bed: float
    q_s: float
    q_s_err: float
    tau_b: float
    tau_star: float
    q_star: float
    q_star_err: float
    bed_method: str = "stationary"  # "stationary" (paper 3.3) or "concentration" (fully mobile bed)


def reduce_flume_run(t: F, volume: F, vx: F, centroids: F, S: float, L: float, W: float, z_top: float,
                     d: float, d_o_bed: float | None = None, t_average_from: float = 10.0,
                     rho_s: float = 2471.0, rho_f: float = 1000.0, g: float = G,
                     window: float = 1.5) -> FlumePoint:
    """q_s, bed surface, H, tau_b, tau*, q* from per-frame body data of one run.

    t: (nt,); volume (n,); vx (nt, n); centroids (nt, n, 3).  Averages from
    t_average_from (the paper: last 30 s of 40 s, i.e. 10 s).
    """
    q = sediment_flux(volume[None, :], vx, L, W)
    qm, qe = time_average(t, q, t_average_from)
    m = np.asarray(t) >= t_average_from
    method = "stationary"
    try:
        z_bed = bed_surface(np.asarray(t)[m], np.asarray(centroids)[m], d_o_bed or d, window).z_bed
    except ValueError:  # every grain moves (e.g. spheres far above threshold): half-concentration level
        z_bed = bed_surface_from_concentration(np.asarray(centroids)[m], volume, L, W, d_o_bed or d)
        method = "concentration"
    H = water_depth(z_top, z_bed)
    tb = float(bed_shear_stress(S, H, W, rho_f, g))
    ts = float(shields(tb, d, rho_s, rho_f, g))
    qs = float(einstein(qm, d, rho_s, rho_f, g))
    qse = float(einstein(qe, d, rho_s, rho_f, g))
    return FlumePoint(S, H, z_bed, qm, qe, tb, ts, qs, qse, method)
