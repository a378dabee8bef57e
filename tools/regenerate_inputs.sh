#!/usr/bin/env bash
# Rewrites the generated decks shipped in inputs/ (all but inputs/demo) from the
# current deck generators (scripts/lbmdem/experiments/decks.py), with the
# shipped template library. Run after changing a generator; review `git diff inputs`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export PYTHONPATH="$PWD/scripts${PYTHONPATH:+:$PYTHONPATH}"
x() { echo "+ lbmdem experiments $*"; python3 -m lbmdem experiments "$@" | tail -1; }
for scale in quick medium paper; do x repose --scale "$scale"; done
for scale in medium paper; do x repose --spheres --scale "$scale"; done
x settling --scale quick
x settling --scale paper --grains 1
for scale in quick paper; do
  x flume --scale "$scale" --sweep
  x flume --spheres --scale "$scale" --sweep
done
x flume --scale paper --slope 0.05 --sk 0
x flume --scale paper --slope 0.05 --sk 0.55
# the slopes of the paper's two Figure 4 runs, tau* = 0.113 and 0.147 by eq. 7 over the bed
# (docs/experiments.md, "Paper-scale runs")
x flume --scale paper --slope 0.056
x flume --scale paper --slope 0.073
