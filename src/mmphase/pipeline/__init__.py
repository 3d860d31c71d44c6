"""Pipelines: one run of every method (shared by the demo and campaigns), campaigns on Dask."""
