"""How far off are a model's predicted cable rest lengths for the planner's candidates?

At ``--states`` states per course of ``--episodes`` (``evaluate-planning``'s states and
candidates: ``--samples`` drawn with ``--preset``'s settings, seeded), rolls every candidate
out with the model and with MuJoCo from the true full state and prints, per state and time,
the mean and largest error of the predicted rest lengths (mm, over candidates and cables),
the true spread between candidates (mm, the standard deviation over candidates, mean over
cables) and the correlation across candidates of predicted and true rest length (mean over
cables). The simulator's rest lengths follow from the commands alone
(``GNNModel.motor_rest_lengths``), which ``[model] exact_rest_lengths`` uses instead.

    .venv/bin/python benchmarks/rest_length_error.py \
        --model runs/loop_candidates/iteration-3/model/best.pt --states 1
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tensegrity_mpc.cli.common import mppi_options
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.planning import ORACLE, model_factory, prepare_states
from tensegrity_mpc.robot import RobotParameters

TIMES = (0.5, 1.0, 2.0, 4.0)  # s after the state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, type=Path, help="a GNN checkpoint")
    parser.add_argument("--episodes", type=Path, default=Path("datasets/judging/episodes"))
    parser.add_argument("--states", type=int, default=1, help="per course")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--preset", default="gentle")
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    try:
        mppi_options(arguments.preset, samples=arguments.samples)
        model_of = model_factory(str(arguments.model), arguments.samples)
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
    period = RobotParameters().control_period
    for state in prepared:
        oracle, model = truth(state.course), model_of(state.course)
        true = oracle.rollout(oracle.belief(state.history), state.controls).rest_lengths
        with torch.inference_mode():
            predicted = model.rollout(model.belief(state.history), state.controls).rest_lengths
        for seconds in TIMES:
            index = round(seconds / period) - 1
            if index >= true.shape[1]:
                continue
            t, p = true[:, index].numpy(), predicted[:, index].numpy()
            error = np.abs(p - t)
            correlation = np.mean([np.corrcoef(p[:, c], t[:, c])[0, 1] for c in range(t.shape[1])])
            print(
                f"{state.course_name} index {state.index} after {seconds:g} s: error mean "
                f"{error.mean() * 1e3:.2f} mm, largest {error.max() * 1e3:.1f} mm; true spread "
                f"{t.std(0).mean() * 1e3:.1f} mm; correlation {correlation:.4f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
