"""Error against cost: the Pareto front of each scene and its figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

Record = dict[str, Any]


def measured(records: Sequence[Record], scene: str) -> list[Record]:
    """Stable records of a scene that have an error (the reference itself has error 0)."""
    return [r for r in records if r["scene"] == scene and r["stable"] and r.get("error") is not None]


def judged_against_correlation(scene: str) -> bool:
    from lbmdem.accuracy.planner import CORRELATION_ERROR_SCENES

    return scene in CORRELATION_ERROR_SCENES


def as_planned(records: Sequence[Record], scene: str) -> list[Record]:
    """The records with the error the planner judges the scene by: for a scene whose finest runs are not
    converged (planner.CORRELATION_ERROR_SCENES) |u / u_correlation - 1|, the finest run a point like the
    others; otherwise unchanged."""
    if not judged_against_correlation(scene):
        return list(records)
    return [{**r, "error": abs(float(r["error_vs_correlation"])), "is_reference": False}
            if r["scene"] == scene and r.get("error_vs_correlation") is not None else r for r in records]


def front(records: Sequence[Record]) -> list[Record]:
    """Pareto-optimal records: no other record is both cheaper (core-seconds per simulated second) and at
    least as accurate. Sorted by cost."""
    rs = sorted(records, key=lambda r: (r["cost"]["core_s_per_sim_s"], r["error"]))
    out: list[Record] = []
    best = np.inf
    for r in rs:
        if r["error"] < best:
            out.append(r)
            best = r["error"]
    return out


def plot_scene(records: Sequence[Record], scene: str, title: str, out: Path) -> Path | None:
    """Error against cost for one scene, the front joined; unstable runs marked at the top edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import textwrap

    against_correlation = judged_against_correlation(scene)
    records = as_planned(records, scene)
    every = measured(records, scene)
    refs = [r for r in every if r.get("is_reference")]
    ok = [r for r in every if not r.get("is_reference")]
    bad = [r for r in records if r["scene"] == scene and not r["stable"]]
    if not ok:
        return None
    fr = front(ok)
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    floor = min((r["error"] for r in ok if r["error"] > 0), default=1e-4) / 3.0
    for r in refs:  # error 0 by construction: a star at the bottom edge
        ax.scatter(r["cost"]["core_s_per_sim_s"], floor, marker="*", s=90, color="C0", zorder=3,
                   label=f"reference ({r['label']}, error 0 by definition)")
    families = {"d_dx": "o", "mach": "s", "precision": "^", "other": "x"}
    for r in ok:
        lab = r["label"]
        fam = "other"
        for k in ("precision", "mach", "d_dx"):
            if k in lab:
                fam = k
                break
        ax.scatter(r["cost"]["core_s_per_sim_s"], max(r["error"], floor), marker=families[fam], color="0.55",
                   s=22, zorder=2)
    xs = [r["cost"]["core_s_per_sim_s"] for r in fr]
    ys = [max(r["error"], floor) for r in fr]
    ax.plot(xs, ys, "-o", color="C3", lw=1.5, ms=5, zorder=3, label="Pareto front")
    for r in fr:
        ax.annotate(r["label"].replace(" mass_conserving=True", ""), (r["cost"]["core_s_per_sim_s"],
                    max(r["error"], floor)), fontsize=6.5, xytext=(4, 3), textcoords="offset points")
    if bad:
        top = max(max(r["error"] for r in ok) * 2, 0.2)
        ax.scatter([r["cost"]["core_s_per_sim_s"] for r in bad], [top] * len(bad), marker="v", color="k",
                   s=30, label="stopped (unstable)", zorder=3)
    for fam, m in families.items():
        ax.scatter([], [], marker=m, color="0.55", label={"d_dx": "resolution", "mach": "Mach", "precision":
                                                          "single precision", "other": "other knob"}[fam])
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("cost [core-seconds per simulated second]")
    ax.set_ylabel("relative error against the correlation" if against_correlation
                  else "relative error against the reference run")
    ax.set_title("\n".join(textwrap.wrap(title, 95)), fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
