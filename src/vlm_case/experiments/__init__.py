"""Experiments at scale: many runs as values, swept into a result store.

:mod:`~vlm_case.experiments.runs` (a run as a value, its key, executing it),
:mod:`~vlm_case.experiments.sweep` (what a store lacks, run and stored as each finishes) on
the local or Ray :mod:`~vlm_case.experiments.executors`, the DuckDB
:mod:`~vlm_case.experiments.store`; :mod:`~vlm_case.experiments.bench` replays a recorded
episode through every MPC solver mode. The studies beyond the paper are
:mod:`vlm_case.experiments.studies` (each a sweep and its analysis); the scenarios are
:mod:`vlm_case.scenarios`, the tables, figures and report :mod:`vlm_case.analysis`.
"""
