"""How good must physics be to rank the planner's candidates? MuJoCo with one wrong parameter.

Issue 19 asks a model for a median Spearman of 0.85 and a top-1 regret of 0.05 m on the
planner's candidates (``evaluate-planning``). MuJoCo from the true state scores 1.0 and from
the observations 0.99 (session 25), the GNNs 0.6-0.7. Between the two lies the question
this answers: how large an error in the physics does a ranking of 0.85 allow? Each
"model" here is the simulator built with one physical parameter of ``RobotParameters``
scaled (``--scales``; ``mass`` scales every mass of a rod together), started from the true
state (``experiments.planning.oracle_factory(params=...)``): its only error is that
parameter. It is judged at the states and candidates of ``evaluate-planning`` with the same
settings, beside the learned models given with ``--model`` (scored again, so that every row
has the same extra column): per model the median over states of Spearman, regret and cost
error (as ``evaluate-planning``), and of the mean distance (mm) between its end caps and
MuJoCo's at the horizon's end (mean over candidates and end caps): how wrong a trajectory
each is, on the same footing.

    .venv/bin/python benchmarks/perturbed_physics_planning.py \\
        --model iteration-3=runs/loop_candidates/iteration-3/model/best.pt \\
        --episodes datasets/judging/episodes --states 10 --preset tuned \\
        --scales 0.5 0.8 1.25 2 --out runs/s39/planning_perturbed

A scale can make MuJoCo unstable at its 2 ms step (contact stiffness x2: it warns, and the
row is meaningless); the figures of session 39 are in docs/results/planning/README.md.

The ``--out`` folder holds ``evaluate-planning``'s files (``planning.json`` and its tables,
the paired comparison against the first ``--model``) and ``trajectory_error.json``.
With a checkpoint given, the states are those of ``evaluate-planning`` with that model
(which remembers 10 commands); MuJoCo's rollouts take about 1 s per state and model on one
thread, a GNN's a few.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tensegrity_mpc.cli.common import mppi_options
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.planning import (
    ORACLE,
    costs_of,
    history_needed,
    model_factories,
    model_factory,
    oracle_factory,
    planning_results,
    prepare_states,
    score_costs,
    write_planning,
)
from tensegrity_mpc.io import write_json_atomic
from tensegrity_mpc.robot import RobotParameters

#: Parameters scaled together as ``mass``: every mass of a rod.
MASSES = ("rod_tube_mass", "motor_mass", "end_cap_mass")
DEFAULT_PARAMETERS = (
    "friction",
    "mass",
    "actuated_stiffness",
    "passive_stiffness",
    "linear_damping",
    "motor_max_speed",
    "contact_stiffness",
)


def scaled_parameters(parameter: str, scale: float) -> RobotParameters:
    """``RobotParameters`` with ``parameter`` (a field, or ``mass``) times ``scale``."""
    true = RobotParameters()
    fields = MASSES if parameter == "mass" else (parameter,)
    names = {field.name for field in dataclasses.fields(RobotParameters)}
    for name in fields:
        if name not in names:
            raise UserError(f"--parameters: {parameter!r} is not a robot parameter")
    return dataclasses.replace(true, **{name: getattr(true, name) * scale for name in fields})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", action="append", default=[], help="NAME=CHECKPOINT")
    parser.add_argument("--episodes", type=Path, default=Path("datasets/judging/episodes"))
    parser.add_argument("--states", type=int, default=10, help="per course")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--preset", default="tuned")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--parameters", nargs="+", default=list(DEFAULT_PARAMETERS))
    parser.add_argument("--scales", type=float, nargs="+", default=[0.5, 0.8, 1.25, 2.0])
    parser.add_argument("--out", type=Path, required=True)
    arguments = parser.parse_args()
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    if arguments.states < 1 or arguments.samples < 2:
        parser.error("--states must be at least 1 and --samples at least 2")
    if any(not scale > 0 for scale in arguments.scales):
        parser.error("--scales: every scale must be positive")
    if arguments.out.exists() and (not arguments.out.is_dir() or any(arguments.out.iterdir())):
        parser.error(f"--out {arguments.out}: not an empty folder")
    try:
        mppi_options(arguments.preset, samples=arguments.samples)
        factories = model_factories(arguments.model, arguments.samples)
        for parameter in arguments.parameters:
            for scale in arguments.scales:
                params = scaled_parameters(parameter, scale)
                factories[f"{parameter}-x{scale:g}"] = oracle_factory(params=params)
        settings = {key: getattr(arguments, key) for key in ("samples", "seed", "preset")}
        history = history_needed(factories, arguments.episodes)
        prepared = prepare_states(
            arguments.episodes, arguments.states, **settings, history_length=history
        )
    except (UserError, OSError, ValueError) as error:
        parser.error(str(error))
    truth = model_factory(ORACLE, arguments.samples)
    scores: dict[str, list[dict]] = {name: [] for name in factories}
    cap_errors: dict[str, list[float]] = {name: [] for name in factories}
    episode, models, oracle = None, {}, None
    for number, state in enumerate(prepared, 1):
        if state.episode != episode:  # one dynamics per episode, as a controller builds it
            episode = state.episode
            models = {name: factory(state.course) for name, factory in factories.items()}
            oracle = truth(state.course)
        true_caps = oracle.rollout(oracle.belief(state.history), state.controls).end_caps
        for name, model in models.items():
            with torch.inference_mode():
                prediction = model.rollout(model.belief(state.history), state.controls)
            scores[name].append(score_costs(state, *costs_of(state.cost, prediction)))
            distance = torch.linalg.vector_norm(
                prediction.end_caps[:, -1].double() - true_caps[:, -1].double(), dim=-1
            )
            cap_errors[name].append(float(distance.mean()))
        print(f"state {number} of {len(prepared)}", flush=True)
    results = planning_results(
        prepared, scores, arguments.episodes, arguments.samples, arguments.seed, arguments.preset
    )
    arguments.out.mkdir(parents=True, exist_ok=True)
    write_planning(results, arguments.out)
    write_json_atomic(arguments.out / "trajectory_error.json", cap_errors)
    print(
        "| model | Spearman | regret (m) | cost error (m) | lowest course Spearman | "
        "end-cap error at the horizon (mm) |"
    )
    print("|---|---|---|---|---|---|")
    for name in factories:
        per_course = results["models"][name]
        overall = per_course["all"]
        lowest = min(v["spearman"] for k, v in per_course.items() if k != "all")
        print(
            f"| {name} | {overall['spearman']:.2f} | {overall['regret']:.3f} | "
            f"{overall['cost_error']:.3f} | {lowest:.2f} | "
            f"{1e3 * np.median(cap_errors[name]):.1f} |"
        )


if __name__ == "__main__":
    main()
