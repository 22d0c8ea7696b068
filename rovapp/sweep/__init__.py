"""Sweeps and tuning: many deterministic lockstep demo runs, on this machine or a Dask cluster."""
