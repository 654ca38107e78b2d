"""How well does a model tell the planner's candidates apart? Their outcomes, not their costs.

At the states ``evaluate-planning`` judges (``--states`` per course of ``--episodes``, the
same candidates: ``--samples`` drawn by ``navigate``'s sampler with ``--preset``'s
settings, seeded), rolls every candidate out with each model and with MuJoCo from the true
full state, and compares where each says the candidate ends after the horizon: its CoM's
displacement along the start heading and to its left (m), and its turn (rad). Per model
and quantity, the medians over the states of: the correlation across the candidates of
predicted and true outcome; the spread ratio (the predicted outcomes' standard deviation
over the true ones'); and the regression slope of predicted on true (1 for a model that
moves with the truth; below 1 where it shrinks the candidates' differences). Spearman of
the costs (``evaluate-planning``) rests on these: a model that cannot tell which candidate
turns further cannot rank them by a heading cost.

    .venv/bin/python benchmarks/candidate_outcomes.py \
        --model bundled=src/tensegrity_mpc/model/data/bundled.pt \
        --episodes datasets/judging/episodes --states 2

``--at 1 2 4`` compares the outcomes after 1, 2 and 4 s of the same rollouts instead (one
table each; default: the horizon's end): whether a model that tells the candidates apart
badly at the horizon does so from the start, or loses it as its errors compound.

``--rest-lengths`` also prints, per state, model and time, how far off the predicted cable
rest lengths are: the mean and largest error (mm, over candidates and cables), the true
spread between candidates (mm, the standard deviation over candidates, mean over cables)
and the correlation across candidates (mean over cables). In the simulator they follow
from the commands alone (``GNNModel.motor_rest_lengths``, which ``[model]
exact_rest_lengths`` uses instead).

About 30 s per state and model on one thread (MuJoCo's rollouts of the candidates too).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tensegrity_mpc import geometry
from tensegrity_mpc.cli.common import mppi_options
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.planning import (
    ORACLE,
    model_factories,
    model_factory,
    prepare_states,
)
from tensegrity_mpc.primitives.runner import se2_delta
from tensegrity_mpc.robot import RobotParameters

QUANTITIES = ("along", "left", "turn")


def outcomes(start_caps: np.ndarray, end_caps: np.ndarray) -> np.ndarray:
    """``[M, 3]``: each candidate's (along, left, turn) from the start ``[6, 3]`` to its
    end ``[M, 6, 3]`` (m, m, rad)."""
    start = geometry.se2_pose(start_caps)
    return np.stack([se2_delta(start, end) for end in geometry.se2_pose(end_caps)])


def agreement(predicted: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """Correlation, spread ratio and slope of ``predicted`` on ``true`` ``[M]``."""
    true_centred, predicted_centred = true - true.mean(), predicted - predicted.mean()
    true_spread = float(np.sqrt((true_centred**2).mean()))
    predicted_spread = float(np.sqrt((predicted_centred**2).mean()))
    covariance = float((true_centred * predicted_centred).mean())
    return {
        "correlation": covariance / max(true_spread * predicted_spread, 1e-15),
        "spread_ratio": predicted_spread / max(true_spread, 1e-15),
        "slope": covariance / max(true_spread**2, 1e-15),
    }


def rest_length_agreement(predicted: np.ndarray, true: np.ndarray) -> str:
    """One line on predicted against true rest lengths ``[M, 6]`` (m) of ``M`` candidates."""
    error = np.abs(predicted - true)
    correlation = np.mean(
        [np.corrcoef(predicted[:, c], true[:, c])[0, 1] for c in range(true.shape[1])]
    )
    return (
        f"rest lengths off by {error.mean() * 1e3:.2f} mm on average, {error.max() * 1e3:.1f} mm "
        f"at most; true spread {true.std(0).mean() * 1e3:.1f} mm; correlation {correlation:.4f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", action="append", required=True, help="NAME=CHECKPOINT")
    parser.add_argument("--episodes", type=Path, default=Path("datasets/judging/episodes"))
    parser.add_argument("--states", type=int, default=2, help="per course")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--preset", default="gentle")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--at", type=float, nargs="+", help="s: compare after these times (default: the end)"
    )
    parser.add_argument(
        "--rest-lengths", action="store_true", help="also the rest lengths' errors per state"
    )
    arguments = parser.parse_args()
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    period = RobotParameters().control_period  # s between the candidates' commands
    try:
        # One line if refused, before any work; the candidates last the preset's horizon.
        horizon = mppi_options(arguments.preset, samples=arguments.samples).settings().horizon
    except UserError as error:
        parser.error(str(error))
    steps = round(horizon / period)
    times = arguments.at or [horizon]
    indices = [round(t / period) - 1 for t in times]
    if any(not 0 <= index < steps for index in indices):
        parser.error(f"--at: every time must lie in (0, {horizon:g}] s, the horizon")
    try:
        factories = model_factories(arguments.model, arguments.samples)
        prepared = prepare_states(
            arguments.episodes,
            arguments.states,
            arguments.samples,
            arguments.seed,
            arguments.preset,
        )
    except (UserError, OSError, ValueError) as error:
        parser.error(str(error))
    truth = model_factory(ORACLE, arguments.samples)
    # rows[time][name]: (course, record) per state
    rows = {t: {name: [] for name in factories} for t in times}
    for state in prepared:
        start = state.history.observations[-1].end_caps
        oracle = truth(state.course)
        true_rollout = oracle.rollout(oracle.belief(state.history), state.controls)
        true_caps = true_rollout.end_caps
        for name, factory in factories.items():
            model = factory(state.course)
            with torch.inference_mode():
                prediction = model.rollout(model.belief(state.history), state.controls)
            for t, index in zip(times, indices, strict=True):
                if arguments.rest_lengths:
                    print(
                        f"{name} {state.course_name} index {state.index} at {t:g} s: "
                        + rest_length_agreement(
                            prediction.rest_lengths[:, index].numpy(),
                            true_rollout.rest_lengths[:, index].numpy(),
                        ),
                        flush=True,
                    )
                true = outcomes(start, true_caps[:, index].numpy())
                predicted = outcomes(start, prediction.end_caps[:, index].numpy())
                record = {
                    q: agreement(predicted[:, k], true[:, k]) for k, q in enumerate(QUANTITIES)
                }
                rows[t][name].append((state.course_name, record))
                print(
                    f"{name} {state.course_name} index {state.index} at {t:g} s: "
                    + ", ".join(
                        f"{q} r {record[q]['correlation']:.2f} "
                        f"spread {record[q]['spread_ratio']:.2f}"
                        for q in QUANTITIES
                    ),
                    flush=True,
                )
    for t in times:
        print(f"\nAfter {t:g} s:\n")
        print_table(rows[t])


def print_table(rows: dict[str, list[tuple[str, dict]]]) -> None:
    """Per model and course (and all), the medians over states of each quantity's
    correlation, spread ratio and slope, as a Markdown table."""
    print(
        "| model | course | states | "
        + " | ".join(f"{q}: correlation / spread ratio / slope" for q in QUANTITIES)
        + " |"
    )
    print("|---|---|---|" + "---|" * len(QUANTITIES))
    for name, records in rows.items():
        courses = [*sorted({course for course, _ in records}), "all"]
        for course in courses:
            chosen = [r for c, r in records if course in ("all", c)]
            cells = []
            for q in QUANTITIES:
                medians = [
                    float(np.median([r[q][key] for r in chosen]))
                    for key in ("correlation", "spread_ratio", "slope")
                ]
                cells.append(" / ".join(f"{value:.2f}" for value in medians))
            print(f"| {name} | {course} | {len(chosen)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
