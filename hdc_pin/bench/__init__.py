"""Benchmarks (``hdc-pin bench``): one module per benchmark.

- :mod:`.rollout`: the cost of a rate evaluation and of one evaluate, against the bare centroidal map;
- :mod:`.planner`: success, evaluations and time of the planner and its baselines (:mod:`.baselines`);
- :mod:`.sweep`: goals in 10 directions at given distances, each plan verified;
- :mod:`.reach`: goals per second of reachability maps on local processes and Dask.

Timings on shared machines are noisy: every benchmark compares ratios measured in one run.
"""

from __future__ import annotations

from pathlib import Path

#: The repository's models and scenarios (benchmarks run from a checkout).
MODELS = Path(__file__).resolve().parent.parent.parent / "models"
SCENARIOS = MODELS.parent / "scenarios"
