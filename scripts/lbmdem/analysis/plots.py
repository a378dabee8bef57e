"""Figures of the experiments (matplotlib Agg; every figure saved as PNG and PDF).

Each function takes already-reduced data, writes ``<stem>.png`` and
``<stem>.pdf`` and returns the two paths.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from lbmdem.analysis.flume import TransportFit, transport_law  # noqa: E402
from lbmdem.analysis.orientation import AXIS_NAMES, REGIMES, OrientationPDFs  # noqa: E402
from lbmdem.analysis.repose import ReposeResult  # noqa: E402

F = NDArray[np.float64]
REGIME_COLORS = {"bed": "tab:pink", "dense": "tab:blue", "dilute": "tab:orange"}


def _save(fig: "plt.Figure", stem: str | Path) -> list[Path]:
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in ("png", "pdf"):
        p = stem.with_suffix(f".{ext}")
        fig.savefig(p, dpi=150, bbox_inches="tight")
        out.append(p)
    plt.close(fig)
    return out


def plot_repose_profile(r: F, z: F, res: ReposeResult, stem: str | Path, paper_angle: float | None = 37.0) -> list[Path]:
    """Sphere radial distance vs height with the fitted flank (paper Fig. 2b)."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(np.asarray(r) * 100, (np.asarray(z) - res.base) * 100, ".", ms=1.5, color="0.5", label="constituent spheres")
    ax.plot(res.r_surface * 100, (res.z_surface - res.base) * 100, "-", color="k", lw=0.8, label="upper envelope")
    rr = np.linspace(0, res.r_surface.max() if res.r_surface.size else np.max(r), 50)
    a, b = res.slope_line
    zz = a + b * rr
    ok = (zz >= res.fit_range[0]) & (zz <= res.fit_range[1])
    ax.plot(rr[ok] * 100, (zz[ok] - res.base) * 100, "r-", lw=2,
            label=f"fit {res.angle_deg:.1f} $\\pm$ {res.stderr_deg:.1f}$^\\circ$")
    if paper_angle is not None:
        ax.set_title(f"angle of repose (paper: {paper_angle:g}$^\\circ$ simulated, 38$^\\circ$ measured)")
    ax.set_xlabel("radial distance from the pile axis r (cm)")
    ax.set_ylabel("height above the table z (cm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    return _save(fig, stem)


def plot_settling_curves(curves: Mapping[str, tuple[F, F]], stem: str | Path, w_ref: float | None = 0.286) -> list[Path]:
    """Height vs time of settling grains (paper Fig. 3); curves: label -> (t, z)."""
    fig, ax = plt.subplots(figsize=(5, 4))
    for lab, (t, z) in curves.items():
        ax.plot(t, np.asarray(z) * 100, label=lab)
    if w_ref is not None and curves:
        t0 = max(float(np.max(t)) for t, _ in curves.values())
        z0 = max(float(np.max(z)) for _, z in curves.values())
        tt = np.linspace(0, t0, 10)
        ax.plot(tt, (z0 - w_ref * tt) * 100, "--", color="0.5", label=f"{w_ref} m/s")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("height z (cm)")
    ax.legend(fontsize=7)
    return _save(fig, stem)


def plot_settling_vs(x: Sequence[float], ws: Sequence[float], err: Sequence[float] | None, stem: str | Path,
                     xlabel: str, paper: Sequence[float] | None = None, target: float | None = 0.286,
                     target_label: str = "experiments",
                     xlog: bool = False) -> list[Path]:
    """Mean settling velocity vs resolution or vs Sk (paper Tables 2, 3)."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.errorbar(x, ws, yerr=err, fmt="o-", capsize=3, label="this work")
    if paper is not None:
        ax.plot(x[: len(paper)], paper, "s--", mfc="none", label="Zhang et al. 2023")
    if target is not None:
        ax.axhline(target, color="0.4", ls=":", label=f"{target_label} {target:.3f} m/s")
    if xlog:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean settling velocity $w_s$ (m/s)")
    ax.legend(fontsize=8)
    return _save(fig, stem)


def plot_transport(series: Mapping[str, tuple[F, F]], stem: str | Path, sphere_fit: TransportFit | None = None,
                   xlabel: str = r"Shields number $\tau^*$ (-)") -> list[Path]:
    """q* vs tau* (or vs tau* C*/mu*) with the sphere reference curve (paper Fig. 5)."""
    fig, ax = plt.subplots(figsize=(5, 4))
    xmax = 0.0
    for lab, (x, q) in series.items():
        ax.plot(x, q, "o", label=lab)
        xmax = max(xmax, float(np.max(x)))
    if sphere_fit is not None:
        xx = np.linspace(sphere_fit.tau_co, max(xmax, sphere_fit.tau_co) * 1.1 + 1e-6, 200)
        ax.plot(xx, transport_law(xx, sphere_fit.alpha_o, sphere_fit.tau_co), "r-",
                label=rf"spheres: {sphere_fit.alpha_o:.1f}$(x-{sphere_fit.tau_co:.3f})^{{3/2}}$")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(r"Einstein number $q^*$ (-)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return _save(fig, stem)


def plot_orientation_pdfs(p: OrientationPDFs, stem: str | Path) -> list[Path]:
    """3 x 3 panels of the PDFs of |e_i . axis| per regime, with the uniform line (paper Fig. 6c, d)."""
    fig, axs = plt.subplots(3, 3, figsize=(9, 8), sharex=True, sharey=True)
    c = 0.5 * (p.edges[1:] + p.edges[:-1])
    for i in range(3):
        for j in range(3):
            ax = axs[i, j]
            for name in REGIMES:
                if p.counts[name]:
                    ax.step(c, p.pdf[name][i, j], where="mid", color=REGIME_COLORS[name],
                            label=f"{name} (n={p.counts[name]})")
            ax.axhline(1.0, color="g", ls="--", lw=1)
            ax.set_title(rf"$|e_{i + 1}\cdot\hat{{{AXIS_NAMES[j]}}}|$", fontsize=9)
            if i == 2:
                ax.set_xlabel(rf"$|e_{i + 1}\cdot\hat{{{AXIS_NAMES[j]}}}|$ (-)")
            if j == 0:
                ax.set_ylabel("PDF (-)")
    axs[0, 0].legend(fontsize=7)
    return _save(fig, stem)


def plot_timelapse(t: F, z_rel: F, stem: str | Path, d_o: float, profile: tuple[F, F] | None = None) -> list[Path]:
    """Time-lapse of grain elevations above the bed with the mean fluid velocity profile (paper Fig. 6b).

    t (nt,), z_rel (nt, n) elevations relative to the bed surface (m);
    profile (z_rel, u) in m and m/s.
    """
    fig, ax = plt.subplots(figsize=(7, 4))
    tt = np.broadcast_to(np.asarray(t)[:, None], np.shape(z_rel))
    ax.plot(tt.ravel(), np.asarray(z_rel).ravel() * 1e3, ",", color="k", alpha=0.3)
    ax.axhspan(ax.get_ylim()[0], 0, color=REGIME_COLORS["bed"], alpha=0.2, label="bed")
    ax.axhspan(0, 1.5 * d_o * 1e3, color=REGIME_COLORS["dense"], alpha=0.2, label="dense")
    ax.axhspan(1.5 * d_o * 1e3, ax.get_ylim()[1], color=REGIME_COLORS["dilute"], alpha=0.2, label="dilute")
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("elevation above the bed surface z (mm)")
    if profile is not None:
        ax2 = ax.twiny()
        ax2.plot(profile[1], np.asarray(profile[0]) * 1e3, "r-", lw=2)
        ax2.set_xlabel("mean fluid velocity u (m/s)", color="r")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, stem)


def plot_series(x: F, ys: Mapping[str, F], stem: str | Path, xlabel: str, ylabel: str) -> list[Path]:
    """Generic line plot (e.g. flux vs time)."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for lab, y in ys.items():
        ax.plot(x, y, label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    return _save(fig, stem)
