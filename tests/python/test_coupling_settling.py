"""Slow validation: a sphere settling from rest in a closed box of fluid
reaches the terminal velocity of the Schiller-Naumann drag correlation,
corrected for the side walls with the wall factor of Di Felice (1996),
at particle Reynolds numbers near 10 and 100 (fix lbm/couple + lbm/fluid +
nve/sphere, deck tests/decks/coupling/settle.in).

    C_D = 24/Re (1 + 0.15 Re^0.687)                    (Schiller & Naumann 1933)
    (rho_p - rho_f) V g = C_D 1/2 rho_f u^2 pi a^2     (terminal velocity u_inf)
    u_wall / u_inf = ((1 - l)/(1 - 0.33 l))^alpha,  l = d/W,
    alpha = (3.3 + 0.085 Re)/(1 + 0.1 Re)              (Di Felice 1996)

Run with:  pytest -m slow tests/python/test_coupling_settling.py
Results (and the resolutions) are recorded in docs/coupling.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from test_coupling_fix import COL, run_thermo, DECKS, settling_speed  # noqa: F401  (shared helpers)

import string

pytestmark = [pytest.mark.liggghts, pytest.mark.slow]


def schiller_naumann_terminal(d, rho_p, rho_f, nu, g=9.81):
    def balance(u):
        re = u * d / nu
        cd = 24.0 / re * (1.0 + 0.15 * re**0.687)
        return (rho_p - rho_f) * math.pi / 6 * d**3 * g - cd * 0.5 * rho_f * u**2 * math.pi * d**2 / 4

    return brentq(balance, 1e-8, 10.0)


def di_felice_wall_factor(d, width, re):
    lam = d / width
    alpha = (3.3 + 0.085 * re) / (1.0 + 0.1 * re)
    return ((1.0 - lam) / (1.0 - 0.33 * lam)) ** alpha


CASES = {
    # name: d [m], rho_p, nu [m^2/s], dx, dt_lbm, box (W x W x H) [m], z0, LBM steps
    # d = 6 dx, box 20 d x 20 d x 30 d (120 x 120 x 180 nodes), tau = 0.548, ~20 min on one core.
    # W/d = 20: Di Felice's factor (0.930) and the simulated box effect (+1.3 % from
    # W/d = 10 to 20) differ less than at W/d = 10 (docs/coupling.md, settling study)
    "Re10": dict(d=0.004, rho_p=1050.0, nu=1e-5, dx=0.004 / 6, dt_lbm=4e-4 * (0.004 / 6 / 5e-4) ** 2, W=0.08,
                 H=0.12, z0=0.12 - 1.25 * 0.004, steps=5000),
    # d = 12 dx, box 8 d x 8 d x 24 d (96 x 96 x 288 nodes), tau = 0.514
    "Re100": dict(d=0.006, rho_p=1015.5, nu=2e-6, dx=5e-4, dt_lbm=6e-4, W=0.048, H=0.144, z0=0.133, steps=4500),
}


# terminal speeds of the two-grid double-precision solver before in-place streaming (docs/coupling.md):
# both storage precisions of the in-place solver must stay within 0.5 % of them
TWO_GRID_U_SIM = {"Re10": 0.02420, "Re100": 0.03095}


def settle(exe, tmp_path, c, every=10, precision="double"):
    W, H, d = c["W"], c["H"], c["d"]
    subs = dict(boundary="f f f", commcut=str(2 * d), processors="* * *", box=f"0 {W} 0 {W} 0 {H}",
                skin=str(d / 4), timestep=str(c["dt_lbm"] / every), g="9.81",
                body=(f"create_atoms 1 single {W/2 + 0.1*c['dx']} {W/2 + 0.2*c['dx']} {c['z0']} units box\n"
                      f"set atom 1 diameter {d} density {c['rho_p']}"),
                fluid=(f"dx {c['dx']} nu {c['nu']} rho 1000 dt_lbm {c['dt_lbm']} boundary x noslip "
                       f"boundary y noslip boundary z noslip precision {precision}"),
                couple="shrink 0 buoyancy yes", integrate="fix nve all nve/sphere",
                track="variable vz equal vz[1]\nvariable zz equal z[1]", thermo_cols="v_zz v_vz",
                thermo=str(50 * every), run=str(c["steps"] * every))
    deck = tmp_path / "settle.in"
    deck.write_text(string.Template((DECKS / "settle.in").read_text()).substitute(subs))
    return run_thermo(exe, deck, timeout=4 * 3600)


@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("case", ["Re10", "Re100"], ids=["Re_10", "Re_100"])
def test_terminal_velocity_matches_schiller_naumann(liggghts_lbm, tmp_path, case, precision):
    c = CASES[case]
    t = settle(liggghts_lbm, tmp_path, c, precision=precision)
    n = len(t)
    # terminal speed: slope of z(t) over the last quarter (the instantaneous
    # velocity carries the node-conversion impulses)
    u_sim = settling_speed(t, 0.75, 1.0)
    u_inf = schiller_naumann_terminal(c["d"], c["rho_p"], 1000.0, c["nu"])
    re = u_sim * c["d"] / c["nu"]
    u_exp = u_inf * di_felice_wall_factor(c["d"], c["W"], re)
    err = u_sim / u_exp - 1.0
    print(f"[ RESULT ] settling {case}: d/dx={c['d']/c['dx']:.0f} W/d={c['W']/c['d']:.0f} Re={re:.1f} "
          f"u_sim={u_sim:.5g} u_SN={u_inf:.5g} u_SN*wall={u_exp:.5g} err={100*err:+.2f}%")
    # levelled off: third and fourth quarter within 2 %
    assert settling_speed(t, 0.5, 0.75) == pytest.approx(u_sim, rel=0.02)
    assert abs(err) < 0.05
    assert u_sim == pytest.approx(TWO_GRID_U_SIM[case], rel=0.005)
