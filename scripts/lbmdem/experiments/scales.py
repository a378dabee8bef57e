"""Parameters of each experiment at the two scales.

``paper``: Zhang et al. 2023 sections 2.3 and 3.1-3.3 exactly.
``quick``: the same physics shrunk to run in minutes on a laptop (fewer
grains, smaller boxes, coarser lattice, shorter times); see docs/experiments.md
for what each reduction does to the numbers.
"""

from __future__ import annotations

import math
from typing import Any

SCALES: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {
        "repose": {"n_grains": 1800, "table_radius": 0.06, "max_uses": 3, "pour_time": 18.0, "settle_time": 2.0,
                   "n_stages": 12, "n_templates": 627},
        "settling": {"box": (0.03, 0.03, 0.18), "release_height": 0.16, "dx0": 0.5e-3,
                     "resolutions": (0.5e-3, 0.25e-3, 0.1e-3), "resolution_grains": 34,
                     "sk_values": (0.0, 0.3, 0.55, 0.7, 0.8), "sk_grains": 480, "sim_time": 0.8, "u_max": 0.45,
                     "bulk_tau": 1.0, "mass_conserving": True},
        "flume": {"n_grains": 1000, "L": 0.12, "W": 10.5e-3, "H": 0.15, "dx": 0.5e-3, "sim_time": 40.0,
                  "t_average_from": 10.0, "max_uses": 2, "sk": 0.70, "slopes": (0.03, 0.035, 0.04, 0.045, 0.05, 0.06),
                  # u_max at S = u_max_slope, scaled by Chezy's U ~ sqrt(S) (flume_u_max): the shipped deck at
                  # u_max 0.5 ma 0.15 met 1.31 m/s (Mach 0.36) by t = 1.15 s, 3x its plane-averaged speed; at 1.2,
                  # ma 0.2 the guard's Mach 0.3 is 1.83 m/s (docs/experiments.md, "Flow speed and Mach number")
                  "u_max": 1.2, "u_max_slope": 0.05, "mach": 0.2, "cs": 0.17, "bulk_tau": 1.0,
                  # the links' excess mass off the whole fluid: "yes" (each link node) pumped a bed pore node
                  # up to the Mach guard at t = 1.0 s (docs/coupling.md, "Limitations")
                  "mass_conserving": "global",
                  # single-precision populations: bed shear stress and velocity equal to double to 2e-5 from
                  # tau 0.523 to 0.5008, the same stability limits (docs/accuracy_map.md, "Precision")
                  "precision": "single",
                  "sphere_diameter": 4.0e-3,
                  "sphere_rho": 2500.0},
    },
    "medium": {  # repose only: a pile ~5 grains high (500 grains), ~40 min on one core
        "repose": {"n_grains": 500, "table_radius": 0.03, "max_uses": 3, "pour_time": 5.0, "settle_time": 1.0,
                   "n_stages": 10, "n_templates": 167},
    },
    "quick": {
        "repose": {"n_grains": 141, "table_radius": 0.018, "max_uses": 3, "pour_time": 3.0, "settle_time": 0.7,
                   "n_stages": 8, "n_templates": 70},
        "settling": {"box": (0.025, 0.025, 0.06), "release_height": 0.05, "dx0": 0.5e-3,
                     "resolutions": (1.0e-3, 0.5e-3), "resolution_grains": 2,
                     "sk_values": (0.0, 0.35, 0.7), "sk_grains": 3, "sim_time": 0.18, "u_max": 0.45,
                     "bulk_tau": 1.0, "mass_conserving": True},
        "flume": {"n_grains": 120, "L": 0.042, "W": 10.5e-3, "H": 0.06, "dx": 0.5e-3, "sim_time": 2.0,
                  "t_average_from": 1.0, "max_uses": 2, "sk": 0.70, "slopes": (0.06, 0.08, 0.10),
                  "u_max": 1.0, "mach": 0.15, "cs": 0.17, "bulk_tau": 1.0, "mass_conserving": "global",
                  "precision": "single",
                  "sphere_diameter": 4.0e-3,
                  "sphere_rho": 2500.0},
    },
}

# Glass spheres of the repose ``--spheres`` pile (mu_o of eq. 4): the same spheres as the glass-sphere flume,
# read from its paper entry so the numbers live in one place.
GLASS_SPHERES: dict[str, float] = {k: SCALES["paper"]["flume"][k] for k in ("sphere_diameter", "sphere_rho")}
for _entries in SCALES.values():
    _entries["repose"].update(GLASS_SPHERES)


def flume_u_max(p: dict[str, Any], slope: float) -> float:
    """The flume's u_max [m/s] at this slope: the scale's ``u_max``, scaled by Chezy's U = C sqrt(R_h S)
    from ``u_max_slope`` where the scale gives one (the paper flume, rounded to 0.01 m/s), else the scale's
    value as it is."""
    ref = p.get("u_max_slope")
    return round(float(p["u_max"]) * math.sqrt(slope / float(ref)), 2) if ref else float(p["u_max"])


def params(scale: str, experiment: str) -> dict[str, Any]:
    try:
        return dict(SCALES[scale][experiment])
    except KeyError:
        raise KeyError(f"unknown scale/experiment {scale}/{experiment} (scales: {', '.join(SCALES)})") from None


def scale_of(meta: dict[str, Any], experiment: str) -> str | None:
    """The scale a deck was written at (its deck.json meta: the same box and simulated time), or None."""
    for name, exps in SCALES.items():
        p = exps.get(experiment)
        if p is not None and all(k in meta and abs(float(meta[k]) - float(p[k])) <= 1e-9 * max(1.0, abs(float(p[k])))
                                 for k in ("L", "H", "sim_time")):
            return name
    return None
