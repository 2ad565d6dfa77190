"""``vtol-sweep``: Monte-Carlo and grid studies of seeded flights on Dask distributed (spec, runner, outputs, plots)."""
