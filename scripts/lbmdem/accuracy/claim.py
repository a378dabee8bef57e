"""The paper's claim, checked: a coarse grid (dx0 = 0.5 mm) with Sk calibrated on some grains gives the settling
velocity of other grains as a grid ``refine`` times finer does, at a fraction of the cost (Zhang et al. 2023,
section 2.3: Sk = 0.7 at dx0 against dx0/5 and the experiments).

Each run is the ``grain_long`` scene of the map (140 mm box, 0.5 s, velocity averaged from 0.15 s: two
periods of the grains' wobble). Grains: the ``n_cal + n_test`` scanned templates (``IN-*``) of the library
closest to their median d_o (sorted by name, then alternately calibration / test). Each grain settles on the
fine grid with Sk = 0 (its reference) and on dx0 at every Sk of the ladder. Sk is calibrated on the
calibration grains (mean of u(dx0, Sk)/u_ref = 1, PCHIP + Brent, lbmdem.analysis.calibration), then the test
grains run on dx0 at that Sk: their error against their own fine-grid reference and the measured cost ratio
are the check (target: within 3 % at >= 16x less cost).
Releases: with ``releases`` K > 1 every grain settles K times on dx0 at every Sk, and ``releases_fine`` times
on the fine grid, from different releases (insertion seeds 1..K: a random orientation and place in the
release box each); each grain's velocity is the mean over its releases. One release of a wobbling grain
scatters by more than the 3 % the check asks (dx0/2 against dx0/3: -14 to +22 % grain by grain, one release
each). The verdict then also carries each grain's release-to-release spread and the standard error of each
test error.
When no Sk of the ladder brings the calibration grains to their references (the coarse grid already settles
faster than the fine one at Sk 0, and shrinking only speeds it up), the verdict records the Sk a linear
extrapolation would need (``sk_needed``, ``sk_in_ladder`` false), the test grains are judged at the nearest
admissible Sk and the claim is not met.
"""

from __future__ import annotations

import json
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from lbmdem.accuracy import sweep
from lbmdem.machine import cpu_model, isa
from lbmdem.accuracy.scenes import GrainSettling
from lbmdem.accuracy.settings import Settings

DX0 = 0.5e-3  # the paper's coarse lattice spacing [m]


def pick_grains(library: Path, n: int) -> list[str]:
    from lbmdem.experiments.library import library_diameters

    diam = sorted(library_diameters(library).items())
    real = [(k, v) for k, v in diam if k.startswith("IN-")]  # the scanned grains, when there are enough
    diam = real if len(real) >= n else diam
    if len(diam) < n:
        raise ValueError(f"{library}: {len(diam)} templates with a d_o in the metadata, {n} needed")
    d = np.array([v for _, v in diam])
    order = np.argsort(np.abs(d - np.median(d)), kind="stable")
    return sorted(diam[int(i)][0] for i in order[:n])


def sk_for_ratio_one(sk_ladder: Sequence[float], ratio: np.ndarray) -> tuple[float, float, bool]:
    """Sk at which the calibration grains' mean velocity ratio (coarse / fine, rows = Sk) is 1, its bootstrap
    standard error and whether the ladder brackets it. Not bracketed: the linear extrapolation through the two
    ladder points whose mean ratio is nearest to 1 (NaN error); it may be negative, which fix lbm/couple does
    not allow (Sk >= 0: the fluid radius is never larger than the DEM radius)."""
    from lbmdem.analysis.calibration import calibrate_sk_table

    try:
        calib = calibrate_sk_table(list(sk_ladder), ratio, 1.0)
        return float(calib.sk), float(calib.stderr), True
    except ValueError:
        s = np.asarray(sk_ladder, float)
        m = np.nanmean(np.atleast_2d(ratio), axis=1)
        a, b = np.argsort(np.abs(m - 1.0), kind="stable")[:2]
        slope = (m[b] - m[a]) / (s[b] - s[a])
        return float(s[a] + (1.0 - m[a]) / slope) if slope != 0 else float("nan"), float("nan"), False


def release_stats(us: Sequence[float]) -> tuple[float, float]:
    """Mean of one grain's release velocities and its standard error (NaN for one release; NaN velocities,
    stopped runs, make the mean NaN)."""
    a = np.asarray(us, float)
    if a.size > 1:
        return float(a.mean()), float(a.std(ddof=1) / np.sqrt(a.size))
    return float(a.mean()), float("nan")


def run_claim(library: Path, exe: Path, workdir: Path, store: Path, n_cal: int = 3, n_test: int = 3,
              refine: float = 2.0, sk_ladder: Sequence[float] = (0.0, 0.35, 0.7, 1.0), ranks_fine: int = 1,
              dx0: float = DX0, base: Settings | None = None, timeout: float = 7200.0, jobs: int = 1,
              long: bool = True, releases: int = 1, releases_fine: int | None = None,
              progress: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or reuse from ``store``) every run of the check and write the verdict into ``store``. long: the
    grain_long scene's 0.5 s runs averaged over the grain's wobble (False: the 0.25 s grain scene). releases:
    settle every grain that many times per Sk on dx0 (release seeds 1..releases; the stored one-release runs
    are release 1); releases_fine: as many on the fine grid (default: releases)."""
    releases_fine = releases if releases_fine is None else releases_fine
    if releases < 1 or releases_fine < 1:
        raise ValueError(f"releases and releases_fine must be >= 1, got {releases} and {releases_fine}")
    base = base or Settings(mach=0.1, cs=0.1, bulk_tau=1.0)
    names = pick_grains(library, n_cal + n_test)
    cal, test = names[0::2][:n_cal], names[1::2][:n_test]
    rels, rels_f = list(range(1, releases + 1)), list(range(1, releases_fine + 1))
    old = json.loads(store.read_text()) if store.exists() else {}
    runs: list[dict[str, Any]] = list(old.get("runs", []))
    lock = threading.Lock()

    def get(grain: str, dx: float, sk: float, ranks: int, release: int = 1) -> dict[str, Any]:
        scene = GrainSettling(library, grain, name=f"claim_{grain}" + (f"_r{release}" if release > 1 else ""),
                              long=long, seed=release)
        scene.entry()
        s = base.with_(d_dx=scene.diameter / dx, shrink=sk)
        for r in runs:
            if r["grain"] == grain and r.get("release", 1) == release and Settings.same(r["settings"], s):
                return r
        rec = sweep.run_one(scene, s, workdir, exe, ranks, timeout)
        rec["grain"], rec["dx"], rec["release"] = grain, dx, release
        with lock:
            runs.append(rec)
            store.parent.mkdir(parents=True, exist_ok=True)
            store.write_text(json.dumps({"runs": runs}, indent=1) + "\n")
        u = rec["observables"].get("u_terminal")
        progress(f"{grain} release {release} dx {dx * 1e3:g} mm Sk {sk:g}: u = {u if u is None else f'{u:.4f}'} m/s, "
                 f"{rec['cost']['core_s']:.0f} core-s" + ("" if rec["stable"] else f" STOPPED {rec['stop_reason']}"))
        return rec

    # the coarse ladder, ``jobs`` serial runs at a time (release by release), then the fine references one at a
    # time, release by release and the test grains' first in each: a check stopped part-way (a timeout, the end
    # of a session) has then the runs that judge the test grains, and a rerun reuses every stored one
    keys = [(g, sk, rel) for rel in rels for g in names for sk in sk_ladder]
    with ThreadPoolExecutor(max_workers=max(jobs, 1)) as pool:
        coarse = dict(zip(keys, pool.map(lambda k: get(k[0], dx0, k[1], 1, k[2]), keys)))
    fine = {(g, rel): get(g, dx0 / refine, 0.0, ranks_fine, rel) for rel in rels_f for g in test + cal}

    def u(r: dict[str, Any]) -> float:
        return float(r["observables"]["u_terminal"]) if r["stable"] else float("nan")

    def mean_u(rs: Sequence[dict[str, Any]]) -> tuple[float, float]:
        return release_stats([u(r) for r in rs])

    u_fine = {g: mean_u([fine[(g, rel)] for rel in rels_f]) for g in names}
    u_coarse = {(g, sk): mean_u([coarse[(g, sk, rel)] for rel in rels]) for g in names for sk in sk_ladder}
    ratio = np.array([[u_coarse[(g, sk)][0] / u_fine[g][0] for g in cal] for sk in sk_ladder])
    sk_needed, sk_stderr, bracketed = sk_for_ratio_one(list(sk_ladder), ratio)
    # Sk >= 0 (fix lbm/couple): when no Sk of the ladder reaches the fine grid's velocity the test grains run
    # at the admissible Sk nearest to the extrapolated one (a ladder end: those runs exist already)
    sk_cal = round(sk_needed, 3) if bracketed else float(min(sk_ladder, key=lambda v: abs(v - sk_needed)))
    tested = {g: [get(g, dx0, sk_cal, 1, rel) for rel in rels] for g in test}
    errors, error_stderr = {}, {}
    for g in test:
        (uc, ec), (uf, ef) = mean_u(tested[g]), u_fine[g]
        errors[g] = uc / uf - 1.0
        # relative standard errors of the two means in quadrature (independent releases)
        error_stderr[g] = float((uc / uf) * np.hypot(ec / uc, ef / uf))
    cost_fine = float(np.mean([fine[(g, rel)]["cost"]["core_s"] for g in test for rel in rels_f]))
    cost_coarse = float(np.mean([r["cost"]["core_s"] for g in test for r in tested[g]]))
    sk0 = {g: u_coarse[(g, 0.0)][0] / u_fine[g][0] - 1.0 for g in names} if 0.0 in sk_ladder else {}

    def spread(rs: Sequence[dict[str, Any]]) -> float:
        """Relative standard deviation of single releases (NaN for one)."""
        a = np.array([u(r) for r in rs])
        return float(a.std(ddof=1) / a.mean()) if a.size > 1 else float("nan")

    verdict = {
        "dx0": dx0, "refine": refine, "releases": releases, "releases_fine": releases_fine, "calibration_grains": cal, "test_grains": test,
        "sk_ladder": list(sk_ladder), "ratio_to_reference": ratio.tolist(), "sk_calibrated": sk_cal,
        "sk_in_ladder": bracketed, "sk_needed": sk_needed,
        "sk_stderr": sk_stderr, "test_errors": errors, "test_error_stderr": error_stderr,
        "max_abs_test_error": max(abs(e) for e in errors.values()),
        "sk0_errors": sk0,
        "u_fine": {g: [u(fine[(g, rel)]) for rel in rels_f] for g in names},
        "u_coarse_sk0": {g: [u(coarse[(g, 0.0, rel)]) for rel in rels] for g in names} if 0.0 in sk_ladder else {},
        "release_spread_fine": {g: spread([fine[(g, rel)] for rel in rels_f]) for g in names},
        "release_spread_coarse": {f"{g} Sk {sk:g}": spread([coarse[(g, sk, rel)] for rel in rels])
                                  for g in names for sk in sk_ladder},
        "core_s_fine": cost_fine, "core_s_coarse": cost_coarse,
        "cost_ratio": cost_fine / cost_coarse,
        "meets_claim": bool(bracketed and max(abs(e) for e in errors.values()) <= 0.03
                            and cost_fine / cost_coarse >= 16.0),
        "cpu": cpu_model(), "isa": isa(),
    }
    store.write_text(json.dumps({"verdict": verdict, "runs": runs}, indent=1) + "\n")
    return verdict
