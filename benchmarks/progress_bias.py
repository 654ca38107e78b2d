"""Does a model see how far recorded commands carry the robot? Predicted against true progress.

Run: ``.venv/bin/python benchmarks/progress_bias.py --dataset DIR [DIR ...] --model
NAME=CHECKPOINT [...]``. From windows of the given datasets' episodes (every ``--every``
s) whose CoM starts within ``--x-range`` (default: under low_clearance's hanging block,
CoM x 0.85-1.65 m), each model rolls the **recorded** commands out over ``--horizon`` s
from the recorded observations (as ``evaluate-model`` does), and the CoM's displacement
along x predicted is set beside the recorded one: their means, the slope of predicted on
true (1: the model sees the whole of a fast window's progress, below 1: it sees less), the
correlation, and the mean over the fastest quarter of windows. A model that underrates the
plans that work shows as a slope well below 1 on the episodes of a controller that gets
through (the MuJoCo oracle's), whatever its mean error.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import torch

from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.model.checkpoint import load_model, named_checkpoints
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.train import WindowSampler
from tensegrity_mpc.robot import RobotParameters

CHUNK = 64  # windows per model call


def window_rows(
    dataset: TrajectoryDataset, history: int, steps: int, every: int, x_range: tuple[float, float]
) -> np.ndarray:
    """Window rows ``[N, 2]`` (episode, start) every ``every`` steps whose start CoM x lies
    in ``x_range`` (m)."""
    rows = []
    for episode_id, episode in enumerate(dataset.episodes):
        index = dataset.window_index([episode_id], history, steps, stride=every)
        if len(index) == 0:
            continue
        com_x = episode.end_caps[index[:, 1], :, 0].mean(axis=1)
        rows.append(index[(com_x >= x_range[0]) & (com_x <= x_range[1])])
    rows = [r for r in rows if len(r)]
    if not rows:
        raise SystemExit("error: no window starts in the x range given")
    return np.concatenate(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", nargs="+", type=Path, required=True)
    parser.add_argument("--model", nargs="+", required=True, help="NAME=CHECKPOINT or CHECKPOINT")
    parser.add_argument("--horizon", type=float, default=4.0, help="s")
    parser.add_argument("--every", type=float, default=1.0, help="s between window starts")
    parser.add_argument("--x-range", type=float, nargs=2, default=(0.85, 1.65), help="m")
    arguments = parser.parse_args()
    torch.set_num_threads(1)
    params = RobotParameters()
    try:
        models = {
            name: load_model(path, params)
            for name, path in named_checkpoints(arguments.model).items()
        }
        dataset = TrajectoryDataset(arguments.dataset)
    except UserError as error:
        raise SystemExit(f"error: {error}") from None
    steps = round(arguments.horizon / params.control_period)
    history = max(2, max(model.config.command_history for model, _ in models.values()))
    every = max(1, round(arguments.every / params.control_period))
    rows = window_rows(dataset, history, steps, every, tuple(arguments.x_range))
    surfaces = max(1 + len(e.course.get("boxes", [])) for e in dataset.episodes)
    print(
        f"{len(rows)} windows of {arguments.horizon:g} s, CoM x in "
        f"{arguments.x_range[0]:g}-{arguments.x_range[1]:g} m, from "
        f"{', '.join(str(d) for d in arguments.dataset)}"
    )
    print(
        "model | true progress, cm | predicted, cm | slope predicted/true | correlation | "
        "fastest quarter: true, predicted (cm) | CoM error at the end, cm"
    )
    for name, (model, payload) in models.items():
        config = TrainConfig.model_validate(payload["train_config"])
        ids = list(range(len(dataset.episodes)))
        # A flat-ground model sees the ground only, as in evaluate-model.
        sampler = WindowSampler(
            dataset, ids, config, params, 1 if config.model.flat_ground_only else surfaces
        )
        sampler.history = history
        true, predicted, error = [], [], []
        for chunk in range(0, len(rows), CHUNK):
            batch = sampler.batch(rows[chunk : chunk + CHUNK], steps, None, 0.0)
            with torch.inference_mode():
                caps = model.rollout(batch.state, batch.future_commands, batch.environment)
            start = batch.true_end_caps.mean(dim=1)
            end_true = batch.future_end_caps[:, -1].mean(dim=1)
            end_predicted = caps.end_caps[:, -1].mean(dim=1)
            true.append((end_true - start)[:, 0].numpy())
            predicted.append((end_predicted - start)[:, 0].numpy())
            error.append((end_predicted - end_true).norm(dim=-1).numpy())
        true_x, predicted_x = np.concatenate(true), np.concatenate(predicted)
        slope = float(np.polyfit(true_x, predicted_x, 1)[0])
        correlation = float(np.corrcoef(true_x, predicted_x)[0, 1])
        fastest = true_x >= np.quantile(true_x, 0.75)
        print(
            f"{name} | {100 * true_x.mean():.2f} | {100 * predicted_x.mean():.2f} | "
            f"{slope:.2f} | {correlation:.2f} | {100 * true_x[fastest].mean():.2f}, "
            f"{100 * predicted_x[fastest].mean():.2f} | {100 * np.concatenate(error).mean():.2f}"
        )


if __name__ == "__main__":
    main()
