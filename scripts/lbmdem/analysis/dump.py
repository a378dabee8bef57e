"""Streaming reader (and a small writer) for LIGGGHTS/LAMMPS text dumps.

Both ``dump custom`` (``ITEM: ATOMS id type x y z ...``) and ``dump local``
(``ITEM: ENTRIES c_a c_b[1] ...``) are read.  Files may be gzip-compressed and
may hold any number of frames; a glob pattern (``post/atoms.*.dump``) reads the
matching files in timestep order.  Frames are yielded one at a time, so files
larger than memory can be processed.

For multisphere runs, ``dump custom ... id type mol x y z vx vy vz radius``
gives per sphere the body id in the ``mol`` column (checked on LIGGGHTS-PUBLIC
3.8: with ``fix multisphere`` the ``mol`` value is the ``id_multisphere`` of the
body), and per-body data comes from ``compute ID all multisphere property
xcm|vcm|quat|id_multisphere|clumptype|masstotal`` (one property per compute)
written by ``dump local``.
"""

from __future__ import annotations

import glob
import gzip
import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterable, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray


class DumpFormatError(ValueError):
    """A dump file does not follow the ITEM: ... layout."""


@dataclass
class Frame:
    """One snapshot: ``data[:, columns.index(name)]`` is a column."""

    timestep: int
    box: NDArray[np.float64]  # (3, 2) lo/hi
    columns: list[str]
    data: NDArray[np.float64]  # (n, ncol)
    kind: str = "ATOMS"  # or "ENTRIES" for dump local
    source: str = ""
    periodic: tuple[bool, bool, bool] = (False, False, False)
    _index: dict[str, int] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {c: i for i, c in enumerate(self.columns)}

    @property
    def n(self) -> int:
        return int(self.data.shape[0])

    def has(self, name: str) -> bool:
        return name in self._index

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"column {name!r} not in dump {self.source} (have {self.columns})") from None

    def cols(self, *names: str) -> NDArray[np.float64]:
        """Columns stacked as (n, len(names))."""
        return np.column_stack([self[n] for n in names]) if names else np.empty((self.n, 0))

    def subset(self, rows: NDArray[np.int64]) -> "Frame":
        """The frame restricted to the given row indices (in that order)."""
        return Frame(self.timestep, self.box, self.columns, self.data[np.asarray(rows)], self.kind, self.source,
                     self.periodic)

    def sorted_by(self, name: str = "id") -> "Frame":
        order = np.argsort(self[name], kind="stable")
        return Frame(self.timestep, self.box, self.columns, self.data[order], self.kind, self.source,
                     self.periodic)


def _open(path: Path) -> IO[str]:
    if str(path).endswith(".gz"):
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="ascii")
    return open(path, "r", encoding="ascii")


def _expand(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    items: list[str | Path] = [paths] if isinstance(paths, (str, Path)) else list(paths)
    out: list[Path] = []
    for p in items:
        s = str(p)
        if any(ch in s for ch in "*?["):
            matches = glob.glob(s)
            out.extend(sorted((Path(m) for m in matches), key=_natural_key))
        else:
            out.append(Path(s))
    if not out:
        raise FileNotFoundError(f"no dump files match {paths!r}")
    return out


def _natural_key(p: Path) -> list[object]:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name)]


def _parse_block(lines: list[str], ncol: int, source: str) -> NDArray[np.float64]:
    if not lines:
        return np.empty((0, ncol))
    arr = np.array(" ".join(lines).split(), dtype=np.float64)
    if arr.size != len(lines) * ncol:
        raise DumpFormatError(f"{source}: expected {ncol} values per line in a block of {len(lines)} lines")
    return arr.reshape(len(lines), ncol)


def iter_frames(paths: str | Path | Sequence[str | Path], columns: Sequence[str] | None = None,
                every: int = 1, tmin: int | None = None, tmax: int | None = None) -> Iterator[Frame]:
    """Yield the frames of one or more dump files (streaming).

    columns: keep only these columns (all if None).  every: keep every n-th
    frame.  tmin/tmax: keep frames with tmin <= timestep <= tmax.  Frames that
    are skipped are not parsed (their lines are only read past).
    """
    count = 0
    for path in _expand(paths):
        with _open(path) as fh:
            while True:
                line = fh.readline()
                if not line:
                    break
                if not line.strip():
                    continue
                if not line.startswith("ITEM: TIMESTEP"):
                    raise DumpFormatError(f"{path}: expected 'ITEM: TIMESTEP', got {line.strip()!r}")
                timestep = int(fh.readline().split()[0])
                head = fh.readline()
                if not head.startswith("ITEM: NUMBER OF"):
                    raise DumpFormatError(f"{path}: expected 'ITEM: NUMBER OF ...', got {head.strip()!r}")
                n = int(fh.readline().split()[0])
                bb = fh.readline()
                if not bb.startswith("ITEM: BOX BOUNDS"):
                    raise DumpFormatError(f"{path}: expected 'ITEM: BOX BOUNDS', got {bb.strip()!r}")
                flags = bb.split()[3:6]
                periodic = tuple(f.startswith("p") for f in flags) if len(flags) == 3 else (False,) * 3
                box = np.array([[float(v) for v in fh.readline().split()[:2]] for _ in range(3)])
                hdr = fh.readline()
                if not hdr.startswith("ITEM: "):
                    raise DumpFormatError(f"{path}: expected 'ITEM: ATOMS/ENTRIES', got {hdr.strip()!r}")
                parts = hdr.split()
                kind, names = parts[1], parts[2:]
                keep = (count % every == 0) and (tmin is None or timestep >= tmin) and \
                    (tmax is None or timestep <= tmax)
                count += 1
                if not keep:
                    for _ in range(n):
                        fh.readline()
                    continue
                block = [fh.readline() for _ in range(n)]
                data = _parse_block(block, len(names), str(path))
                if columns is not None:
                    missing = [c for c in columns if c not in names]
                    if missing:
                        raise KeyError(f"{path}: columns {missing} not in dump (have {names})")
                    idx = [names.index(c) for c in columns]
                    data, names = data[:, idx], list(columns)
                yield Frame(timestep, box, list(names), data, kind, str(path), periodic)  # type: ignore[arg-type]


def read_frames(paths: str | Path | Sequence[str | Path], **kw: object) -> list[Frame]:
    """All frames in memory (see iter_frames for the keywords)."""
    return list(iter_frames(paths, **kw))  # type: ignore[arg-type]


def write_dump(path: str | Path, frames: Iterable[Frame], fmt: str = "%.9g") -> Path:
    """Write frames in the LIGGGHTS text layout (used to build synthetic test data)."""
    path = Path(path)
    opener = (lambda p: io.TextIOWrapper(gzip.open(p, "wb"), encoding="ascii")) if str(path).endswith(".gz") \
        else (lambda p: open(p, "w", encoding="ascii"))
    with opener(path) as fh:
        for fr in frames:
            noun = "ATOMS" if fr.kind == "ATOMS" else "ENTRIES"
            fh.write(f"ITEM: TIMESTEP\n{fr.timestep}\nITEM: NUMBER OF {noun}\n{fr.n}\n")
            flags = " ".join("pp" if p else "ff" for p in fr.periodic)
            fh.write(f"ITEM: BOX BOUNDS {flags}\n")
            for lo, hi in fr.box:
                fh.write(f"{lo:.9g} {hi:.9g}\n")
            fh.write(f"ITEM: {fr.kind} {' '.join(fr.columns)}\n")
            if fr.n:
                np.savetxt(fh, fr.data, fmt=fmt)
    return path


def make_frame(timestep: int, columns: dict[str, NDArray[np.float64] | Sequence[float]],
               box: Sequence[Sequence[float]] | None = None, kind: str = "ATOMS",
               periodic: tuple[bool, bool, bool] = (False, False, False)) -> Frame:
    """Build a Frame from named columns (all the same length)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[c], dtype=float) for c in names])
    b = np.asarray(box if box is not None else [[0, 1], [0, 1], [0, 1]], dtype=float)
    return Frame(int(timestep), b, names, data, kind, "", periodic)


def log_thermo(path: str | Path) -> dict[str, NDArray[np.float64]]:
    """The thermo columns of a LIGGGHTS log: the rows of its last tables that share the last header
    (thermo.trailing_tables); {} when it has none."""
    from lbmdem.analysis.thermo import trailing_tables

    cols, rows = trailing_tables(Path(path).read_text(encoding="utf-8", errors="replace"))
    if rows.shape[0] == 0:
        return {}
    return {c: rows[:, i] for i, c in enumerate(cols)}
