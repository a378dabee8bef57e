"""The cheapest settings of the cost/accuracy map that meet a target error, as keyword lines to paste."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from lbmdem.accuracy.settings import Settings
from lbmdem.experiments.scales import params

Record = dict[str, Any]

# The map scenes that stand for each kind of run the planner is asked about. Settling: the map's sphere
# scenes, one per particle Reynolds number (Schiller-Naumann Re 2, 10, 30 in viscous fluids; Brown & Lawler
# Re ~1800 in water, the grains' regime); a plan reads the one nearest in log Re to the user's run
# (settling_scene), because the errors change with Re (d/dx 8: 2.5 % at Re 30, 8.8 % in water;
# docs/accuracy_map.md). The grain scene's velocity oscillates with the grain's wobble (period ~0.18 s,
# +-8 %), longer than its run resolves ("Limits"), so it is not a plan scene. Flume: the resting bed.
SETTLING_SCENES: tuple[str, ...] = ("sphere_re2", "sphere_re10", "sphere_re30", "sphere_water")
# Scenes whose plan error is against their correlation, not their finest run: the sphere in water's finest runs
# are not converged (TRT levels off at -27 %, BGK at -17 % of Brown & Lawler 2003 at d/dx 12-16, 14 % apart;
# docs/accuracy_map.md, "A heavy sphere at the grains' Reynolds number"), so agreeing with its d/dx 16 run says
# little; the correlation is the experiments' fit (a few per cent scatter).
CORRELATION_ERROR_SCENES: tuple[str, ...] = ("sphere_water",)
FLUME_SCENES: tuple[str, ...] = ("bed",)


def reynolds(u_max: float, diameter: float, nu: float) -> float:
    """The particle Reynolds number u d / nu a settling plan is matched by (u_max bounds the settling speed)."""
    return u_max * diameter / nu


def settling_scene(re: float, scene_re: Mapping[str, float]) -> str:
    """The settling scene (name -> its Reynolds number) nearest to ``re`` in log Re."""
    if not scene_re:
        raise LookupError("no settling scene to plan with")
    if not re > 0:
        raise ValueError(f"the Reynolds number must be > 0 (got {re:g})")
    return min(scene_re, key=lambda n: (abs(math.log(scene_re[n] / re)), n))


def plan_scenes(kind: str, re: float | None = None, scene_re: Mapping[str, float] | None = None) -> tuple[str, ...]:
    """The map scenes a plan for ``kind`` (settling, flume) must meet; settling needs the run's Re and the
    settling scenes' (``scene_re``, default: the map's, from scenes.all_scenes)."""
    if kind == "flume":
        return FLUME_SCENES
    if kind != "settling":
        raise ValueError(f"unknown plan kind {kind!r} (settling, flume)")
    if re is None:
        raise ValueError("a settling plan needs the run's Reynolds number")
    if scene_re is None:
        scene_re = map_settling_reynolds()
    return (settling_scene(re, scene_re),)


def map_settling_reynolds() -> dict[str, float]:
    """Each settling sphere scene of the map and its Reynolds number at the terminal velocity."""
    from pathlib import Path

    from lbmdem.accuracy.scenes import all_scenes

    scenes = all_scenes(Path("."))  # the sphere scenes need no template library
    return {n: float(scenes[n].re) for n in SETTLING_SCENES}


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
    error against itself says nothing (scenes judged against their correlation, CORRELATION_ERROR_SCENES, keep
    it, with that error as ``error``). For several scenes: one combined record per setting measured in all of
    them, with the largest error and the largest cost of its runs (``errors``: per scene)."""
    if not isinstance(scene, str):
        return _combined(records, tuple(scene), d_dx)
    if scene in CORRELATION_ERROR_SCENES:
        # |error against the correlation| as the record's error; the reference run is a candidate too
        out = [{**r, "error": abs(float(r["error_vs_correlation"])), "error_vs_reference": r.get("error"),
                "error_basis": "correlation"}
               for r in records if r["scene"] == scene and r["stable"] and r.get("error_vs_correlation") is not None]
    else:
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
