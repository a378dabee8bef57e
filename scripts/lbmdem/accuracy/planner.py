"""The cheapest settings of the cost/accuracy map that meet a target error, as keyword lines to paste."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Sequence

from lbmdem.accuracy.settings import Settings
from lbmdem.experiments.scales import params

Record = dict[str, Any]

# the map scenes that stand for each kind of run the planner is asked about: a setting must meet the target
# in all of them. Settling: the three spheres (Re 2-30); the grain scene's velocity oscillates with the
# grain's wobble (period ~0.18 s, +-8 %), longer than its run resolves (docs/accuracy_map.md, "Limits").
PLAN_SCENES: dict[str, tuple[str, ...]] = {"settling": ("sphere_re2", "sphere_re10", "sphere_re30"),
                                           "flume": ("bed",)}
# u_max [m/s] of the printed lines unless the user gives one: the experiments' (scales.py)
DEFAULT_U_MAX = {k: float(params("paper", k)["u_max"]) for k in ("settling", "flume")}


@dataclass
class Plan:
    record: Record
    settings: Settings
    meets_target: bool
    user_core_hours: float | None  # cost of the user's run, when its box and duration were given

    def expected_error(self) -> float:
        return float(self.record["error"])


def candidates(records: Sequence[Record], scene: str | Sequence[str], d_dx: float | None = None) -> list[Record]:
    """Stable measured records of a scene (at one resolution if given); the reference run is left out, its
    error against itself says nothing. For several scenes: one combined record per setting measured in all of
    them, with the largest error and the largest cost of its runs (``errors``: per scene)."""
    if not isinstance(scene, str):
        return _combined(records, tuple(scene), d_dx)
    out = [r for r in records if r["scene"] == scene and r["stable"] and r.get("error") is not None
           and not r.get("is_reference", False)]
    if d_dx is not None:
        out = [r for r in out if abs(r["settings"]["d_dx"] - d_dx) < 1e-9]
    return out


def _combined(records: Sequence[Record], scenes: tuple[str, ...], d_dx: float | None) -> list[Record]:
    per: dict[str, dict[str, Record]] = {}
    for name in scenes:
        for r in candidates(records, name, d_dx):
            per.setdefault(json.dumps(Settings.from_dict(r["settings"]).as_dict(), sort_keys=True), {})[name] = r
    out = []
    for runs in per.values():
        if len(runs) != len(scenes):
            continue
        rs = [runs[n] for n in scenes]
        worst = max(rs, key=lambda r: r["error"])
        out.append({**worst, "scene": "+".join(scenes), "error": worst["error"],
                    "errors": {n: runs[n]["error"] for n in scenes},
                    "cost": {"core_s_per_sim_s": max(r["cost"]["core_s_per_sim_s"] for r in rs),
                             "ns_per_node_step": max(r["cost"]["ns_per_node_step"] for r in rs)}})
    return out


def user_cost_core_hours(r: Record, diameter: float, u_max: float, box: Sequence[float], sim_time: float) -> float:
    """The record's measured core-seconds per node and LBM step times the user's nodes and steps."""
    s = Settings.from_dict(r["settings"])
    dx = diameter / s.d_dx
    nodes = math.prod(max(round(L / dx), 1) for L in box)
    steps = math.ceil(sim_time / s.dt_lbm(dx, u_max))
    return r["cost"]["ns_per_node_step"] * 1e-9 * nodes * steps / 3600.0


def choose(records: Sequence[Record], scene: str | Sequence[str], target: float, budget_core_hours: float | None = None,
           d_dx: float | None = None, diameter: float | None = None, u_max: float | None = None,
           box: Sequence[float] | None = None, sim_time: float | None = None) -> Plan:
    """Cheapest record with error <= target (cost: the user's run if its box and time are given, else the map
    scene's core-seconds per simulated second). With a budget that the cheapest such record exceeds, or when no
    record meets the target, the most accurate record within the budget (meets_target False)."""
    cands = candidates(records, scene, d_dx)
    if not cands:
        where = f" at d/dx {d_dx:g}" if d_dx is not None else ""
        name = scene if isinstance(scene, str) else " + ".join(scene)
        raise LookupError(f"the map has no measured run of scene {name}{where}; run `lbmdem accuracy map`")
    sized = box is not None and sim_time is not None and diameter is not None and u_max is not None

    def cost(r: Record) -> float:
        if sized:
            return user_cost_core_hours(r, diameter, u_max, box, sim_time)  # type: ignore[arg-type]
        return float(r["cost"]["core_s_per_sim_s"])

    def affordable(r: Record) -> bool:
        return budget_core_hours is None or not sized or cost(r) <= budget_core_hours

    good = sorted((r for r in cands if r["error"] <= target and affordable(r)), key=cost)
    if good:
        r = good[0]
        return Plan(r, Settings.from_dict(r["settings"]), True, cost(r) if sized else None)
    pool = [r for r in cands if affordable(r)] or cands
    r = min(pool, key=lambda r: (r["error"], cost(r)))
    return Plan(r, Settings.from_dict(r["settings"]), False, cost(r) if sized else None)


def keyword_lines(s: Settings, diameter: float, u_max: float, nu: float = 1e-6, rho: float = 1000.0) -> list[str]:
    """fix lbm/fluid and fix lbm/couple lines (with the DEM time step) for grains of ``diameter``. dx is
    diameter / d_dx to ten digits: the box lengths must be whole multiples of it (fix lbm/fluid checks), so a
    user rounds it to a divisor of the box, which changes the error little (d/dx within a few per cent)."""
    dx = diameter / s.d_dx
    dt = s.dt_lbm(dx, u_max)
    fluid = ([f"fix lbm all lbm/fluid dx {dx:.10g} nu {nu:g} rho {rho:g} u_max {u_max:g} ma {s.mach:g}"]
             + s.model_keywords(dx, dt) + ["boundary ...  # your scene's walls and drive"])
    return [f"timestep {dt / s.substeps:.10g}  # {s.substeps} DEM steps per LBM step (dt_lbm {dt:.4g} s)",
            " &\n    ".join(fluid),
            f"fix couple all lbm/couple fluid lbm {s.couple_keywords()}"]
