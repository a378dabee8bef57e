"""How the box confines the settling sphere: the map's sphere scenes (Re 2 and 10) in wider and taller boxes.

The map's sphere boxes (6 d wide, 8-18 d tall, closed) slow the sphere; the correlation's wall factor (Di
Felice 1996) is fitted to spheres in tubes, without a floor or a lid. This study runs the same spheres at
d/dx 6 with the width 6, 12, 20 d and two heights, and compares u / u_SN (the unbounded Schiller-Naumann
velocity) with Di Felice's factor for a tube of diameter W.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from lbmdem.accuracy import sweep
from lbmdem.machine import cpu_model, isa
from lbmdem.accuracy.scenes import SphereSettling

# (Re, width / d, height / d): the map's box, a taller one, then wider ones
CASES: tuple[tuple[float, float, float], ...] = (
    (2.0, 6.0, 8.0), (2.0, 6.0, 16.0), (2.0, 12.0, 16.0), (2.0, 20.0, 8.0), (2.0, 20.0, 16.0),
    (10.0, 6.0, 12.0), (10.0, 6.0, 24.0), (10.0, 12.0, 24.0), (10.0, 20.0, 12.0), (10.0, 20.0, 24.0))


def run_walls(exe: Path, workdir: Path, store: Path, d_dx: float = 6.0, jobs: int = 2,
              progress: Callable[[str], None] = print) -> list[dict[str, Any]]:
    def one(case: tuple[float, float, float]) -> dict[str, Any]:
        re, w, h = case
        sc = SphereSettling(re, h, f"walls_re{re:g}_w{w:g}_h{h:g}", width_d=w)
        r = sweep.run_one(sc, sc.baseline.with_(d_dx=d_dx), workdir, exe)
        u = r["observables"].get("u_terminal")
        row = {"re": re, "width_d": w, "height_d": h, "d_dx": d_dx, "stable": r["stable"],
               "u_terminal": u, "u_before": r["observables"].get("u_before"), "u_sn": sc.u_sn,
               "u_over_u_sn": None if u is None else u / sc.u_sn, "di_felice_factor": sc.u_expected / sc.u_sn,
               "wall_s": r["cost"]["wall_s"]}
        progress(f"Re {re:g} W {w:g} d H {h:g} d: u/u_SN = {row['u_over_u_sn']}, Di Felice {row['di_felice_factor']:.3f}")
        return row

    with ThreadPoolExecutor(max_workers=max(jobs, 1)) as pool:
        rows = list(pool.map(one, CASES))
    store.parent.mkdir(parents=True, exist_ok=True)
    store.write_text(json.dumps({"meta": {"cpu": cpu_model(), "isa": isa(), "doc": __doc__},
                                 "runs": rows}, indent=1) + "\n")
    return rows
