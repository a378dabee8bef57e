"""The cost/accuracy map, the stability stress tests, the paper-claim check and the planner (lbmdem.accuracy),
driven through the shipped CLI and the built liggghts_lbm on the --quick (tiny-lattice) sets.

Independent references: the Schiller-Naumann terminal velocity with Di Felice's wall factor for the settling
sphere; a hand-made store with known costs and errors for the planner's choice; an analytic u(Sk) for the Sk
calibration of the claim check.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lbmdem.accuracy import claim, pareto, planner, sweep
from lbmdem.accuracy.scenes import (SphereInWater, all_scenes, brown_lawler_cd, dem_preamble, di_felice_wall_factor,
                                    schiller_naumann_cd, terminal_velocity, viscosity_for_reynolds)
from lbmdem.accuracy.settings import Settings
from lbmdem.cli import main as lbmdem_main

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def quick_map(liggghts_lbm: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    tmp = tmp_path_factory.mktemp("accuracy")
    store = tmp / "map.json"
    rc = lbmdem_main(["accuracy", "map", "--quick", "--scenes", "sphere_re10", "bed", "--store", str(store),
                      "--figures", str(tmp / "fig"), "--workdir", str(tmp / "runs"), "--jobs", "2",
                      "--exe", str(liggghts_lbm)])
    assert rc == 0
    return tmp, sweep.load(store)


def _by_label(records: list[dict], scene: str) -> dict[str, dict]:
    return {r["label"]: r for r in records if r["scene"] == scene}


def test_viscosity_for_reynolds_gives_the_schiller_naumann_balance() -> None:
    d, s = 4e-3, 2.5
    for re in (2.0, 10.0, 30.0):
        nu = viscosity_for_reynolds(re, d, s)
        u = re * nu / d
        weight = (s - 1.0) * 1000.0 * math.pi / 6 * d**3 * 9.81
        drag = schiller_naumann_cd(re) * 0.5 * 1000.0 * u * u * math.pi * d * d / 4
        assert drag == pytest.approx(weight, rel=1e-12)



def test_terminal_velocity_balances_weight_and_drag_of_each_correlation() -> None:
    """The bisection against the drag balance written out; and against viscosity_for_reynolds (Schiller-Naumann)."""
    d, s, nu = 4.14e-3, 2.471, 1e-6
    for cd in (schiller_naumann_cd, brown_lawler_cd):
        u = terminal_velocity(d, s, nu, cd)
        weight = (s - 1.0) * 1000.0 * math.pi / 6 * d**3 * 9.81
        assert cd(u * d / nu) * 0.5 * 1000.0 * u * u * math.pi * d * d / 4 == pytest.approx(weight, rel=1e-9)
    nu30 = viscosity_for_reynolds(30.0, 4e-3, 2.5)
    assert terminal_velocity(4e-3, 2.5, nu30, schiller_naumann_cd) == pytest.approx(30.0 * nu30 / 4e-3, rel=1e-9)
    # Brown & Lawler (2003) at Re 1000: 24/Re (1 + 0.150 Re^0.681) + 0.407/(1 + 8710/Re), by hand 0.4634
    assert brown_lawler_cd(1000.0) == pytest.approx(0.4634, abs=2e-4)
    # Ferguson & Church (2004), smooth spheres (C1 18, C2 0.4), as an independent estimate: 0.432 m/s
    r_g_d2 = (s - 1.0) * 9.81 * d * d
    u_fc = r_g_d2 / (18.0 * nu + math.sqrt(0.75 * 0.4 * r_g_d2 * d))
    assert terminal_velocity(d, s, nu, brown_lawler_cd) == pytest.approx(u_fc, rel=0.03)


def test_sphere_water_deck_is_periodic_at_the_grains_reynolds_number(tmp_path: Path) -> None:
    sc = SphereInWater()
    assert 1500 < sc.re < 2100  # the paper's grains settle at Re 900-1700 (Fig. 3); a sphere of their d_o a bit faster
    deck = sc.write(tmp_path / "sw", sc.baseline)
    text = deck.input.read_text()
    assert "boundary p p f" in text and "boundary x periodic boundary y periodic boundary z noslip" in text
    assert "nu 1e-06" in text and "Cs 0.1" in text and deck.tau > 0.5
    assert sc.name in all_scenes(REPO / "multisphere_templates")
    assert sc.reference in sweep.full_plan(sc) and len(sweep.full_plan(sc)) < 26


def test_magic_reaches_every_scene_deck_and_old_records_read_as_the_default(tmp_path: Path) -> None:
    """Settings.magic goes into the fluid line of the sphere scenes (fluid_keywords) and of the grain scene
    (decks.FluidSpec); 3/16, the fix's default, is left out; a stored record without the knob is 3/16."""
    scenes = all_scenes(REPO / "multisphere_templates")
    for name in ("sphere_water", "grain"):
        sc = scenes[name]
        small = sc.write(tmp_path / f"{name}_small", sc.baseline.with_(magic=0.001, d_dx=4.0)).input.read_text()
        default = sc.write(tmp_path / f"{name}_default", sc.baseline.with_(d_dx=4.0)).input.read_text()
        assert "magic 0.001" in small and "magic" not in default, name
    bgk = Settings(collision="bgk", magic=0.001).model_keywords(1e-3, 1e-4)
    assert "collision bgk" in bgk and not any(k.startswith("magic") for k in bgk)
    stored = Settings().as_dict()
    del stored["magic"]
    assert Settings.same(stored, Settings()) and not Settings.same(stored, Settings(magic=0.25))

def test_quick_map_records_every_run_with_settings_error_and_cost(quick_map) -> None:
    tmp, records = quick_map
    scenes = all_scenes(REPO / "multisphere_templates")
    for name in ("sphere_re10", "bed"):
        plan = sweep.quick_plan(scenes[name])
        rs = [r for r in records if r["scene"] == name]
        assert len(rs) == len(plan)
        assert {json.dumps(r["settings"], sort_keys=True) for r in rs} == \
            {json.dumps(s.as_dict(), sort_keys=True) for s in plan}
        for r in rs:
            assert set(r["settings"]) == set(Settings().as_dict())
            assert r["cost"]["core_s"] > 0 and r["cost"]["core_s_per_sim_s"] > 0 and r["cost"]["nodes"] > 0
            assert r["stable"] is True, r["stop_reason"]
            assert r["nan_in_output"] is False
            assert r["error"] is not None and r["error"] >= 0
        ref = [r for r in rs if r["is_reference"]]
        assert len(ref) == 1 and ref[0]["error"] == 0.0
        assert (tmp / "fig" / f"accuracy_map_quick_{name}.png").stat().st_size > 10_000


def test_quick_map_errors_behave_like_the_physics(quick_map) -> None:
    _, records = quick_map
    for name in ("sphere_re10", "bed"):
        r = _by_label(records, name)
        # coarser is worse against the d/dx 6 reference
        assert r["d_dx=3"]["error"] > r["d_dx=4"]["error"]
    s = _by_label(records, "sphere_re10")
    # half-way bounce-back (first order in the wall position) is worse than Bouzidi at the same grid
    assert s["d_dx=4 interpolation=simple"]["error"] > s["d_dx=4"]["error"]
    # single precision changes the terminal velocity far less than the grid error (docs/lbm_core.md)
    u4 = s["d_dx=4"]["observables"]["u_terminal"]
    assert abs(s["d_dx=4 precision=single"]["observables"]["u_terminal"] / u4 - 1) < 1e-3
    # the reference sphere against the correlation: Schiller-Naumann x Di Felice (W/d = 6, a tube's factor
    # applied to a square duct, whose larger section lets the sphere settle faster; docs/accuracy_map.md)
    ref = s["d_dx=6"]
    u_sn = 10.0 * viscosity_for_reynolds(10.0, 4e-3, 2.5) / 4e-3
    assert ref["observables"]["u_terminal"] == pytest.approx(u_sn * di_felice_wall_factor(4e-3, 24e-3, 10.0),
                                                             rel=0.25)
    assert ref["observables"]["u_terminal"] < u_sn  # the walls slow it
    # settled: the third and the last part of the record agree
    assert ref["observables"]["u_before"] == pytest.approx(ref["observables"]["u_terminal"], rel=0.1)


def test_pareto_front_is_the_set_of_non_dominated_runs(quick_map) -> None:
    _, records = quick_map
    for name in ("sphere_re10", "bed"):
        rs = pareto.measured(records, name)
        fr = pareto.front(rs)
        ids = {id(r) for r in fr}
        for r in rs:
            dominated = any(o["cost"]["core_s_per_sim_s"] <= r["cost"]["core_s_per_sim_s"] and o["error"] < r["error"]
                            for o in rs if o is not r)
            assert (id(r) in ids) == (not dominated), r["label"]


def _rec(scene: str, d_dx: float, mach: float, err: float, cost: float, ns: float = 50.0, ref: bool = False) -> dict:
    return {"scene": scene, "settings": Settings(d_dx=d_dx, mach=mach).as_dict(), "stable": True, "error": err,
            "is_reference": ref, "label": f"d_dx={d_dx:g} mach={mach:g}",
            "cost": {"core_s_per_sim_s": cost, "ns_per_node_step": ns}}


def test_planner_takes_the_cheapest_run_that_meets_the_target() -> None:
    records = [_rec("grain", 4, 0.1, 0.08, 10.0), _rec("grain", 6, 0.1, 0.03, 40.0), _rec("grain", 8, 0.2, 0.015, 60.0),
               _rec("grain", 8, 0.1, 0.012, 120.0), _rec("grain", 16, 0.1, 0.0, 2000.0, ref=True),
               {**_rec("grain", 6, 0.3, 0.001, 5.0), "stable": False, "error": None}]
    p = planner.choose(records, "grain", 0.02)
    assert p.meets_target and p.settings.d_dx == 8 and p.settings.mach == 0.2
    assert planner.choose(records, "grain", 0.05).settings.d_dx == 6
    # nothing but the reference meets 1e-3: the most accurate measured run, flagged
    p = planner.choose(records, "grain", 1e-3)
    assert not p.meets_target and p.settings.d_dx == 8 and p.settings.mach == 0.1
    # the user's run: 1 cm^3 box at d/dx 8 of 4 mm grains (dx 0.5 mm: 20^3 nodes), 1 s at u_max 0.5 m/s
    # mach 0.2: dt = 0.2 cs dx / u_max = 1.1547e-4 s -> 8661 steps; 50 ns per node-step -> 9.622e-4 core-hours
    p = planner.choose(records, "grain", 0.02, diameter=4e-3, u_max=0.5, box=(0.01, 0.01, 0.01), sim_time=1.0)
    assert p.user_core_hours == pytest.approx(50e-9 * 8000 * 8661 / 3600, rel=1e-9)
    # a budget below that: the most accurate run within it, flagged. d/dx 6, mach 0.1: 15^3 nodes, dt 7.698e-5 s
    # -> 12991 steps -> 6.09e-4 core-hours (d/dx 4: 1.2e-4; the others above 9e-4)
    p = planner.choose(records, "grain", 0.02, budget_core_hours=7e-4, diameter=4e-3, u_max=0.5,
                       box=(0.01, 0.01, 0.01), sim_time=1.0)
    assert not p.meets_target and p.settings.d_dx == 6
    with pytest.raises(LookupError):
        planner.choose(records, "bed", 0.02)


def test_planner_over_several_scenes_takes_the_worst_error_and_cost() -> None:
    """A setting must meet the target in every scene: d/dx 6 meets 2 % in scene a but not in b (2.5 %),
    so d/dx 8 is chosen, at the larger of its two costs; a setting missing in one scene is not a candidate."""
    records = [_rec("a", 6, 0.1, 0.010, 10.0), _rec("b", 6, 0.1, 0.025, 12.0),
               _rec("a", 8, 0.1, 0.005, 30.0, ns=40.0), _rec("b", 8, 0.1, 0.015, 35.0, ns=45.0),
               _rec("a", 4, 0.1, 0.001, 1.0)]
    p = planner.choose(records, ("a", "b"), 0.02)
    assert p.meets_target and p.settings.d_dx == 8
    assert p.record["error"] == 0.015 and p.record["errors"] == {"a": 0.005, "b": 0.015}
    assert p.record["cost"] == {"core_s_per_sim_s": 35.0, "ns_per_node_step": 45.0}
    assert {r["settings"]["d_dx"] for r in planner.candidates(records, ("a", "b"))} == {6, 8}


def test_settling_plans_read_the_sphere_nearest_in_reynolds_number() -> None:
    """Nearest in log Re among the map's settling spheres (Re 2, 10, 30 and ~1820 in water); the defaults of a
    settling plan (d 4 mm, u_max 0.45 m/s, water: Re 1800) read the sphere in water."""
    re = planner.map_settling_reynolds()
    assert set(re) == set(planner.SETTLING_SCENES)
    assert re["sphere_re2"] == 2 and re["sphere_re30"] == 30 and 1700 < re["sphere_water"] < 1900
    assert planner.settling_scene(5.0, re) == "sphere_re10"  # log 2 = 0.69 < log 2.5 = 0.92
    assert planner.settling_scene(0.1, re) == "sphere_re2"
    assert planner.settling_scene(200.0, re) == "sphere_re30"  # log 6.7 = 1.9 < log 9.1 = 2.2
    assert planner.settling_scene(300.0, re) == "sphere_water"
    assert planner.plan_scenes("settling", planner.reynolds(0.45, 4e-3, 1e-6)) == ("sphere_water",)
    assert planner.plan_scenes("flume") == ("bed",)
    with pytest.raises(ValueError):
        planner.settling_scene(0.0, re)
    with pytest.raises(ValueError):
        planner.plan_scenes("settling")


def test_the_sphere_in_water_is_judged_against_its_correlation() -> None:
    """sphere_water's finest runs are not converged (CORRELATION_ERROR_SCENES): its candidates carry |error
    against Brown & Lawler| as their error, the reference run included; the other scenes keep the reference."""
    def rec(label: dict, err: float, corr: float, cost: float, ref: bool = False) -> dict:
        return {"scene": "sphere_water", "settings": Settings(**{"d_dx": 8, "mach": 0.1, "cs": 0.1, "bulk_tau": 1.0, **label}).as_dict(),
                "stable": True, "error": err, "error_vs_correlation": corr, "is_reference": ref, "label": str(label),
                "cost": {"core_s_per_sim_s": cost, "ns_per_node_step": 20.0}}
    records = [rec({}, 0.09, -0.33, 250.0), rec({"collision": "bgk"}, 0.02, -0.26, 256.0),
               rec({"magic": 0.01}, 0.005, -0.28, 236.0), rec({"d_dx": 16}, 0.0, -0.27, 4800.0, ref=True)]
    cands = planner.candidates(records, "sphere_water")
    assert sorted(round(r["error"], 6) for r in cands) == [0.26, 0.27, 0.28, 0.33]
    p = planner.choose(records, ("sphere_water",), 0.3)
    assert p.meets_target and p.settings.magic == 0.01  # the cheapest within 30 % of the correlation
    p = planner.choose(records, ("sphere_water",), 0.02)
    assert not p.meets_target and p.settings.collision == "bgk" and p.record["error_basis"] == "correlation"
    # against the reference the magic run (0.5 %) would have met 2 %: another scene name keeps that rule
    assert planner.choose([{**r, "scene": "sphere_re30"} for r in records], "sphere_re30", 0.02).settings.magic == 0.01


def test_plan_cli_picks_the_scene_by_reynolds_number(tmp_path: Path) -> None:
    store = tmp_path / "map.json"
    meta = {"cpu": "hand-made", "isa": "none"}
    recs = [{**_rec("sphere_re10", 6, 0.2, 0.01, 5.0), "tau": 0.6, **meta},
            {**_rec("sphere_water", 12, 0.1, 0.0, 900.0), "tau": 0.5011, "error_vs_correlation": -0.17, **meta}]
    sweep.save(store, recs, {})
    env = {"PYTHONPATH": str(REPO / "scripts"), "PATH": "/usr/bin:/bin"}

    def plan(*extra: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "lbmdem", "plan", "--scene", "settling", "--target-error", "0.02",
                               "--map", str(store), *extra], capture_output=True, text=True, env=env)
    water = plan()
    assert water.returncode == 3, water.stderr  # 17 % from Brown & Lawler: cannot meet 2 %
    assert "nearest in Re is sphere_water" in water.stdout and "expected error 17.00 %" in water.stdout
    viscous = plan("--reynolds", "12")
    assert viscous.returncode == 0 and "nearest in Re is sphere_re10" in viscous.stdout
    assert "expected error 1.00 %" in viscous.stdout
    chosen = plan("--map-scenes", "sphere_re10")
    assert chosen.returncode == 0 and "scene(s) sphere_re10" in chosen.stdout
    bad = plan("--map-scenes", "sphere_re7")
    assert bad.returncode != 0 and "unknown scene(s) sphere_re7" in bad.stderr


def test_plan_prints_fix_lines_that_liggghts_accepts(quick_map, liggghts_lbm: Path, tmp_path: Path) -> None:
    tmp, _ = quick_map
    p = subprocess.run([sys.executable, "-m", "lbmdem", "plan", "--scene", "flume", "--target-error", "0.5",
                        "--map", str(tmp / "map.json")], capture_output=True, text=True,
                       env={"PYTHONPATH": str(REPO / "scripts"), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    lines = [l for l in p.stdout.split("\n") if not l.startswith("#")]
    text = "\n".join(lines)
    assert "fix lbm all lbm/fluid" in text and "fix couple all lbm/couple fluid lbm" in text
    assert "mass_conserving global" in text  # a flume's resting bed needs the global form (docs/coupling.md)
    fluid = text.replace("boundary ...  # your scene's walls and drive",
                         "boundary x periodic boundary y periodic boundary z noslip")
    deck = f"""{dem_preamble("p p f", (0.012, 0.012, 0.016), 0.004, 1e-5)}
create_atoms 1 single 0.006 0.006 0.008 units box
set atom 1 diameter 0.004 density 2500
{fluid}
fix nve all nve/sphere
run 20
"""
    (tmp_path / "in.plan").write_text(deck)
    r = subprocess.run([str(liggghts_lbm), "-in", "in.plan", "-log", "none"], cwd=tmp_path, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout[-2000:]
    assert "ERROR" not in r.stdout


def test_quick_stability_stops_at_the_guard_and_never_prints_nan(liggghts_lbm: Path, tmp_path: Path) -> None:
    store = tmp_path / "stability.json"
    rc = lbmdem_main(["accuracy", "stability", "--quick", "--store", str(store), "--workdir", str(tmp_path / "runs"),
                      "--exe", str(liggghts_lbm)])
    assert rc == 0
    cases = {c["case"]: c for c in json.loads(store.read_text())["cases"]}
    flow = cases["strong_flow"]
    assert flow["last_stable"] == 0.3 and flow["first_stopped"] == 1.5
    # 1.5 m/s at u_max 0.5 m/s, ma 0.15: Mach 0.45 at the start, above the default limit 0.3
    assert "Mach" in flow["guard_message"] and "0.45" in flow["guard_message"]
    assert cases["wall_contact"]["last_stable"] == 0.0
    for c in cases.values():
        for rung in c["rungs"]:
            assert rung["nan_in_output"] is False


def test_claim_calibrates_sk_on_some_grains_and_tests_it_on_the_others(monkeypatch, tmp_path: Path) -> None:
    """With an analytic u(dx, Sk) = u_ref (1 - 0.2 (dx/dx0) (0.6 - Sk)), Sk calibrates to 0.6 and the test
    grains hit their reference exactly; costs follow (1/dx)^4."""
    refs: dict[str, float] = {}

    def fake_run(scene, s, workdir, exe, ranks=1, timeout=0.0):
        g = scene.grain
        u_ref = refs.setdefault(g, 0.25 + 0.01 * len(refs))
        dx = scene.diameter / s.d_dx
        fine = dx < claim.DX0 * 0.99
        u = u_ref if fine else u_ref * (1 - 0.2 * (0.6 - s.shrink))
        return {"stable": True, "observables": {"u_terminal": u}, "settings": s.as_dict(),
                "cost": {"core_s": 16.0 if fine else 1.0}, "stop_reason": None}

    monkeypatch.setattr(sweep, "run_one", fake_run)
    v = claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, tmp_path / "claim.json",
                        n_cal=2, n_test=2, sk_ladder=(0.0, 0.35, 0.7, 1.0), progress=lambda line: None)
    assert v["sk_calibrated"] == pytest.approx(0.6, abs=2e-3)
    assert v["max_abs_test_error"] < 1e-3
    assert v["cost_ratio"] == pytest.approx(16.0) and v["meets_claim"]
    assert set(v["calibration_grains"]).isdisjoint(v["test_grains"])
    assert json.loads((tmp_path / "claim.json").read_text())["verdict"]["sk_calibrated"] == v["sk_calibrated"]


def test_claim_says_so_when_no_admissible_sk_reaches_the_fine_grid(monkeypatch, tmp_path: Path) -> None:
    """The coarse grid already 6 % fast at Sk 0 and faster with every Sk (u = u_ref (1.06 + 0.1 Sk)): the
    ratio 1 lies at Sk = -0.6, outside Sk >= 0; the verdict says so, the test grains run at Sk 0 (the
    ladder's runs, no new ones) and the claim is not met."""
    calls: list[float] = []

    def fake_run(scene, s, workdir, exe, ranks=1, timeout=0.0):
        dx = scene.diameter / s.d_dx
        fine = dx < claim.DX0 * 0.99
        calls.append(s.shrink)
        u = 0.25 if fine else 0.25 * (1.06 + 0.1 * s.shrink)
        return {"stable": True, "observables": {"u_terminal": u}, "settings": s.as_dict(),
                "cost": {"core_s": 16.0 if fine else 1.0}, "stop_reason": None}

    monkeypatch.setattr(sweep, "run_one", fake_run)
    ladder = (0.0, 0.35, 0.7, 1.0)
    v = claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, tmp_path / "claim.json",
                        n_cal=2, n_test=2, sk_ladder=ladder, progress=lambda line: None)
    assert v["sk_in_ladder"] is False and v["sk_needed"] == pytest.approx(-0.6, abs=1e-9)
    assert v["sk_calibrated"] == 0.0 and not v["meets_claim"]
    assert v["max_abs_test_error"] == pytest.approx(0.06)
    assert len(calls) == 4 * len(ladder) + 4  # the ladder on every grain and the fine runs, nothing more


def test_claim_averages_each_grain_over_its_releases(monkeypatch, tmp_path: Path) -> None:
    """releases=3: each grain settles from release seeds 1, 2, 3 on every grid (u = u_ref (1 + a (seed - 2)),
    a 4 % spread on dx0 and 2 % on the fine grid, so the means are the seed-2 values); the coarse grid is 5 %
    fast at every Sk 0 release. The test errors are the means' ratio (+5 %) with the standard error of the
    two means in quadrature; stored one-release runs count as release 1 and are reused."""
    calls: list[tuple[str, int, bool]] = []

    def fake_run(scene, s, workdir, exe, ranks=1, timeout=0.0):
        dx = scene.diameter / s.d_dx
        fine = dx < claim.DX0 * 0.99
        calls.append((scene.grain, scene.seed, fine))
        a = 0.02 if fine else 0.04
        u = 0.25 * (1.0 if fine else 1.05 + 0.1 * s.shrink) * (1.0 + a * (scene.seed - 2))
        return {"stable": True, "observables": {"u_terminal": u}, "settings": s.as_dict(),
                "cost": {"core_s": 16.0 if fine else 1.0}, "stop_reason": None}

    monkeypatch.setattr(sweep, "run_one", fake_run)
    ladder = (0.0, 0.7)
    store = tmp_path / "claim.json"
    kw = dict(n_cal=1, n_test=1, sk_ladder=ladder, progress=lambda line: None)
    v1 = claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, store, **kw)
    assert v1["releases"] == 1 and np.isnan(v1["test_error_stderr"][v1["test_grains"][0]])
    n1 = len(calls)
    assert n1 == 2 * len(ladder) + 2 and all(seed == 1 for _, seed, _ in calls)
    v = claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, store, releases=3, **kw)
    new = calls[n1:]
    assert len(new) == 2 * (2 * len(ladder) + 2) and {seed for _, seed, _ in new} == {2, 3}
    g = v["test_grains"][0]
    assert v["test_errors"][g] == pytest.approx(0.05, abs=1e-12)
    # standard errors of the means: 0.25 * a * 1 / sqrt(3) each (deviations -a, 0, +a: sample std = a)
    rel_c, rel_f = 0.04 / np.sqrt(3), 0.02 / np.sqrt(3)
    assert v["test_error_stderr"][g] == pytest.approx(1.05 * np.hypot(rel_c, rel_f), rel=1e-9)
    assert v["release_spread_fine"][g] == pytest.approx(0.02, rel=1e-9)
    assert v["release_spread_coarse"][f"{g} Sk 0"] == pytest.approx(0.04, rel=1e-9)
    assert v["u_fine"][g] == pytest.approx([0.245, 0.25, 0.255])
    stored = json.loads(store.read_text())["runs"]
    assert sorted(r.get("release", 1) for r in stored).count(3) == 2 * len(ladder) + 2
    # more releases on dx0 only: seeds 4 and 5 run there (ladder and grains), the fine grid keeps its 3
    n3 = len(calls)
    v5 = claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, store, releases=5,
                         releases_fine=3, **kw)
    assert {(seed, fine) for _, seed, fine in calls[n3:]} == {(4, False), (5, False)}
    assert len(calls) - n3 == 2 * 2 * len(ladder)
    assert v5["releases"] == 5 and v5["releases_fine"] == 3 and len(v5["u_coarse_sk0"][g]) == 5
    # seeds 1..5 on dx0 have mean 1 + 0.04 (3 - 2) = 1.04 times the seed-2 value
    assert v5["test_errors"][g] == pytest.approx(1.05 * 1.04 - 1.0, abs=1e-12)
    with pytest.raises(ValueError, match="releases"):
        claim.run_claim(REPO / "multisphere_templates", Path("/bin/true"), tmp_path, store, releases=0, **kw)


def test_experiment_decks_take_their_knobs_from_the_map(quick_map, tmp_path: Path) -> None:
    tmp, records = quick_map
    # the glass-sphere flume (d/dx 8): the bed scene's cheapest run within 50 % at the nearest measured level
    # of the quick map, d/dx 4 (3 is farther, 6 holds only the reference)
    p = planner.choose(records, "bed", 0.5, d_dx=4.0)
    rc = lbmdem_main(["experiments", "flume", "--spheres", "--scale", "quick", "--slope", "0.08", "--out", str(tmp_path),
                      "--target-error", "0.5", "--accuracy-map", str(tmp / "map.json")])
    assert rc == 0
    text = next(tmp_path.rglob("in.flume")).read_text()
    assert f"ma {p.settings.mach:g}" in text
    assert ("precision single" in text) == (p.settings.precision == "single")


def _one_grain_library(tmp_path: Path) -> Path:
    lib = tmp_path / "lib"
    lib.mkdir()
    name = "IN-coarse-anm-00005"
    (lib / f"{name}.multisphere").write_text((REPO / "multisphere_templates" / f"{name}.multisphere").read_text())
    rows = (REPO / "multisphere_templates" / "metadata.csv").read_text().splitlines()
    (lib / "metadata.csv").write_text("\n".join([rows[0]] + [r for r in rows[1:] if name in r]) + "\n")
    return lib


def _settling_deck_from_map(tmp_path: Path, lib: Path, recs: list[dict], target: float) -> str:
    """The quick settling deck that `lbmdem experiments settling --target-error` writes from a map of ``recs``."""
    store = tmp_path / "map.json"
    sweep.save(store, recs, {})
    rc = lbmdem_main(["experiments", "settling", "--scale", "quick", "--study", "sk", "--sk", "0", "--grains", "1",
                      "--library", str(lib), "--out", str(tmp_path / "decks"), "--target-error", str(target),
                      "--accuracy-map", str(store)])
    assert rc == 0
    return next((tmp_path / "decks").rglob("in.settling")).read_text()


def test_settling_decks_take_no_knobs_from_map_runs_at_another_sk(tmp_path: Path) -> None:
    """The quick settling deck (water, Re ~2e3) plans with the sphere in water; its most accurate run there is at
    Sk 0.7 with BGK, but the deck keeps its own Sk, so the knobs come from the Sk 0 runs (Mach 0.2, TRT)."""
    lib = _one_grain_library(tmp_path)
    base = {"stable": True, "error": 0.0, "is_reference": False, "tau": 0.5011,
            "cost": {"core_s_per_sim_s": 10.0, "ns_per_node_step": 20.0}}
    recs = [{**base, "scene": "sphere_water", "label": "shrink=0.7 collision=bgk", "error_vs_correlation": -0.01,
             "settings": Settings(d_dx=8, mach=0.1, cs=0.1, bulk_tau=1.0, shrink=0.7, collision="bgk").as_dict()},
            {**base, "scene": "sphere_water", "label": "mach=0.2", "error_vs_correlation": -0.05,
             "settings": Settings(d_dx=8, mach=0.2, cs=0.1, bulk_tau=1.0).as_dict()}]
    text = _settling_deck_from_map(tmp_path, lib, recs, 0.1)
    assert "ma 0.2" in text and "collision bgk" not in text and "shrink 0 " in text


def test_settling_decks_keep_les_when_the_map_measured_at_a_higher_tau(tmp_path: Path) -> None:
    """The sphere scenes settle at tau 0.6; water grains at dx 0.5 mm run at tau ~0.5008, where the stability
    map stops without LES: a map setting without LES must not remove the scale's Cs 0.1 and bulk_tau 1, while
    its Mach number is taken."""
    lib = _one_grain_library(tmp_path)
    recs = []
    for sc in planner.SETTLING_SCENES:
        r = _rec(sc, 8, 0.2, 0.01, 30.0)
        r["settings"] = Settings(d_dx=8, mach=0.2, cs=0.0, bulk_tau=0.0).as_dict()
        recs.append({**r, "tau": 0.6, "error_vs_correlation": -0.01})
    text = _settling_deck_from_map(tmp_path, lib, recs, 0.02)
    assert "ma 0.2" in text and "Cs 0.1" in text and "bulk_viscosity" in text


def test_flume_decks_default_to_single_precision_and_take_an_explicit_one(tmp_path: Path) -> None:
    """scales.py: the flume decks store single-precision populations (the bed's stability ladders in single
    equal double, docs/accuracy_map.md "Precision"); --precision double writes fix lbm/fluid's default."""
    for extra, expect in (([], True), (["--precision", "double"], False)):
        out = tmp_path / ("default" if not extra else "double")
        rc = lbmdem_main(["experiments", "flume", "--spheres", "--scale", "quick", "--slope", "0.08", "--out",
                          str(out)] + extra)
        assert rc == 0
        assert ("precision single" in next(out.rglob("in.flume")).read_text()) == expect


def test_stability_subset_in_single_precision_keeps_the_other_cases(monkeypatch, tmp_path: Path) -> None:
    """--cases runs only the named ladders, --precision sets every rung's precision, and the store keeps the
    cases it did not run; an unknown name is an error naming the known ones."""
    from lbmdem.accuracy import stability

    seen: list[str] = []

    def fake_run(scene, s, workdir, exe, ranks=1, timeout=0.0):
        seen.append(s.precision)
        return {"tau": 0.51, "stable": True, "stop_reason": None, "nan_in_output": False, "observables": {},
                "cost": {"wall_s": 0.0}}

    monkeypatch.setattr(sweep, "run_one", fake_run)
    store = tmp_path / "stab.json"
    store.write_text(json.dumps({"meta": {}, "cases": [{"case": "old_case", "rungs": []}]}))
    cases = stability.select(stability.full_cases(), ["mach"], "single")
    assert [c.name for c in cases] == ["mach"] and all(r.settings.precision == "single" for r in cases[0].rungs)
    stability.run_cases(cases, Path("/bin/true"), tmp_path, store, progress=lambda line: None)
    assert seen == ["single"] * len(cases[0].rungs)
    assert {c["case"] for c in json.loads(store.read_text())["cases"]} == {"old_case", "mach"}
    with pytest.raises(ValueError, match="known"):
        stability.select(stability.full_cases(), ["no_such_case"])


def test_the_sphere_in_waters_pareto_front_is_by_its_correlation_error() -> None:
    """pareto.as_planned gives the planner's error (sphere_water: |u / u_Brown-Lawler - 1|, the finest run a point
    like the others): the front then runs to the BGK run, which against the d/dx 16 reference lies behind."""
    def rec(label: str, err: float, corr: float, cost: float, ref: bool = False) -> dict:
        return {"scene": "sphere_water", "label": label, "stable": True, "error": err, "error_vs_correlation": corr,
                "is_reference": ref, "cost": {"core_s_per_sim_s": cost, "ns_per_node_step": 20.0}}
    rs = [rec("coarse", 0.26, -0.46, 20.0), rec("baseline", 0.009, -0.33, 250.0), rec("bgk", 0.016, -0.26, 256.0),
          rec("fine", 0.0, -0.27, 4800.0, ref=True)]
    by_ref = [r["label"] for r in pareto.front(pareto.measured(rs, "sphere_water"))]
    assert by_ref == ["coarse", "baseline", "fine"]
    by_corr = [r["label"] for r in pareto.front(pareto.measured(pareto.as_planned(rs, "sphere_water"), "sphere_water"))]
    assert by_corr == ["coarse", "baseline", "bgk"]
    assert pareto.as_planned(rs, "sphere_re30") == rs
