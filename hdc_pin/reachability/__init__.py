"""Reactionless reachability maps: many goals planned in parallel, on local processes or a Dask cluster.

:mod:`.goals` (goal sets), :mod:`.worker` (one goal, in a worker process),
:mod:`.runners` (local process pool, Dask client), :mod:`.cluster` (Dask
clusters for the benchmark), :mod:`.kinematic` (is a goal in the kinematic
workspace: the class of a goal not reached), :mod:`.table` (``results.csv``
and ``results.parquet``), :mod:`.store` (the map folder and resuming) and
:mod:`.map` (:func:`~hdc_pin.reachability.map.reach`, the entry point; also
``hdc_pin.reach``; :func:`~hdc_pin.reachability.map.load_map` reads a map back).
"""
