"""Runs of many designs: batch runs of a plan and optuna sweeps over a space of design choices.

- :mod:`~tuner.runs.plans`: a batch plan (``tuner batch PLAN.toml``) read, checked and expanded
  into tasks of plain data;
- :mod:`~tuner.runs.batch`: the tasks run, each one's records kept as it finishes (resume), and
  the harness's records, tables, manifest and README written;
- :mod:`~tuner.runs.executors`: where tasks and workers run: this process, spawned processes, a
  Dask cluster (dask imported only there);
- :mod:`~tuner.runs.sweep`: optuna sweeps (``tuner sweep SPACE.toml``; optuna imported only
  there).

Nothing here draws: figures are the caller's.
"""
