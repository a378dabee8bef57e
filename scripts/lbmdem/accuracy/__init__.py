"""Run time against error for the coupled solver (issue 15).

``scenes``: the measured scenes (a sphere settling at Re ~ 2, 10, 30; a natural grain settling; a resting bed
under the flume's driven flow). ``settings``: the knobs of fix lbm/fluid and fix lbm/couple that a map varies.
``sweep``: which runs make the map, running them, errors against the scene's converged reference, the JSON
store. ``pareto``: the error-against-cost fronts and their figures. ``stability``: the stress tests.
``planner``: the cheapest settings of the map that meet a target error. ``claim``: the paper's coarse grid +
calibrated Sk against a finer grid. Reference page: docs/accuracy_map.md.
"""
