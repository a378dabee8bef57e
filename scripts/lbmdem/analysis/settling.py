"""Settling in still water: terminal velocity from z(t) and drag coefficients.

Terminal velocity: the local velocity -dz/dt (central differences, lightly
smoothed) is compared with that of the late part of the record; the terminal
regime starts at the first time after which it stays within ``tol`` of the
late value.  A straight line z = z0 - w_s t is fitted there (excluding the last
``bottom_margin`` above the floor, where the wall slows the grain) and the fit's
standard error is the uncertainty.

Drag coefficients (paper eq. 3, Deal et al. 2023):
  C_D,settle = 4 (rho_s - rho_f) g d_o / (3 rho_f w_s^2),
  C_o the same with the settling velocity w_o of the volume-equivalent sphere,
  C* = C_D,settle S_f / C_o.
w_o defaults to the Dietrich (1982) fit for smooth spheres (CSF = 1,
Powers = 6), which reproduces the paper's w_o = 0.436 m/s for d = 4.1 mm,
rho_s = 2471 kg/m^3 in water (nu = 1e-6 m^2/s), hence C_o = 0.42.  Alternatives:
Ferguson & Church (2004) with C1 = 18, C2 = 0.4 (smooth spheres), and the
Clift-Gauvin (1970) drag law (valid to Re ~ 3e5) solved for the velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

F = NDArray[np.float64]
G = 9.81


@dataclass
class TerminalFit:
    w_s: float  # terminal settling velocity (m/s, positive downwards)
    stderr: float
    t_start: float  # start of the terminal regime (s)
    t_end: float
    n_points: int
    reached: bool  # False when the record never settles within tol

    def summary(self) -> str:
        flag = "" if self.reached else " (terminal regime NOT reached)"
        return f"w_s = {self.w_s:.4f} +/- {self.stderr:.4f} m/s over t = {self.t_start:.3f}..{self.t_end:.3f} s{flag}"


def local_velocity(t: F, z: F, smooth: int = 3) -> F:
    """-dz/dt by central differences, then a moving average over ``smooth`` samples."""
    v = -np.gradient(np.asarray(z, float), np.asarray(t, float))
    if smooth > 1 and v.size >= smooth:
        k = np.ones(smooth) / smooth
        v = np.convolve(np.pad(v, (smooth // 2, smooth - 1 - smooth // 2), mode="edge"), k, mode="valid")
    return v


def terminal_velocity(t: F, z: F, z_floor: float | None = None, bottom_margin: float = 0.0,
                      tol: float = 0.02, late_frac: float = 0.25, min_points: int = 5) -> TerminalFit:
    """Terminal settling velocity from a height-time record (see module doc).

    z_floor: floor elevation; samples with z < z_floor + bottom_margin are
    dropped (the grain has landed or is decelerated by the wall).
    """
    t = np.asarray(t, float)
    z = np.asarray(z, float)
    keep = np.ones_like(t, bool)
    if z_floor is not None:
        keep &= z >= z_floor + bottom_margin
        # stop at the first landing
        bad = np.nonzero(~keep)[0]
        if bad.size:
            keep[bad[0]:] = False
    t, z = t[keep], z[keep]
    if t.size < min_points:
        raise ValueError(f"only {t.size} samples above the floor: record too short")
    v = local_velocity(t, z)
    n_late = max(int(late_frac * t.size), min_points)
    v_late = float(np.median(v[-n_late:]))
    dev = np.abs(v - v_late) > tol * max(abs(v_late), 1e-12)
    if dev.any():
        last_bad = int(np.nonzero(dev)[0][-1])
        i0 = last_bad + 1
    else:
        i0 = 0
    reached = (t.size - i0) >= min_points
    if not reached:
        i0 = t.size - n_late
    tt, zz = t[i0:], z[i0:]
    A = np.column_stack([np.ones(tt.size), tt])
    coef, *_ = np.linalg.lstsq(A, zz, rcond=None)
    res = zz - A @ coef
    dof = max(tt.size - 2, 1)
    cov = (res @ res) / dof * np.linalg.inv(A.T @ A)
    return TerminalFit(float(-coef[1]), float(np.sqrt(cov[1, 1])), float(tt[0]), float(tt[-1]), int(tt.size),
                       bool(reached))


def exponential_approach(t: F, w: float, tau: float, z0: float = 0.0) -> F:
    """z(t) of a grain released from rest with v(t) = w (1 - exp(-t/tau)) (test reference)."""
    t = np.asarray(t, float)
    return z0 - w * (t - tau * (1.0 - np.exp(-t / tau)))


def drag_coefficient(w: F | float, d: F | float, rho_s: float = 2471.0, rho_f: float = 1000.0,
                     g: float = G) -> F:
    """C_D = 4 (rho_s - rho_f) g d / (3 rho_f w^2)."""
    w = np.asarray(w, float)
    return 4.0 * (rho_s - rho_f) * g * np.asarray(d, float) / (3.0 * rho_f * w**2)


def reynolds(w: F | float, d: F | float, nu: float = 1e-6) -> F:
    return np.asarray(w, float) * np.asarray(d, float) / nu


def dietrich_velocity(d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, nu: float = 1e-6,
                      g: float = G) -> float:
    """Settling velocity of a smooth sphere, Dietrich (1982) eq. 8 (CSF = 1, P = 6)."""
    return dietrich_natural_velocity(d, 1.0, 6.0, rho_s, rho_f, nu, g)


def dietrich_natural_velocity(d: float, csf: float, roundness: float = 3.5, rho_s: float = 2471.0,
                              rho_f: float = 1000.0, nu: float = 1e-6, g: float = G) -> float:
    """Settling velocity of a natural grain, Dietrich (1982) eqs. 8-10 (Water Resour. Res. 18, 1615).

    d: nominal (volume-equivalent) diameter; csf: Corey shape factor (0.2-1);
    roundness: Powers roundness P (2 angular .. 6 perfectly round; 3.5 typical
    of natural sediment, Dietrich's choice for natural grains).  CSF = 1, P = 6
    is the sphere curve (R2 = 0, R3 = 1 exactly).
    """
    if not 0.2 <= csf <= 1.0:
        raise ValueError(f"Corey shape factor {csf:g} outside Dietrich's (1982) range 0.2-1")
    if not 2.0 <= roundness <= 6.0:
        raise ValueError(f"Powers roundness {roundness:g} outside Dietrich's (1982) range 2-6")
    R = (rho_s - rho_f) / rho_f
    dstar = R * g * d**3 / nu**2
    if not 0.05 <= dstar <= 5e9:
        raise ValueError(f"D* = {dstar:.3g} outside the Dietrich (1982) fit range")
    x = np.log10(dstar)
    r1 = -3.76715 + 1.92944 * x - 0.09815 * x**2 - 0.00575 * x**3 + 0.00056 * x**4  # eq. 8, size
    r2 = (np.log10(1.0 - (1.0 - csf) / 0.85) - (1.0 - csf) ** 2.3 * np.tanh(x - 4.6)
          + 0.3 * (0.5 - csf) * (1.0 - csf) ** 2.0 * (x - 4.6))  # eq. 9, shape
    r3 = (0.65 - csf / 2.83 * np.tanh(x - 4.6)) ** (1.0 + (3.5 - roundness) / 2.5)  # eq. 10, roundness
    wstar = r3 * 10.0 ** (r1 + r2)
    return float((wstar * R * g * nu) ** (1.0 / 3.0))


def ferguson_church_velocity(d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, nu: float = 1e-6,
                             g: float = G, c1: float = 18.0, c2: float = 0.4) -> float:
    """Ferguson & Church (2004): w = R g d^2 / (C1 nu + sqrt(0.75 C2 R g d^3)); C2 = 0.4 smooth spheres."""
    R = (rho_s - rho_f) / rho_f
    return float(R * g * d**2 / (c1 * nu + np.sqrt(0.75 * c2 * R * g * d**3)))


def clift_gauvin_cd(re: float) -> float:
    """Sphere drag, Clift & Gauvin (1970); valid for Re < 3e5."""
    return float(24.0 / re * (1 + 0.15 * re**0.687) + 0.42 / (1 + 42500.0 * re**-1.16))


def clift_gauvin_velocity(d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, nu: float = 1e-6,
                          g: float = G) -> float:
    """Settling velocity with the Clift-Gauvin drag law (force balance solved by Brent's method)."""
    def f(w: float) -> float:
        return float(clift_gauvin_cd(w * d / nu) - drag_coefficient(w, d, rho_s, rho_f, g))
    return float(brentq(f, 1e-8, 50.0, xtol=1e-12))


SPHERE_VELOCITY = {
    "dietrich": dietrich_velocity,
    "ferguson-church": ferguson_church_velocity,
    "clift-gauvin": clift_gauvin_velocity,
}


def sphere_drag_coefficient(d: float, rho_s: float = 2471.0, rho_f: float = 1000.0, nu: float = 1e-6,
                            g: float = G, method: str = "dietrich") -> tuple[float, float]:
    """(C_o, w_o) of the volume-equivalent sphere of diameter d."""
    w_o = SPHERE_VELOCITY[method](d, rho_s, rho_f, nu, g)
    return float(drag_coefficient(w_o, d, rho_s, rho_f, g)), w_o


@dataclass
class DragSummary:
    w_s: float
    d_o: float
    S_f: float
    C_D_settle: float
    w_o: float
    C_o: float
    C_star: float
    Re: float
    method: str

    def summary(self) -> str:
        return (f"w_s = {self.w_s:.4f} m/s, d_o = {self.d_o * 1e3:.2f} mm, Re = {self.Re:.0f}, "
                f"C_D,settle = {self.C_D_settle:.3f}, w_o = {self.w_o:.3f} m/s, C_o = {self.C_o:.3f} "
                f"({self.method}), S_f = {self.S_f:.3f}, C* = {self.C_star:.3f}")


def c_star(w_s: float, d_o: float, S_f: float, rho_s: float = 2471.0, rho_f: float = 1000.0,
           nu: float = 1e-6, g: float = G, method: str = "dietrich") -> DragSummary:
    """C* = C_D,settle S_f / C_o (paper eq. 3) from a (mean) settling velocity."""
    cd = float(drag_coefficient(w_s, d_o, rho_s, rho_f, g))
    co, wo = sphere_drag_coefficient(d_o, rho_s, rho_f, nu, g, method)
    return DragSummary(float(w_s), float(d_o), float(S_f), cd, wo, co, cd * S_f / co,
                       float(reynolds(w_s, d_o, nu)), method)
