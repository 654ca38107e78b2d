"""The paper's model-accuracy evaluation: ``tensegrity-mpc evaluate-model``.

From ``N`` start states per held-out trajectory, each model rolls the recorded commands
out over the horizon (2 s) from the observed belief; ``e_pos`` and ``e_rot`` (see
``metrics``) are averaged per course and over all. A ``stationary`` reference (the robot
predicted not to move) is reported beside the models: an error near it means a model has
learned little.

Writes ``evaluation.json`` (everything, curves included), ``evaluation.csv`` (one row per
model and course), ``error_vs_horizon.png`` and ``ablation.md``.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import atomic_output_path, write_json_atomic, write_text_atomic
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.metrics import horizon_errors
from tensegrity_mpc.model.train import WindowSampler
from tensegrity_mpc.robot import RobotParameters

STATIONARY = "stationary"


def start_rows(
    dataset: TrajectoryDataset, history: int, steps: int, starts: int, seed: int
) -> np.ndarray:
    """``starts`` window rows per episode (fewer if it is short), drawn with ``seed``."""
    rng = np.random.default_rng(seed)
    rows = []
    for episode_id in range(len(dataset.episodes)):
        index = dataset.window_index([episode_id], history, steps)
        if len(index) == 0:
            continue
        chosen = rng.choice(len(index), size=min(starts, len(index)), replace=False)
        rows.append(index[np.sort(chosen)])
    if not rows:
        raise UserError(f"no held-out episode is longer than {steps} steps")
    return np.concatenate(rows)


def evaluate_models(
    checkpoints: dict[str, Path],
    dataset_folders: list[Path],
    starts: int = 10,
    horizon: float = 2.0,
    seed: int = 0,
    skip_corrupt: bool = False,
    progress: Callable[[], None] | None = None,
) -> dict:
    """Errors of each model (and the stationary reference) per course."""
    params = RobotParameters()
    models = {name: load_model(path, params) for name, path in checkpoints.items()}
    dataset = TrajectoryDataset(dataset_folders, skip_corrupt=skip_corrupt)
    steps = round(horizon / params.control_period)
    history = max(2, max(m.config.command_history for m, _ in models.values()))
    rows = start_rows(dataset, history, steps, starts, seed)
    courses = sorted({dataset.episodes[int(e)].course_name for e in rows[:, 0]})
    ids = list(range(len(dataset.episodes)))
    results: dict = {"horizon_s": horizon, "starts_per_episode": starts, "models": {}}
    surfaces = max(1 + len(e.course.get("boxes", [])) for e in dataset.episodes)
    for name in [*models, STATIONARY]:
        if name == STATIONARY:
            config = TrainConfig()
            model = None
        else:
            model, payload = models[name]
            config = TrainConfig.model_validate(payload["train_config"])
        sampler = WindowSampler(
            dataset, ids, config, params, 1 if config.model.flat_ground_only else surfaces
        )
        sampler.history = history
        per_course = {}
        for course in [*courses, "all"]:
            selected = (
                rows
                if course == "all"
                else rows[[dataset.episodes[int(e)].course_name == course for e in rows[:, 0]]]
            )
            curves_pos, curves_rot = [], []
            for chunk in range(0, len(selected), 64):
                part = selected[chunk : chunk + 64]
                batch = sampler.batch(part, steps, None, 0.0)
                with torch.no_grad():
                    if model is None:
                        predicted = batch.true_end_caps.unsqueeze(1).expand_as(
                            batch.future_end_caps
                        )
                    else:
                        predicted = model.rollout(
                            batch.state, batch.future_commands, batch.environment
                        ).end_caps
                e_pos, e_rot = horizon_errors(predicted, batch.future_end_caps, params.rod_length)
                curves_pos.append(e_pos * len(part))
                curves_rot.append(e_rot * len(part))
                if progress is not None and course != "all":
                    progress()
            e_pos_curve = (torch.stack(curves_pos).sum(0) / len(selected)).tolist()
            e_rot_curve = (torch.stack(curves_rot).sum(0) / len(selected)).tolist()
            per_course[course] = {
                "windows": len(selected),
                "e_pos": float(np.mean(e_pos_curve)),
                "e_rot": float(np.mean(e_rot_curve)),
                "e_pos_curve": e_pos_curve,
                "e_rot_curve": e_rot_curve,
            }
        results["models"][name] = {
            "checkpoint": str(checkpoints.get(name, "")),
            "courses": per_course,
        }
    results["courses"] = courses
    return results


def write_evaluation(results: dict, out: Path) -> dict[str, Path]:
    """Write JSON, CSV, the error-vs-horizon plot and the ablation table into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out / "evaluation.json",
        "csv": out / "evaluation.csv",
        "plot": out / "error_vs_horizon.png",
        "table": out / "ablation.md",
    }
    write_json_atomic(paths["json"], results)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["model", "course", "windows", "e_pos_m", "e_rot_deg"])
    for name, model in results["models"].items():
        for course, values in model["courses"].items():
            writer.writerow(
                [
                    name,
                    course,
                    values["windows"],
                    f"{values['e_pos']:.6f}",
                    f"{np.degrees(values['e_rot']):.3f}",
                ]
            )
    write_text_atomic(paths["csv"], buffer.getvalue())
    write_text_atomic(paths["table"], ablation_table(results))
    _plot(results, paths["plot"])
    return paths


def ablation_table(results: dict) -> str:
    """Markdown: e_pos (m) and e_rot (degrees) per course (rows) and model (columns)."""
    names = list(results["models"])
    courses = [*results["courses"], "all"]
    lines = [
        f"Mean over a {results['horizon_s']:.1f} s horizon; e_pos in m (CoM squared error / "
        "rod length), e_rot in degrees.",
        "",
        "| course | " + " | ".join(f"{n} e_pos | {n} e_rot" for n in names) + " |",
        "|---|" + "---|---|" * len(names),
    ]
    for course in courses:
        cells = []
        for name in names:
            values = results["models"][name]["courses"].get(course)
            cells += (
                [f"{values['e_pos']:.5f}", f"{np.degrees(values['e_rot']):.2f}"]
                if values
                else ["-", "-"]
            )
        lines.append(f"| {course} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, dpi=120)
    for name, model in results["models"].items():
        values = model["courses"]["all"]
        time = np.arange(1, len(values["e_pos_curve"]) + 1) * 0.01
        style = "--" if name == STATIONARY else "-"
        top.plot(time, values["e_pos_curve"], style, label=name)
        bottom.plot(time, np.degrees(values["e_rot_curve"]), style, label=name)
    top.set_ylabel("e_pos (m)")
    bottom.set_ylabel("e_rot (degrees)")
    bottom.set_xlabel("horizon (s)")
    top.set_title("model error over the horizon, all held-out courses")
    top.legend(fontsize="small")
    figure.tight_layout()
    with atomic_output_path(path) as temporary:
        figure.savefig(temporary, format="png")
    plt.close(figure)
