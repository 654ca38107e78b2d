"""Does an ensemble of GNNs rank MPPI's candidates better than one? A screen.

Each ``--model NAME=CHECKPOINT`` is judged alone and, all of them together, as an ensemble
whose prediction is the mean of its members' end caps (and rest lengths), on the states
of ``--episodes`` (a dataset of controller episodes with their physics states), with the
candidates, horizon and cost of ``--preset`` (``evaluate-planning``'s, seed 0), beside
MuJoCo itself. Prints the medians over states of Spearman, top-1 regret (m), the share of
states whose choice is among MuJoCo's best 10 % and the cost error about its bias (m).

With ``--subsets``, instead: every model alone and every subset of two or more ranked by
the mean of its members' predicted *costs* (the same states and candidates; median
Spearman, median and mean regret, share in the best 10 %), to see how much of the
models' errors they share (session 30: ``--states 10`` on the 50 judging states of
``runs/s24/planning_gentle_route/episodes``, six models).

    .venv/bin/python benchmarks/ensemble_planning.py --episodes runs/data/mppi_block_entry_heldout \
        --model bundled=src/tensegrity_mpc/model/data/bundled.pt \
        --model block_entry=runs/block_entry/model/best.pt --states 20 --preset gentle
"""

from __future__ import annotations

import argparse
import itertools
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tensegrity_mpc.experiments.planning import (
    checkpoint_factory,
    costs_at_states,
    evaluate_planning,
    oracle_factory,
    prepare_states,
    score_costs,
)
from tensegrity_mpc.interfaces import Prediction


class Ensemble:
    """The mean prediction of ``members`` (``BatchedDynamics`` of one course)."""

    def __init__(self, members: list) -> None:
        self.members = members
        self.command_history = max(member.command_history for member in members)
        self.control_period = members[0].control_period

    def belief(self, history) -> list:
        return [member.belief(history) for member in self.members]

    def rollout(self, beliefs: list, controls: torch.Tensor) -> Prediction:
        """``controls`` ``[M, T, 6]`` -> the members' mean ``Prediction`` ``[M, T, 6, 3]``."""
        predictions = [m.rollout(b, controls) for m, b in zip(self.members, beliefs, strict=True)]
        return Prediction(
            torch.stack([p.end_caps for p in predictions]).mean(dim=0),
            torch.stack([p.rest_lengths for p in predictions]).mean(dim=0),
        )


def subsets(factories: dict, episodes: Path, states: int, samples: int, preset: str) -> None:
    """Print every model's and every subset's ranking by the mean of the predicted costs."""
    history = max(factory_history(factory) for factory in factories.values())
    prepared = prepare_states(episodes, states, samples, 0, preset, max(1, history))
    costs = {name: costs_at_states(prepared, factory) for name, factory in factories.items()}
    print(f"{len(prepared)} states of {episodes}, {samples} {preset} candidates each")
    print(f"{'models':48s} {'Spearman':>8s} {'regret m':>9s} {'mean m':>7s} {'top 10 %':>8s}")
    names = list(factories)
    for size in range(1, len(names) + 1):
        for subset in itertools.combinations(names, size):
            records = []
            for i, state in enumerate(prepared):
                members = [costs[name][i] for name in subset]
                terms = {
                    term: np.mean([member[0][term] for member in members], axis=0)
                    for term in members[0][0]
                }
                mean = np.mean([member[1] for member in members], axis=0)
                records.append(score_costs(state, terms, mean))
            regret = [record["regret"] for record in records]
            print(
                f"{'+'.join(subset):48s} "
                f"{np.median([record['spearman'] for record in records]):8.3f} "
                f"{np.median(regret):9.3f} {np.mean(regret):7.3f} "
                f"{100 * np.mean([record['top10'] for record in records]):7.0f}%"
            )


def factory_history(factory) -> int:
    """The command history the factory's model reads (built on no course: GNNs need none)."""
    return getattr(factory(None), "command_history", 0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=Path, required=True)
    parser.add_argument("--model", action="append", required=True, metavar="NAME=CHECKPOINT")
    parser.add_argument("--states", type=int, default=20)
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--preset", default="gentle")
    parser.add_argument("--subsets", action="store_true", help="cost means of every subset")
    args = parser.parse_args()
    factories = {}
    for item in args.model:
        name, _, path = item.partition("=")
        factories[name] = checkpoint_factory(Path(path), args.samples)
    if args.subsets:
        subsets(factories, args.episodes, args.states, args.samples, args.preset)
        return
    models = dict(factories)
    if len(factories) > 1:
        members = list(factories.values())
        models["ensemble"] = lambda course: Ensemble([factory(course) for factory in members])
    models["oracle"] = oracle_factory()
    results = evaluate_planning(
        models, args.episodes, states=args.states, samples=args.samples, preset=args.preset
    )
    print(f"{args.states} states of {args.episodes}, {args.samples} {args.preset} candidates each")
    print(f"{'model':16s} {'Spearman':>8s} {'regret m':>9s} {'top 10 %':>8s} {'cost error m':>12s}")
    for name, per_course in results["models"].items():
        overall = per_course["all"]
        print(
            f"{name:16s} {overall['spearman']:8.2f} {overall['regret']:9.3f} "
            f"{100 * overall['top10']:7.0f}% {overall['cost_error']:12.3f}"
        )


if __name__ == "__main__":
    main()
