"""Orchestration of long computations: plans, parallel backends (joblib, dask), the
parts store and resume."""
