"""From finished runs (deck folders with their dumps) to the paper's numbers and figures.

Every ``analyse_*`` function reads a deck folder (deck.json + post/ dumps),
writes ``results.json`` and the figures (PNG + PDF) into ``out`` and returns
the results as a dict.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from lbmdem.analysis import calibration, flume, orientation, plots, repose, settling
from lbmdem.analysis.dump import Frame, iter_frames, read_frames
from lbmdem.analysis.multisphere import Template, quat_to_matrix, reconstruct_bodies
from lbmdem.experiments.decks import Deck

PAPER = {
    "repose_sim_deg": 37.0, "repose_exp_deg": 38.0,
    "settling_resolution": {"dx0": 0.254, "dx0/2": 0.276, "dx0/5": 0.280}, "settling_exp": 0.286,
    "sk_calibrated": 0.70, "C_star": {"0.55": 1.55, "0.00": 1.92},
    "flight_time_s": 0.17, "rotations_per_flight": 5.7,
}


def _write(out: Path, name: str, data: dict[str, object]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / name
    p.write_text(json.dumps(data, indent=2, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
    return p


def deck_templates(deck: Deck, library: str | Path | None = None) -> list[Template]:
    """Templates in clumptype order (type k = index k-1), with the metadata volume.

    A template file is looked up where the deck names it (relative to the deck folder) and, for a run
    folder copied elsewhere (the deck's ``-var lib DIR``), by its name in ``library`` and then in the
    shipped library. Single-sphere entries without a file are the reference flume's spheres; a
    multi-sphere template whose file is nowhere is an error (never silently a sphere)."""
    from lbmdem.experiments.library import DEFAULT_LIBRARY

    out = []
    for info in deck.meta["templates"]:  # type: ignore[union-attr]
        rel = str(info.get("file", f"templates/{info['name']}.txt"))
        candidates = [deck.folder / rel] + [Path(d) / Path(rel).name for d in (library, DEFAULT_LIBRARY) if d]
        path = next((c for c in candidates if c.is_file()), None)
        if path is not None:
            t = Template.from_file(path, volume=float(info["volume"]))
        elif int(info.get("n_spheres", 1)) == 1:  # spheres of the reference flume
            t = Template(str(info["name"]), [[0, 0, 0]], [float(info["d_o"]) / 2], volume=float(info["volume"]))
        else:
            raise FileNotFoundError(f"{deck.folder}: template {info['name']} ({info.get('n_spheres')} spheres) not "
                                    f"found as {', '.join(map(str, candidates))}; pass the library the run used "
                                    "(--library DIR)")
        out.append(t)
    return out


def deck_types(deck: Deck, clumptype: np.ndarray, mass: np.ndarray | None) -> np.ndarray:
    """Deck-wide template numbers (1-based, the order of deck.meta["templates"]) of bodies with LIGGGHTS
    clumptypes ``clumptype``. Decks that define their templates in batches (decks.TEMPLATE_BATCH) reuse the
    types 1..K in every batch; there the body's mass (dump column c_cm, exact: the decks pass LIGGGHTS
    the templates' masses) picks the batch."""
    info = deck.meta.get("templates", [])
    if not info or not any(int(t.get("batch", 1)) > 1 for t in info):  # type: ignore[union-attr]
        return clumptype
    if mass is None:
        raise ValueError(f"{deck.folder}: the deck defines its templates in batches but its body dump has no "
                         "masstotal column (c_cm); regenerate the deck")
    out = np.empty_like(clumptype)
    for k, (ct, m) in enumerate(zip(clumptype, mass)):
        cand = [t for t in info if int(t["batch_type"]) == int(ct)]  # type: ignore[index]
        if not cand:
            raise ValueError(f"{deck.folder}: body of clumptype {ct} has no template in deck.json")
        best = min(cand, key=lambda t: abs(float(t["mass"]) - float(m)))  # type: ignore[index]
        out[k] = int(best["type"])  # type: ignore[index]
    return out


# ---------------------------------------------------------------- repose
def analyse_repose(folder: str | Path, out: str | Path | None = None, n_sectors: int = 8) -> dict[str, object]:
    deck = Deck.load(folder)
    out = Path(out or deck.folder / "analysis")
    dump = deck.folder / deck.dumps.get("final", "post/final.dump")
    if not dump.exists():  # a run stopped before its end: the last periodic sphere dump
        frames = read_frames(str(deck.folder / deck.dumps["atoms"]))
        fr = frames[-1]
    else:
        fr = read_frames(dump)[-1]
    spheres = bool(deck.meta.get("spheres", False))
    grains = fr["type"] == 1
    x, y, z, r = fr["x"][grains], fr["y"][grains], fr["z"][grains], fr["radius"][grains]
    if spheres:  # plain sphere atoms (no mol column): one body per atom
        n_bodies = int(grains.sum())
    else:
        n_bodies = int(np.unique(fr["mol"][grains]).size) if fr.has("mol") else -1
    table_top = float(deck.meta.get("table_sphere_r", 0.0))  # type: ignore[arg-type]
    if x.size == 0:
        raise ValueError(f"{dump}: no poured {'spheres' if spheres else 'grains'} left on the table (no pile)")
    res = repose.repose_angle(x, y, z, r, center=(0.0, 0.0), base=table_top, n_sectors=n_sectors)
    # the paper's 37/38 degrees are the grains' angle: no reference line for the glass spheres
    figs = plots.plot_repose_profile(np.hypot(x, y), z + r, res, out / "repose_profile",
                                     paper_angle=None if spheres else PAPER["repose_sim_deg"])
    data = {"angle_deg": res.angle_deg, "stderr_deg": res.stderr_deg, "sector_angles_deg": res.sector_angles_deg,
            "height_m": res.height, "n_bodies_on_table": n_bodies, "n_poured": deck.meta.get("n_grains"),
            "mu_s": float(np.tan(np.radians(res.angle_deg))), "spheres": spheres,
            "paper_sim_deg": PAPER["repose_sim_deg"], "paper_exp_deg": PAPER["repose_exp_deg"],  # the grains' angle
            "figures": [str(f) for f in figs]}
    _write(out, "results.json", data)
    return data


# ---------------------------------------------------------------- body time series
def body_series(deck: Deck, every: int = 1, tmin_s: float | None = None) -> dict[str, np.ndarray]:
    """Per-body time series from the bodies dumps: t (nt,), ids (n,), type (n,), x, v, omega, f (nt, n, 3), quat (nt, n, 4)."""
    tmin = None if tmin_s is None else int(tmin_s / deck.dt)
    ts, X, V, W, Fo, Q = [], [], [], [], [], []
    ids = types = None
    frames = [fr.sorted_by("c_cid") for fr in iter_frames(str(deck.folder / deck.dumps["bodies"]), every=every,
                                                          tmin=tmin) if fr.n > 0]
    # The bodies of the run: those present in at least half of the frames. Frames
    # that lack one of them (still being inserted, or lost) are skipped; bodies
    # that appear later (insert/pack topping the region up when a body's centre
    # is momentarily outside it at a periodic face) are left out.
    seen: dict[int, int] = {}
    for fr in frames:
        for i in fr["c_cid"].astype(np.int64):
            seen[int(i)] = seen.get(int(i), 0) + 1
    keep_ids = np.array(sorted(i for i, c in seen.items() if 2 * c >= len(frames)), dtype=np.int64)
    for fr in frames:
        fid = fr["c_cid"].astype(np.int64)  # sorted
        if keep_ids.size == 0 or not np.isin(keep_ids, fid).all():
            continue
        if fr.n != keep_ids.size:
            fr = fr.subset(np.searchsorted(fid, keep_ids))
        if ids is None:
            ids = fr["c_cid"].astype(np.int64)
            types = deck_types(deck, fr["c_ctype"].astype(np.int64), fr["c_cm"] if fr.has("c_cm") else None)
        ts.append(fr.timestep * deck.dt)
        X.append(fr.cols("c_cx[1]", "c_cx[2]", "c_cx[3]"))
        V.append(fr.cols("c_cv[1]", "c_cv[2]", "c_cv[3]"))
        W.append(fr.cols("c_cw[1]", "c_cw[2]", "c_cw[3]") if fr.has("c_cw[1]") else np.zeros((fr.n, 3)))
        Fo.append(fr.cols("c_cf[1]", "c_cf[2]", "c_cf[3]") if fr.has("c_cf[1]") else np.zeros((fr.n, 3)))
        # plain spheres (glass-sphere flume) have no orientation: identity quaternions
        Q.append(fr.cols("c_cq[1]", "c_cq[2]", "c_cq[3]", "c_cq[4]") if fr.has("c_cq[1]")
                 else np.tile([1.0, 0.0, 0.0, 0.0], (fr.n, 1)))
    if ids is None:
        raise FileNotFoundError(f"no body data in {deck.folder / deck.dumps['bodies']}")
    return {"t": np.array(ts), "ids": ids, "type": types, "x": np.array(X), "v": np.array(V), "omega": np.array(W),
            "f": np.array(Fo), "quat": np.array(Q)}


def body_frame_offsets(deck: Deck, series: dict[str, np.ndarray], templates: Sequence[Template]) -> np.ndarray:
    """Per body the constant rotation M with R_template->world(t) = R_quat(t) M.

    LIGGGHTS' quaternion rotates the body's principal-inertia frame; M is found
    once by a Kabsch fit of the template on the first sphere dump that has all
    bodies, so orientations follow from the (frequent) body dumps alone.
    """
    ids = series["ids"]
    for fr in iter_frames(str(deck.folder / deck.dumps["atoms"])):
        g = fr["mol"] > 0
        sub = Frame(fr.timestep, fr.box, fr.columns, fr.data[g], fr.kind, fr.source, fr.periodic)
        if np.unique(sub["mol"]).size != ids.size:
            continue
        bt = {int(i): int(t) - 1 for i, t in zip(ids, series["type"])}
        bodies = reconstruct_bodies(sub, templates, bt)
        # the body dump of the same step
        for bf in iter_frames(str(deck.folder / deck.dumps["bodies"]), tmin=fr.timestep, tmax=fr.timestep):
            bf = bf.sorted_by("c_cid")
            Rq = quat_to_matrix(bf.cols("c_cq[1]", "c_cq[2]", "c_cq[3]", "c_cq[4]"))
            order = np.searchsorted(bodies.ids, bf["c_cid"].astype(np.int64))
            return np.einsum("mji,mjk->mik", Rq, bodies.rotation[order])
    raise FileNotFoundError("no sphere dump with all bodies (needed for orientations)")


# ---------------------------------------------------------------- settling
def settling_run(folder: str | Path) -> dict[str, object]:
    deck = Deck.load(folder)
    s = body_series(deck)
    t, z = s["t"], s["x"][:, 0, 2]
    d_o = float(deck.meta["d_o"])  # type: ignore[arg-type]
    fit = settling.terminal_velocity(t - t[0], z, z_floor=0.0, bottom_margin=3 * d_o, tol=0.05)
    return {"grain": deck.meta["grain"], "dx": deck.meta["dx"], "Sk": deck.meta["Sk"], "d_o": d_o,
            "S_f": deck.meta["S_f"], "w_s": fit.w_s, "w_s_err": fit.stderr, "reached": fit.reached,
            "t": (t - t[0]).tolist(), "z": z.tolist()}


def sweep_resolution(runs: Sequence[dict[str, object]]) -> float:
    """The grid spacing of the Sk sweep: the one with the most distinct Sk values (ties: the coarsest)."""
    by: dict[float, set[float]] = {}
    for r in runs:
        by.setdefault(float(r["dx"]), set()).add(float(r["Sk"]))  # type: ignore[arg-type]
    return max(by, key=lambda dx: (len(by[dx]), dx))


def dietrich_target(runs: Sequence[dict[str, object]], roundness: float = 3.5) -> float:
    """Mean Dietrich (1982) natural-grain settling velocity of the distinct grains of ``runs``.

    The calibration target when no measurement of these very grains exists:
    each grain's nominal diameter d_o and Corey shape factor S_f, Powers
    roundness 3.5 (natural sediment).
    """
    grains = {str(r["grain"]): (float(r["d_o"]), float(r["S_f"])) for r in runs}  # type: ignore[arg-type]
    if not grains:
        raise ValueError("no settling runs to take a Dietrich target from")
    return float(np.mean([settling.dietrich_natural_velocity(d, sf, roundness) for d, sf in grains.values()]))


def is_dietrich_target(target: float | str) -> bool:
    """True for the calibration target 'dietrich' (any case), see resolve_target()."""
    return isinstance(target, str) and target.strip().lower() == "dietrich"


def resolve_target(target: float | str, runs: Sequence[dict[str, object]]) -> float:
    """A calibration target in m/s: a number, or 'dietrich' for dietrich_target() of the dx0 runs."""
    if is_dietrich_target(target):
        dx0 = sweep_resolution(runs)
        return dietrich_target([r for r in runs if float(r["dx"]) == dx0])  # type: ignore[arg-type]
    return float(target)


def analyse_settling(folders: Sequence[str | Path], out: str | Path, target: float | str = 0.286,
                     method: str = "dietrich") -> dict[str, object]:
    """Terminal velocities of all runs, grouped by (dx, Sk); C_D,settle, C_o, C*; Sk calibration when possible.

    Every run also gets ``w_dietrich``, Dietrich's (1982) natural-grain velocity
    for its d_o and S_f (P = 3.5); ``target`` is a velocity or 'dietrich'.
    """
    out = Path(out)
    runs = []
    seen: set[tuple[str, float, float]] = set()
    for f in folders:
        try:
            r = settling_run(f)
            key = (str(r["grain"]), float(r["dx"]), float(r["Sk"]))  # type: ignore[arg-type]
            if key in seen:  # the same run listed twice (resolution and Sk studies share dx0, Sk = 0)
                continue
            seen.add(key)
            runs.append(r)
        except (FileNotFoundError, ValueError, KeyError) as exc:
            runs.append({"folder": str(f), "error": str(exc)})
    ok = [r for r in runs if "error" not in r]
    for r in ok:
        r["w_dietrich"] = settling.dietrich_natural_velocity(float(r["d_o"]), float(r["S_f"]))  # type: ignore[arg-type]
    groups: dict[tuple[float, float], list[dict[str, object]]] = {}
    for r in ok:
        groups.setdefault((float(r["dx"]), float(r["Sk"])), []).append(r)  # type: ignore[arg-type]
    table = []
    for (dx, sk), rs in sorted(groups.items()):
        w = np.array([float(r["w_s"]) for r in rs])  # type: ignore[arg-type]
        d = np.array([float(r["d_o"]) for r in rs])  # type: ignore[arg-type]
        sf = np.array([float(r["S_f"]) for r in rs])  # type: ignore[arg-type]
        cs = settling.c_star(float(w.mean()), float(d.mean()), float(sf.mean()), method=method)
        table.append({"dx": dx, "Sk": sk, "n": len(rs), "w_s_mean": float(w.mean()),
                      "w_s_sem": float(w.std(ddof=1) / np.sqrt(w.size)) if w.size > 1 else float("nan"),
                      "C_D_settle": cs.C_D_settle, "C_o": cs.C_o, "w_o": cs.w_o, "C_star": cs.C_star, "Re": cs.Re,
                      "w_dietrich_mean": float(np.mean([float(r["w_dietrich"]) for r in rs]))})  # type: ignore[arg-type]
    figs: list[str] = []
    if ok:
        curves = {f"{r['grain']} dx={float(r['dx']) * 1e3:g}mm Sk={r['Sk']}": (np.array(r["t"]), np.array(r["z"]))
                  for r in ok[:8]}
        figs += [str(p) for p in plots.plot_settling_curves(curves, out / "settling_height_time")]
    sk0 = [row for row in table if row["Sk"] == 0.0]
    if len(sk0) > 1:
        figs += [str(p) for p in plots.plot_settling_vs([row["dx"] * 1e3 for row in sk0], [row["w_s_mean"] for row in sk0],
                                                        [row["w_s_sem"] for row in sk0], out / "settling_vs_resolution",
                                                        "grid spacing dx (mm)",
                                                        paper=None, xlog=True)]
    result: dict[str, object] = {"table": table, "runs": [{k: v for k, v in r.items() if k not in ("t", "z")} for r in runs],
                                 "paper": PAPER, "drag_method": method, "figures": figs}
    # Sk sweep at the coarsest dx present: calibrate
    if ok:
        dx0 = sweep_resolution(ok)
        target_label = "Dietrich (1982), these grains" if is_dietrich_target(target) else "experiments"
        target = resolve_target(target, ok)
        sweep = sorted({float(r["Sk"]) for r in ok if float(r["dx"]) == dx0})  # type: ignore[arg-type]
        if len(sweep) > 1:
            rows = [row for row in table if row["dx"] == dx0]
            figs += [str(p) for p in plots.plot_settling_vs([row["Sk"] for row in rows], [row["w_s_mean"] for row in rows],
                                                            [row["w_s_sem"] for row in rows], out / "settling_vs_sk",
                                                            "shrinkage coefficient Sk (-)", target=target,
                                                            target_label=target_label)]
            grains = sorted({str(r["grain"]) for r in ok if float(r["dx"]) == dx0})
            ws = np.full((len(sweep), len(grains)), np.nan)
            for r in ok:
                if float(r["dx"]) == dx0:
                    ws[sweep.index(float(r["Sk"])), grains.index(str(r["grain"]))] = float(r["w_s"])
            try:
                cal = calibration.calibrate_sk_table(sweep, ws, target)
                result["calibration"] = {"Sk": cal.sk, "stderr": cal.stderr, "ci95": cal.ci95, "target": target,
                                         "n_grains": cal.n_grains}
            except ValueError as exc:
                result["calibration"] = {"error": str(exc)}
    _write(out, "results.json", result)
    return result


# ---------------------------------------------------------------- flume
def read_profile_blocks(path: str | Path) -> list[tuple[int, np.ndarray]]:
    """The blocks of fix lbm/fluid's ``profile N file z`` output as (DEM timestep, rows).

    The file holds blocks headed ``# lbm_step S timestep T`` of lines
    ``index position ux uy uz rho fluid_nodes [wall_fx wall_fy wall_fz]``; each block's rows are
    returned as an (n, 7) array in that column order, (n, 10) where the file has the wall faces'
    force (fix lbm/fluid since 2026-12-24).  A missing file gives no blocks.
    A run continued from restart files (``in.resume``) writes ``<stem>.<STEP>.<suffix>``
    beside the file, STEP the restart's step: those are joined in, each replacing the blocks of the
    earlier files after its STEP (written by the interrupted run past its last restart).
    """
    p = Path(path)
    parts = []
    for q in p.parent.glob(f"{p.stem}.*{p.suffix}"):
        mid = q.name[len(p.stem) + 1:len(q.name) - len(p.suffix)]
        if mid.isdigit():
            parts.append((int(mid), q))
    if not parts:
        return _profile_file_blocks(p)
    out = _profile_file_blocks(p)
    for start, q in sorted(parts):
        out = [b for b in out if b[0] <= start] + [b for b in _profile_file_blocks(q) if b[0] > start]
    return out


def _profile_file_blocks(p: Path) -> list[tuple[int, np.ndarray]]:
    if not p.exists():
        return []
    blocks: list[tuple[int, list[list[float]]]] = []
    for line in p.read_text().splitlines():
        if line.startswith("#"):
            parts = line.split()
            if "timestep" in parts:
                blocks.append((int(parts[parts.index("timestep") + 1]), []))
            continue
        v = line.split()
        if len(v) >= 7 and blocks:
            blocks[-1][1].append([float(x) for x in v[:10 if len(v) >= 10 else 7]])
    out = []
    for t, rows in blocks:
        width = 10 if rows and all(len(r) == 10 for r in rows) else 7
        out.append((t, np.array([r[:width] for r in rows], dtype=float).reshape(-1, width)))
    return out


def read_profile(path: str | Path, tmin_step: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Time-averaged streamwise fluid velocity u(z) from fix lbm/fluid's ``profile N file z`` output.

    Blocks with timestep >= tmin_step are averaged; layers without fluid nodes
    (or with a non-finite velocity) are skipped.
    """
    sums: dict[int, list[float]] = {}
    pos: dict[int, float] = {}
    for step, rows in read_profile_blocks(path):
        if tmin_step is not None and step < tmin_step:
            continue
        for k, z, ux, nodes in rows[:, [0, 1, 2, 6]]:
            if nodes <= 0 or not np.isfinite(ux):
                continue
            acc = sums.setdefault(int(k), [0.0, 0.0])
            acc[0] += ux
            acc[1] += 1
            pos[int(k)] = z
    if not sums:
        return None
    ks = sorted(sums)
    return np.array([pos[k] for k in ks]), np.array([sums[k][0] / sums[k][1] for k in ks])


def fluid_density_history(path: str | Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Mean fluid density (kg/m^3) over all fluid nodes per profile block, against DEM timestep.

    A conservative run keeps it constant up to the fluid displaced by moving
    grains (refill/removal); a steady drift means the boundary links leak mass
    (docs/coupling.md, ``lbm/couple mass_conserving``), which biases the drag.
    """
    steps, rho = [], []
    for step, rows in read_profile_blocks(path):
        nodes = rows[:, 6]
        ok = (nodes > 0) & np.isfinite(rows[:, 5])
        if ok.any():
            steps.append(step)
            rho.append(float(np.sum(rows[ok, 5] * nodes[ok]) / np.sum(nodes[ok])))
    return (np.array(steps), np.array(rho)) if steps else None


def analyse_flume(folder: str | Path, out: str | Path | None = None, t_average_from: float = 10.0,
                  every: int = 1, orientation_analysis: bool = True,
                  library: str | Path | None = None) -> dict[str, object]:
    """q*, tau* of one flume run (eqs. 1, 2, 6, 7) and, for grains, the section 3.3 statistics
    (``library``: where the run's template files are, for a run folder copied away from its deck)."""
    deck = Deck.load(folder)
    out = Path(out or deck.folder / "analysis")
    m = deck.meta
    s = body_series(deck, every=every)
    tpl = deck_templates(deck, library)
    vol = np.array([float(tpl[k - 1].volume) for k in s["type"]])
    d_o = np.array([float(tpl[k - 1].d_o) for k in s["type"]])
    d = float(np.mean(d_o))
    t = s["t"]
    t_from = min(t_average_from, float(t[0] + 0.25 * (t[-1] - t[0]))) if t[-1] < t_average_from + 1 else t_average_from
    pt = flume.reduce_flume_run(t, vol, s["v"][..., 0], s["x"], float(m["slope"]), float(m["L"]), float(m["W"]),
                                float(m["H"]), d, t_average_from=t_from, rho_s=float(m.get("rho_s", 2471.0)),
                                window=min(1.5, 0.2 * float(t[-1] - t_from)))
    q = flume.sediment_flux(vol[None, :], s["v"][..., 0], float(m["L"]), float(m["W"]))
    figs = [str(p) for p in plots.plot_series(t, {"q_s": q}, out / "flux_vs_time", "time t (s)",
                                              "sediment flux per unit width q_s (m$^2$/s)")]
    res: dict[str, object] = {"slope": m["slope"], "Sk": m["Sk"], "spheres": m.get("spheres", False), "d": d,
                              "z_bed": pt.z_bed, "bed_method": pt.bed_method, "H": pt.H, "q_s": pt.q_s,
                              "q_s_err": pt.q_s_err, "tau_b": pt.tau_b,
                              "tau_star": pt.tau_star, "q_star": pt.q_star, "q_star_err": pt.q_star_err,
                              "t_average_from": t_from, "t_end": float(t[-1])}
    rho_hist = fluid_density_history(deck.folder / deck.dumps.get("profile", "post/profile.txt"))
    if rho_hist is not None:  # mass check: a leaking run shows here before it shows in q*
        rho_t, rho_f = rho_hist[0] * deck.dt, rho_hist[1]
        res["fluid_density"] = {"first": float(rho_f[0]), "last": float(rho_f[-1]),
                                "relative_change": float(rho_f[-1] / rho_f[0] - 1.0), "t_first": float(rho_t[0]),
                                "t_last": float(rho_t[-1])}
        figs += [str(p) for p in plots.plot_series(rho_t, {"mean fluid density": rho_f}, out / "fluid_density",
                                                   "time t (s)", r"mean fluid density (kg/m$^3$)")]
    prof = [(step * deck.dt, rows) for step, rows in
            read_profile_blocks(deck.folder / deck.dumps.get("profile", "post/profile.txt"))
            if step * deck.dt >= t_from and rows.shape[1] >= 10]
    if prof:  # the bed shear stress from the fluid's momentum budget, next to eq. 7's
        try:
            sb = flume.bed_stress_budget([r for _, r in prof], pt.z_bed, float(m["slope"]), float(m["dx"]),
                                         float(m["L"]), float(m["W"]), times=np.array([tb for tb, _ in prof]))
            res["stress_budget"] = {**sb.__dict__,
                                    "tau_star": float(flume.shields(sb.tau_b, d, float(m.get("rho_s", 2471.0))))}
        except ValueError as exc:  # every block's columns NaN (not taken)
            res["stress_budget"] = {"error": str(exc)}
    if orientation_analysis and not m.get("spheres", False):
        try:
            res["orientation"] = analyse_orientation_series(deck, s, tpl, pt.z_bed, out, t_from)
        except FileNotFoundError as exc:
            res["orientation"] = {"error": str(exc)}
    res["figures"] = figs
    _write(out, "results.json", res)
    return res


def analyse_orientation_series(deck: Deck, s: dict[str, np.ndarray], tpl: Sequence[Template], z_bed: float, out: Path,
                               t_from: float, wall_margin: float = 3e-3) -> dict[str, object]:
    m = deck.meta
    sel = s["t"] >= t_from
    t = s["t"][sel]
    M = body_frame_offsets(deck, s, tpl)
    Rq = quat_to_matrix(s["quat"][sel])
    R = np.einsum("tmij,mjk->tmik", Rq, M)
    axes_t = np.stack([np.asarray(tpl[k - 1].axes) for k in s["type"]])
    axes = np.einsum("tmij,mkj->tmki", R, axes_t)
    d_o = np.array([float(tpl[k - 1].d_o) for k in s["type"]])
    z_rel = s["x"][sel][..., 2] - z_bed
    reg = orientation.classify_regime(z_rel, d_o[None, :])
    mask = orientation.away_from_walls(s["x"][sel][..., 1], (0.0, float(m["W"])), wall_margin)
    pdfs = orientation.orientation_pdfs(axes, reg, mask)
    fl = orientation.flights(t, reg == 2, rotation=R)
    prof = read_profile(deck.folder / deck.dumps.get("profile", "post/profile.txt"), int(t_from / deck.dt))
    prof_rel = (prof[0] - z_bed, prof[1]) if prof is not None else None
    ad = orientation.ascending_descending(s["v"][sel].reshape(-1, 3), reg.reshape(-1), z_rel.reshape(-1),
                                          s["f"][sel][..., 0].reshape(-1), prof_rel)
    figs = plots.plot_orientation_pdfs(pdfs, out / "orientation_pdfs")
    figs += plots.plot_timelapse(t, z_rel, out / "timelapse", float(d_o.mean()), prof_rel)
    return {"counts": pdfs.counts, "mean_projection": {k: pdfs.mean(k) for k in orientation.REGIMES},
            "flight_time_s": fl.mean_duration, "rotations_per_flight": fl.mean_rotations, "n_flights": int(fl.durations.size),
            "ascending_descending": ad.__dict__, "paper_flight_time_s": PAPER["flight_time_s"],
            "paper_rotations_per_flight": PAPER["rotations_per_flight"], "figures": [str(f) for f in figs]}


def transport_relation(runs: Sequence[dict[str, object]], out: str | Path, c_star: float, mu_s: float, mu_o: float,
                       sphere_runs: Sequence[dict[str, object]] = ()) -> dict[str, object]:
    """q*-tau* of a slope sweep, the sphere fit of eq. 5 and the collapse with tau* C*/mu*."""
    out = Path(out)
    tau = np.array([float(r["tau_star"]) for r in runs])  # type: ignore[arg-type]
    q = np.array([float(r["q_star"]) for r in runs])  # type: ignore[arg-type]
    S = np.array([float(r["slope"]) for r in runs])  # type: ignore[arg-type]
    res: dict[str, object] = {"tau_star": tau, "q_star": q, "slope": S}
    fit = None
    series = {"multisphere grains": (tau, q)}
    if sphere_runs:
        ts = np.array([float(r["tau_star"]) for r in sphere_runs])  # type: ignore[arg-type]
        qs = np.array([float(r["q_star"]) for r in sphere_runs])  # type: ignore[arg-type]
        series["spheres"] = (ts, qs)
        try:
            fit = flume.fit_transport_law(ts, qs)
            res["sphere_fit"] = fit.__dict__
        except ValueError as exc:
            res["sphere_fit"] = {"error": str(exc)}
    mus = flume.mu_star(mu_s, mu_o, S)
    x = flume.collapse(tau, c_star, mus)
    res["mu_star"] = mus
    res["collapse_x"] = x
    figs = plots.plot_transport(series, out / "qstar_vs_taustar", fit)
    cseries = {"multisphere grains": (x, q)}
    if sphere_runs:
        cseries["spheres"] = series["spheres"]
    figs += plots.plot_transport(cseries, out / "qstar_vs_collapse", fit, xlabel=r"$\tau^* C^*/\mu^*$ (-)")
    res["figures"] = [str(f) for f in figs]
    _write(out, "transport.json", res)
    return res
