"""Stress tests of numerical stability: for each case a ladder from safe to extreme, the last stable rung,
and the guard message of the first rung that stopped.

Cases (d/dx 6 unless said; scenes of lbmdem.accuracy.scenes):

* ``tau_half_*``: the resting bed under the flume's flow with the viscosity lowered from 30x to 1x water's
  (tau - 1/2 from ~0.02 down to ~6e-4), with and without LES (Cs 0.17) and bulk viscosity (bulk_tau 1).
* ``mach``: the resting bed with the flow's Mach number raised (u_max fixed, dt_lbm larger): ma 0.15 .. 0.3.
* ``light_grain_*``: a sphere settling at Re ~ 10 with rho_s/rho_f from 2.6 down to 1.1, with and without
  bulk viscosity.
* ``drop_on_bed``: a sphere thrown at 1 m/s onto the resting bed in still water, u_max of the fluid from
  1 m/s (Mach 0.1 at the impact speed) down to 0.25 m/s (the impact at Mach 0.4).
* ``strong_flow``: the resting bed with the start speed raised from 0.3 to 1.5 m/s (u_max 0.5 m/s, as a user
  who underestimates it).
* ``wall_contact``: a sphere settling with its surface 2, 0.5 and 0 dx from a no-slip wall.

A rung is stable when the run ends normally; the guard message is LIGGGHTS' ERROR line. Every run's output is
also checked for NaN/Inf in the thermo table (a blow-up must stop the run, never reach the output).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from lbmdem.accuracy import sweep
from lbmdem.machine import cpu_model, isa
from lbmdem.accuracy.scenes import RestingBed, Scene, SphereSettling
from lbmdem.accuracy.settings import Settings


@dataclass
class Rung:
    value: float  # the stressed quantity (what the ladder changes)
    scene: Scene
    settings: Settings


@dataclass
class Case:
    name: str
    quantity: str  # what ``value`` is
    rungs: list[Rung]  # safe first


def _bed_tau(nu_factors: Sequence[float], cs: float, bulk: float, d_dx: float) -> list[Rung]:
    out = []
    for f in nu_factors:
        sc = RestingBed(name=f"bed_nu{f:g}", nu_factor=f)
        s = sc.baseline.with_(d_dx=d_dx, cs=cs, bulk_tau=bulk)
        dx = sc.diameter / d_dx
        out.append(Rung(s.tau(sc.nu, dx, s.dt_lbm(dx, sc.u_max)), sc, s))
    return out


def full_cases(d_dx: float = 6.0) -> list[Case]:
    nus = (30.0, 10.0, 4.0, 2.0, 1.0)
    cases = [Case(f"tau_half_cs{cs:g}_bulk{b:g}", "tau", _bed_tau(nus, cs, b, d_dx))
             for cs in (0.0, 0.17) for b in (0.0, 1.0)]
    bed = RestingBed()
    cases.append(Case("mach", "ma (at u_max)", [Rung(m, bed, bed.baseline.with_(d_dx=d_dx, mach=m))
                                                for m in (0.15, 0.2, 0.25, 0.3)]))
    for b in (0.0, 1.0):
        rungs = []
        for ratio in (2.6, 2.0, 1.5, 1.25, 1.1):
            sc = SphereSettling(10.0, 12.0, f"sphere_re10_s{ratio:g}", density_ratio=ratio)
            rungs.append(Rung(ratio, sc, sc.baseline.with_(d_dx=d_dx, bulk_tau=b)))
        cases.append(Case(f"light_grain_bulk{b:g}", "rho_s/rho_f", rungs))
    rungs = []
    for u_max in (1.0, 0.5, 0.35, 0.25):
        sc = RestingBed(name=f"drop_umax{u_max:g}", u_max=u_max, drop_speed=1.0)
        rungs.append(Rung(1.0 / u_max * 0.15, sc, sc.baseline.with_(d_dx=d_dx)))
    cases.append(Case("drop_on_bed", "Mach of the 1 m/s impact", rungs))
    rungs = []
    for u0 in (0.3, 0.6, 1.0, 1.5):
        sc = RestingBed(name=f"bed_u{u0:g}", u0=u0)
        rungs.append(Rung(u0, sc, sc.baseline.with_(d_dx=d_dx)))
    cases.append(Case("strong_flow", "start speed [m/s] (u_max 0.5)", rungs))
    rungs = []
    for gap in (2.0, 0.5, 0.0):
        sc = SphereSettling(10.0, 12.0, f"sphere_wall{gap:g}", wall_gap_dx=gap)
        rungs.append(Rung(gap, sc, sc.baseline.with_(d_dx=d_dx)))
    cases.append(Case("wall_contact", "gap to the wall [dx]", rungs))
    return cases


def quick_cases() -> list[Case]:
    """Two short ladders on tiny lattices (d/dx 4): one that must stop at the Mach guard, one that must not."""
    cases = [c for c in full_cases(d_dx=4.0) if c.name in ("strong_flow", "wall_contact")]
    for c in cases:
        if c.name == "strong_flow":
            c.rungs = [r for r in c.rungs if r.value in (0.3, 1.5)]
        else:
            c.rungs = [r for r in c.rungs if r.value == 0.0]
    return cases


def run_cases(cases: Sequence[Case], exe: Path, workdir: Path, store: Path, timeout: float = 1800.0,
              progress: Any = print) -> list[dict[str, Any]]:
    """Run every rung of every case (a ladder goes on past a stopped rung: the limit need not be monotone)."""
    results = []
    for case in cases:
        rows = []
        for rung in case.rungs:
            rec = sweep.run_one(rung.scene, rung.settings, workdir, exe, 1, timeout)
            rows.append({"value": rung.value, "scene": rung.scene.name, "settings": rung.settings.as_dict(),
                         "tau": rec["tau"], "stable": rec["stable"], "stop_reason": rec["stop_reason"],
                         "nan_in_output": rec["nan_in_output"], "observables": rec["observables"],
                         "wall_s": rec["cost"]["wall_s"]})
            progress(f"{case.name:24s} {case.quantity} = {rung.value:<8.4g} tau {rec['tau']:.5f} "
                     f"{'stable' if rec['stable'] else 'STOPPED: ' + str(rec['stop_reason'])[:160]}")
        stable = [r for r in rows if r["stable"]]
        stopped = [r for r in rows if not r["stable"]]
        results.append({"case": case.name, "quantity": case.quantity, "rungs": rows,
                        "last_stable": stable[-1]["value"] if stable else None,
                        "first_stopped": stopped[0]["value"] if stopped else None,
                        "guard_message": stopped[0]["stop_reason"] if stopped else None})
    # merge: the cases run now replace their namesakes, the others stay (a subset run keeps the map whole)
    old = json.loads(store.read_text()).get("cases", []) if store.exists() else []
    names = {r["case"] for r in results}
    merged = [r for r in old if r["case"] not in names] + results
    store.parent.mkdir(parents=True, exist_ok=True)
    store.write_text(json.dumps({"meta": {"cpu": cpu_model(), "isa": isa(), "doc": __doc__},
                                 "cases": merged}, indent=1) + "\n")
    return results


def select(cases: Sequence[Case], names: Sequence[str] | None = None, precision: str | None = None) -> list[Case]:
    """The cases named (all when None), every rung in ``precision`` (as built when None)."""
    if names:
        unknown = set(names) - {c.name for c in cases}
        if unknown:
            raise ValueError(f"unknown stability case(s) {sorted(unknown)}; known: {[c.name for c in cases]}")
    out = [Case(c.name, c.quantity, list(c.rungs)) for c in cases if not names or c.name in names]
    if precision:
        for c in out:
            c.rungs = [Rung(r.value, r.scene, r.settings.with_(precision=precision)) for r in c.rungs]
    return out


def summary(results: Sequence[dict[str, Any]]) -> list[str]:
    lines = []
    for r in results:
        msg = r["guard_message"] or "-"
        lines.append(f"{r['case']}: last stable {r['quantity']} = {r['last_stable']}, first stopped = "
                     f"{r['first_stopped']}; guard: {msg[:200]}")
    return lines

