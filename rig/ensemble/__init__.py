"""Simulated campaign ensembles (``rig sim ensemble``): N seeded campaigns of a protocol
per physics variant, each run through the same drivers, engine and report as
``rig run --sim`` + ``rig report``, in parallel on dask.distributed, and the distribution
of every fitted quantity against the simulator's truth.

One module per job:

- `spec`: the variants (sim configs, ``--vary`` grids), the campaigns and their seeds, the
  command that re-runs one campaign by hand;
- `campaign`: one campaign in a worker (run, report's fits, truth) -> a result dict;
- `truth`: the simulator's true value of each quantity the report fits;
- `results`: result files (atomic writes, resume);
- `cluster`: the dask side (a LocalCluster, or a scheduler by address; lost workers);
- `summary`: bias, scatter, coverage, pulls per quantity and variant -> ensemble.csv;
- `figure`: ensemble.png.
"""
