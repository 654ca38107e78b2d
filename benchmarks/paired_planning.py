"""Two models of one ``evaluate-planning`` run, state by state: ``MODEL`` against ``AGAINST``.

``evaluate-planning``'s own paired table compares every model with the first one given;
this compares any two models of its ``planning.json`` on the same states, with the same
sign test (``experiments.planning.paired_comparison``), and counts the states where the
one's top-1 regret is higher or lower than the other's.

    .venv/bin/python benchmarks/paired_planning.py runs/s38/planning_tuned_all/planning.json \
        iteration-3 iteration-3-flat-ground
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tensegrity_mpc.experiments.planning import paired_comparison, states_on


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("planning", type=Path, help="an evaluate-planning run's planning.json")
    parser.add_argument("model")
    parser.add_argument("against")
    arguments = parser.parse_args()
    try:
        results = json.loads(arguments.planning.read_text(encoding="utf-8"))
        per_state = results["states"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        parser.error(f"{arguments.planning}: not an evaluate-planning planning.json ({error})")
    for name in (arguments.model, arguments.against):
        if name not in results.get("models", {}):
            parser.error(
                f"{arguments.planning} has no model {name!r}: {', '.join(results['models'])}"
            )
    courses = [*sorted({s["course"] for s in per_state}), "all"]
    print(
        "| model | against | course | states | Spearman higher | lower | equal | median "
        "difference | sign-test p | regret higher | lower |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = paired_comparison(per_state, [arguments.against, arguments.model], courses)
    for row in rows:
        chosen = states_on(per_state, row["course"])
        regret = np.array(
            [s[arguments.model]["regret"] - s[arguments.against]["regret"] for s in chosen]
        )
        print(
            f"| {row['model']} | {row['against']} | {row['course']} | {row['states']} | "
            f"{row['spearman_higher']} | {row['spearman_lower']} | {row['spearman_equal']} | "
            f"{row['spearman_difference']:+.3f} | {row['sign_test_p']:.3g} | "
            f"{int((regret > 0).sum())} | {int((regret < 0).sum())} |"
        )


if __name__ == "__main__":
    main()
