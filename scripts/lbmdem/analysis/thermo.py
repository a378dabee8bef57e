"""The thermo tables of a LIGGGHTS log or stdout: one reader for every tool of lbmdem.

A table starts at a ``Step ...`` header and ends at ``Loop time of`` (its ``run`` command ended). A row is a
line of numbers exactly as wide as its header; anything else in between is skipped: warnings, mpirun's
messages, and the line of stray bytes that LIGGGHTS 3.8's ``Error::all`` (the PUBLIC build) prints after
one ERROR line in five, from a string it has already freed (docs/fix_lbm_fluid.md, "Restrictions").
``nan``/``inf`` values are read as such, so a blown-up row keeps its place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass
class Segment:
    """One thermo table (one ``run`` command): its header and rows."""

    columns: list[str]
    rows: list[list[float]] = field(default_factory=list)
    closed: bool = False  # its ``run`` ended: LIGGGHTS printed ``Loop time of`` after the last row

    def column(self, name: str) -> list[float] | None:
        """Values of a column; ``f_ID[i]`` and ``v_name`` are also found under LIGGGHTS' header names
        ``ID[i]`` and ``name``."""
        k = self.index(name)
        if k is None:
            return None
        return [r[k] for r in self.rows if len(r) > k]

    def index(self, name: str) -> int | None:
        alias = name[2:] if name[:2] in ("f_", "v_") else name
        return next((j for j, c in enumerate(self.columns) if c in (name, alias)), None)

    def array(self) -> NDArray[np.float64]:
        """The rows as an array (rows x columns; 0 rows: shape (0, columns))."""
        return np.array(self.rows, dtype=float).reshape(-1, len(self.columns))


def read_segments(text: str, keep_empty: bool = False) -> list[Segment]:
    """Every thermo table of ``text`` in order (tables without rows only with ``keep_empty``)."""
    segments: list[Segment] = []
    current: Segment | None = None
    for line in text.splitlines():
        words = line.split()
        if words and words[0] == "Step":
            current = Segment(words)
            segments.append(current)
            continue
        if current is None or not words:
            continue
        if line.startswith("Loop time of"):
            current.closed = True
            current = None
            continue
        if len(words) != len(current.columns):
            continue
        try:
            current.rows.append([float(w) for w in words])
        except ValueError:
            continue
    return segments if keep_empty else [s for s in segments if s.rows]


def last_table(text: str) -> tuple[list[str], NDArray[np.float64]]:
    """Header and rows of the last thermo table (([], an empty array) when there is none)."""
    segments = read_segments(text, keep_empty=True)
    if not segments:
        return [], np.zeros((0, 0))
    return segments[-1].columns, segments[-1].array()


def trailing_tables(text: str) -> tuple[list[str], NDArray[np.float64]]:
    """The rows of the last tables that share the last header, in order: the consecutive ``run`` commands
    of one thermo style (a different header in between starts afresh)."""
    segments = read_segments(text, keep_empty=True)
    if not segments:
        return [], np.zeros((0, 0))
    cols = segments[-1].columns
    k = len(segments)
    while k > 0 and segments[k - 1].columns == cols:
        k -= 1
    rows = [r for s in segments[k:] for r in s.rows]
    return cols, np.array(rows, dtype=float).reshape(-1, len(cols))


def has_nonfinite(text: str) -> bool:
    """A NaN or Inf in a thermo row (a blow-up must stop the run before it reaches the output)."""
    return any(not math.isfinite(v) for s in read_segments(text) for r in s.rows for v in r)
