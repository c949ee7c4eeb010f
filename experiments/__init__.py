"""Experiments: the paper's evaluation (Section V, Fig. 4) and sweeps beyond it.

Every allocation method implements `experiments.allocation.Method`: given a `Problem` (the
scenario, the robots' cost models, the hexagons the SO requests, seeds) it returns an
`Allocation` (per robot the hexagons in mapping order, plus the contracts: who is paid what).
`experiments.runner` executes an allocation in the simulation and turns it into one `RunRecord`
(a CSV row), so every method, including the full-stack mode on the devnet, is measured the same
way. See `experiments/README.md`.
"""
