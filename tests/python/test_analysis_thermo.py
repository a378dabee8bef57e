"""lbmdem.analysis.thermo, the one reader of LIGGGHTS thermo tables (status, log_thermo, the map's scenes and
its NaN check use it): hand-written logs with the lines that real ones interleave."""

from __future__ import annotations

import math

import numpy as np

from lbmdem.accuracy.sweep import nan_in_thermo
from lbmdem.analysis.thermo import has_nonfinite, last_table, read_segments, trailing_tables

# two runs of one thermo style, a third of another; a warning inside a table, the stray line LIGGGHTS 3.8
# prints after some ERROR lines (bytes of a freed string: here empty and garbage), a short row, a text row
LOG = """LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0)
Step Atoms v_zz f_lbm[6]
       0       20  0.1   0
     100       20  0.2   0.01
WARNING: Fix lbm/fluid: something worth knowing (fix_lbm_fluid.cpp:1)
     200       20  0.3   0.02
Loop time of 1.5 on 2 procs for 200 steps with 20 atoms
Step Atoms v_zz f_lbm[6]
     200       20  0.3   0.02
     300       20  0.4
\x01\x7f\x1b
     400       20  0.5   0.03
Loop time of 0.5 on 2 procs for 200 steps with 20 atoms
Step Time zz
     400  0.4 0.5

     500  0.5 abc
     600  0.6 0.7
"""


def test_tables_rows_and_columns() -> None:
    seg = read_segments(LOG)
    assert [len(s.rows) for s in seg] == [3, 2, 2] and [s.closed for s in seg] == [True, True, False]
    assert seg[0].column("v_zz") == [0.1, 0.2, 0.3] and seg[1].column("f_lbm[6]") == [0.02, 0.03]
    assert seg[2].column("Time") == [0.4, 0.6] and seg[2].column("f_lbm[6]") is None
    assert seg[2].array().shape == (2, 3)


def test_last_and_trailing_tables() -> None:
    cols, rows = last_table(LOG)
    assert cols == ["Step", "Time", "zz"] and rows[:, 0].tolist() == [400, 600]
    # the last header's tables in a row: only the last one here (another header came before it)
    cols, rows = trailing_tables(LOG)
    assert cols == ["Step", "Time", "zz"] and rows.shape == (2, 3)
    head = LOG[: LOG.index("Step Time")]
    cols, rows = trailing_tables(head)
    assert cols[1:] == ["Atoms", "v_zz", "f_lbm[6]"] and rows[:, 0].tolist() == [0, 100, 200, 200, 400]
    assert last_table("no table here")[1].shape == (0, 0) and trailing_tables("")[0] == []
    # a header without rows is the last table (no rows), not the one before it
    cols, rows = last_table(head + "Step A B\n")
    assert cols == ["Step", "A", "B"] and rows.shape == (0, 3)


def test_nonfinite_rows_are_seen_and_other_words_are_not() -> None:
    assert not has_nonfinite(LOG) and not nan_in_thermo(LOG)
    for bad in ("nan", "-nan", "inf", "-inf", "NaN"):
        text = LOG.replace("     600  0.6 0.7", f"     600  0.6 {bad}")
        assert has_nonfinite(text) and nan_in_thermo(text), bad
        assert math.isnan(last_table(text)[1][-1, 2]) or np.isinf(last_table(text)[1][-1, 2])
    # "nan" outside a table row (a message, an error line) is no blow-up
    assert not has_nonfinite(LOG + "ERROR: Fix lbm/fluid: density is nan at step 3 (fix_lbm_fluid.cpp:9)\n")
