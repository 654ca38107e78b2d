"""The primitives' flat-ground deltas as each model predicts them, beside the simulator's.

Run: ``.venv/bin/python benchmarks/primitive_effects_by_model.py NAME=CHECKPOINT ...``
(about 5 minutes per model on one thread). The A* baselines plan with the deltas of the
model they are given (``experiments.controllers.gnn_effects_table``, as in the paper), so
a model's deltas decide what A* plans. Prints, per source and primitive,
the mean change along the heading and to its left (m), the heading change (degrees) and the
duration (s); the first rows are the simulator-measured table
(``primitives.effect_table.load_effects_table``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tensegrity_mpc.control.astar import deltas_from_effects
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.controllers import gnn_effects_table
from tensegrity_mpc.model.checkpoint import named_checkpoints
from tensegrity_mpc.primitives.effect_table import load_effects_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", help="NAME=CHECKPOINT (or CHECKPOINT)")
    arguments = parser.parse_args()
    tables = {"simulator": load_effects_table()}
    try:
        for name, path in named_checkpoints(arguments.models).items():
            started = time.perf_counter()
            tables[name] = gnn_effects_table(path)
            print(f"{name}: measured in {time.perf_counter() - started:.0f} s", flush=True)
    except UserError as error:
        parser.error(str(error))
    print("| source | primitive | along (m) | left (m) | turn (deg) | duration (s) |")
    print("|---|---|---|---|---|---|")
    for name, table in tables.items():
        for delta in deltas_from_effects(table):
            print(
                f"| {name} | {delta.name} | {delta.dx:+.3f} | {delta.dy:+.3f} "
                f"| {np.degrees(delta.dtheta):+.1f} | {delta.duration:.2f} |"
            )


if __name__ == "__main__":
    main()
