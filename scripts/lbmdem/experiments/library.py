"""Template libraries for the experiment decks.

``load_library(path)`` reads a folder of LIGGGHTS multisphere template files
(``x y z r`` per line, SI metres), with its metadata CSV when present (per-grain
volume, d_o, S_f and principal axes; column names are matched loosely), as
written by ``lbmdem templates``.  Missing descriptors are computed here
(Monte Carlo union volume, approximate minimum-volume bounding box).

``synthetic_library(n)`` makes natural-looking gravel clusters (20 overlapping
spheres in an irregular ellipsoid with axis ratios 1 : 0.8 : 0.6, i.e. Corey
factor ~0.67, d_o ~ 3.9 mm with a 10 % spread) for quick runs and tests when no
scanned library is at hand.

``choose(library, n_grains, max_uses)`` picks how many of each template to
insert (each used at most ``max_uses`` times, as in the paper).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from lbmdem.analysis.multisphere import Template, union_volume

TEMPLATE_SUFFIXES = (".txt", ".multisphere", ".ms", ".dat")
DEFAULT_LIBRARY = Path(__file__).resolve().parents[3] / "multisphere_templates"  # the shipped library


def _find(row: dict[str, str], *names: str) -> str | None:
    low = {k.strip().lower(): v for k, v in row.items() if k is not None}
    for n in names:
        if n in low and low[n] not in ("", None):
            return low[n]
    return None


def _vec(row: dict[str, str], base: str) -> np.ndarray | None:
    for pat in ("{b}_{c}", "{b}{c}", "{b}.{c}", "{b}[{c}]"):
        vals = [_find(row, pat.format(b=base, c=c)) for c in "xyz"]
        if all(v is not None for v in vals):
            return np.array([float(v) for v in vals])  # type: ignore[arg-type]
    return None


def read_template_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            rows.append([float(v) for v in line.replace(",", " ").split()[:4]])
    a = np.array(rows, float)
    if a.ndim != 2 or a.shape[1] != 4:
        raise ValueError(f"{path}: expected 'x y z r' per line")
    return a[:, :3], a[:, 3]


@dataclass
class LibraryEntry:
    template: Template
    path: Path  # template file (x y z r)
    S_f: float
    # inertia tensor per unit density about the union centroid (m^5: Ixx, Ixy, Ixz, Iyy, Iyz, Izz) from the
    # library metadata, when the template file is centred on that centroid; lets the decks hand LIGGGHTS
    # the exact mass and inertia (no Monte Carlo at set-up)
    inertia: np.ndarray | None = None

    @property
    def name(self) -> str:
        return self.template.name


def _library_metadata(folder: Path) -> dict[str, dict[str, str]]:
    meta: dict[str, dict[str, str]] = {}
    for csv_path in sorted(folder.rglob("*.csv")):
        with open(csv_path, newline="") as fh:
            for row in csv.DictReader(fh):
                key = _find(row, "name", "grain", "template", "id", "file", "template_file")
                if key is not None:
                    meta[Path(key).stem] = row
    return meta


def library_diameters(folder: str | Path) -> dict[str, float]:
    """d_o of every template of a library from its metadata CSV alone (no template is read)."""
    out = {}
    for stem, row in _library_metadata(Path(folder)).items():
        d = _find(row, "d_eq_union", "d_o", "do", "d_o_m", "deq", "d_eq")
        if d is not None:
            out[stem] = float(d)
    return out


def load_library(folder: str | Path, limit: int | None = None, names: Sequence[str] | None = None) -> list[LibraryEntry]:
    """Templates of a library folder (metadata CSV used when present); only those called ``names`` if given."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"template library {folder} does not exist")
    files = {p.stem: p for p in sorted(folder.rglob("*")) if p.suffix in TEMPLATE_SUFFIXES and p.is_file()
             and (names is None or p.stem in names)}
    meta = _library_metadata(folder)
    out: list[LibraryEntry] = []
    for stem, path in files.items():
        try:
            c, r = read_template_file(path)
        except ValueError:
            continue
        row = meta.get(stem, {})
        vol = _find(row, "union_volume", "volume", "volume_m3", "vol", "v")
        d_o = _find(row, "d_eq_union", "d_o", "do", "d_o_m", "deq", "d_eq")
        axes = [_vec(row, f"e{i}") for i in (1, 2, 3)]
        lens = [_find(row, f"{k}_ms") or _find(row, k) for k in ("a", "b", "c")]
        kw: dict[str, object] = {}
        if vol is not None:
            kw["volume"] = float(vol)
        if d_o is not None:
            kw["d_o"] = float(d_o)
        if all(a is not None for a in axes) and all(v is not None for v in lens):
            kw["axes"] = np.vstack(axes)
            kw["lengths"] = np.array([float(v) for v in lens])  # type: ignore[arg-type]
        t = Template(stem, c, r, **kw)  # type: ignore[arg-type]
        sf = _find(row, "sf_ms", "s_f", "sf", "corey", "corey_shape_factor")
        inertia = [_find(row, k.lower()) for k in ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")]
        centred = "centred on the union centroid" in path.read_text().split("\n", 1)[0]
        out.append(LibraryEntry(t, path, float(sf) if sf is not None else t.corey_shape_factor,
                                np.array([float(v) for v in inertia]) if centred and vol is not None and
                                all(v is not None for v in inertia) else None))
        if limit is not None and len(out) >= limit:
            break
    if not out:
        raise FileNotFoundError(f"no template files ({', '.join(TEMPLATE_SUFFIXES)}) in {folder}")
    return out


def synthetic_template(name: str, d_o: float = 3.9e-3, n_spheres: int = 20, ratios: Sequence[float] = (1.0, 0.8, 0.6),
                       seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres/radii of an irregular ellipsoidal cluster with volume-equivalent diameter ~d_o."""
    rng = np.random.default_rng(seed)
    ax = np.asarray(ratios, float) * (1 + 0.08 * rng.normal(size=3))
    ax = np.sort(ax)[::-1]
    # candidate centres inside the ellipsoid; radius = distance to its (bumpy) surface
    u = rng.normal(size=(800, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    bump = 1 + 0.06 * np.sin(3 * u[:, 0] + rng.random() * 6) * np.cos(2 * u[:, 1] + rng.random() * 6)
    surf = u * ax * bump[:, None]
    pts = rng.normal(size=(1500, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    cand = pts * rng.random((1500, 1)) ** (1 / 3) * ax * 0.85
    rad = np.sqrt(((cand[:, None, :] - surf[None, :, :]) ** 2).sum(-1)).min(axis=1)
    chosen = [int(np.argmax(rad))]
    for _ in range(n_spheres - 1):
        c = cand[chosen]
        r = rad[chosen]
        # coverage gain proxy: the candidate's radius minus its overlap with the nearest chosen sphere
        dist = np.linalg.norm(cand[:, None] - c[None], axis=2) - r[None]
        gain = np.minimum(rad, np.clip(dist.min(axis=1) + rad, 0, None))
        gain[chosen] = -1
        chosen.append(int(np.argmax(gain * (0.7 + 0.3 * rng.random(gain.size)))))
    c, r = cand[chosen], rad[chosen]
    vol = union_volume(c, r, n_samples=30000, seed=seed)
    s = d_o / (6 * vol / math.pi) ** (1 / 3)
    c = c * s
    c -= c.mean(0)
    return c, r * s


def synthetic_library(n: int, folder: str | Path | None = None, d_o: float = 3.9e-3, spread: float = 0.1,
                      n_spheres: int = 20, seed: int = 0) -> list[LibraryEntry]:
    """n synthetic gravel templates; written as ``<folder>/syn_XXXX.txt`` when a folder is given."""
    rng = np.random.default_rng(seed)
    out = []
    if folder is not None:
        Path(folder).mkdir(parents=True, exist_ok=True)
    for k in range(n):
        name = f"syn_{k:04d}"
        d = d_o * float(np.clip(1 + spread * rng.normal(), 0.6, 1.5))
        c, r = synthetic_template(name, d, n_spheres, seed=seed * 100003 + k)
        path = Path(folder) / f"{name}.txt" if folder is not None else Path(f"{name}.txt")
        if folder is not None:
            write_template(path, c, r)
        t = Template(name, c, r)
        out.append(LibraryEntry(t, path, t.corey_shape_factor))
    return out


def write_template(path: str | Path, centers: np.ndarray, radii: np.ndarray) -> Path:
    path = Path(path)
    with open(path, "w") as fh:
        fh.write("# x y z r (m)\n")
        for (x, y, z), r in zip(centers, radii):
            fh.write(f"{x:.9e} {y:.9e} {z:.9e} {r:.9e}\n")
    return path


def choose(library: Sequence[LibraryEntry], n_grains: int, max_uses: int = 3, seed: int = 0) -> list[tuple[int, int]]:
    """(template index, count) pairs totalling n_grains, each count <= max_uses, shapes as distinct as possible."""
    if n_grains > max_uses * len(library):
        raise ValueError(f"{n_grains} grains need at least {math.ceil(n_grains / max_uses)} templates "
                         f"(max {max_uses} uses each); the library has {len(library)}")
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(library))
    counts = np.zeros(len(library), int)
    k = 0
    while counts.sum() < n_grains:
        counts[order[k % len(order)]] += 1
        k += 1
    return [(int(i), int(counts[i])) for i in range(len(library)) if counts[i] > 0]


def primes_above(start: int, n: int) -> list[int]:
    """n primes > start (LIGGGHTS seeds must be primes > 10000)."""
    out: list[int] = []
    c = start + 1
    while len(out) < n:
        if c > 1 and all(c % p for p in range(2, int(c**0.5) + 1)):
            out.append(c)
        c += 1
    return out


def filter_sizes(lib: Sequence[LibraryEntry], rel: tuple[float, float] = (0.6, 1.6)) -> list[LibraryEntry]:
    """Templates whose d_o lies within rel x the median d_o (sieved gravel; keeps the DEM time step sane)."""
    d = np.array([float(e.template.d_o) for e in lib])
    med = float(np.median(d))
    return [e for e, x in zip(lib, d) if rel[0] * med <= x <= rel[1] * med]
