"""Run files -> the paper's curves: tables, figures and one HTML page (``rig report``).

- `runs`: run files -> per-unit records (`PullRecord`), gaps, preparations, responses.
- `tables`: points over repeats, fits, CSV.
- `figures`: figures 2, 3, 5 and the compaction curve (matplotlib, Agg).
- `page`: one self-contained HTML page.
- `cmd`: the ``rig report`` command (`add_parser`, `run`).
"""
