"""``python -m simulators.packing``: summary of the packing model, optional figures."""

from __future__ import annotations

import argparse

from .drag import DragModel
from .params import PackingParams
from .summary import summarize


def main(argv: list[str] | None = None) -> int:
    """Print the model's headline numbers; with ``--plot DIR`` also write PNG figures."""
    parser = argparse.ArgumentParser(prog="python -m simulators.packing", description=__doc__)
    parser.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    args = parser.parse_args(argv)
    drag = DragModel(PackingParams())
    print("\n".join(summarize(drag=drag).lines()))
    if args.plot:
        from .plots import write_figures

        for path in write_figures(args.plot, drag):
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
