"""``tensegrity-mpc train``, ``evaluate-model`` and ``export-model``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from tensegrity_mpc.cli.app import app
from tensegrity_mpc.cli.common import (
    SEED_MAX,
    check_output_folder,
    check_writable_file,
    mppi_options,
    user_errors_as_one_line,
    with_extra_values,
)
from tensegrity_mpc.cli.progress import progress_bar
from tensegrity_mpc.control.settings import DEFAULT_PRESET
from tensegrity_mpc.errors import UserError


@app.command()
@user_errors_as_one_line
def train(
    datasets: Annotated[list[Path], typer.Argument(help="Dataset folders (with manifest.json).")],
    out: Annotated[Path, typer.Option(help="Run folder: best.pt, latest.pt, history.json.")],
    config: Annotated[Path | None, typer.Option(help="Training config TOML.")] = None,
    variant: Annotated[
        str | None,
        typer.Option(
            help="flat_ground, edges_only, distances_only, full, or planar_only (full "
            "without heightfield contact: the rough-terrain baseline)."
        ),
    ] = None,
    steps: Annotated[int | None, typer.Option(help="Override the config's steps.", min=1)] = None,
    seed: Annotated[
        int | None, typer.Option(help="Override the config's seed.", min=0, max=SEED_MAX)
    ] = None,
    contact_weight: Annotated[
        float | None,
        typer.Option(
            help="Override the config's contact_weight: windows touching a wall or a "
            "ceiling are drawn this many times as often (1: uniform).",
            min=1.0,
            max=1000.0,
        ),
    ] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out.")] = False,
    skip_corrupt: Annotated[bool, typer.Option(help="Skip corrupt episodes.")] = False,
    initial: Annotated[
        Path | None,
        typer.Option(help="Fine-tune: start from this checkpoint's weights and normalisers."),
    ] = None,
    planning_episodes: Annotated[
        Path | None,
        typer.Option(
            help="Controller episodes (a dataset with physics states, on training courses): "
            "every validation also measures the median Spearman of the model's costs of "
            "MPPI's candidates there against MuJoCo's (the config's planning_states, "
            'planning_samples, planning_preset); with selection_metric = "spearman" it '
            "picks best.pt."
        ),
    ] = None,
) -> None:
    """Train the GNN dynamics model on multi-step rollouts."""
    from tensegrity_mpc.experiments.planning import PlanningSelection
    from tensegrity_mpc.model.config import load_train_config
    from tensegrity_mpc.model.train import train as run_training

    train_config = load_train_config(
        config, variant=variant, steps=steps, seed=seed, contact_weight=contact_weight
    )
    check_output_folder(out)
    with progress_bar(
        "training",
        train_config.steps,
        {"loss": "loss -", "validation": "val e_pos -"},
        log_every=max(1, train_config.steps // 20),
        log_template="step {completed:g} of " + f"{train_config.steps}: " + "{loss}, {validation}",
    ) as bar:

        def report(step: int, total: int, loss: float, record: dict) -> None:
            fields = {"loss": f"loss {loss:.4f}"}
            if "ranking_loss" in record:  # the ranking term's share of it
                fields["loss"] += f" (ranking {record['ranking_loss']:.4f})"
            if "validation_e_pos" in record:
                fields["validation"] = f"val e_pos {record['validation_e_pos']:.5f} m"
            bar.update(completed=step, **fields)

        summary = run_training(
            datasets,
            train_config,
            out,
            resume=resume,
            skip_corrupt=skip_corrupt,
            progress=report,
            initial_checkpoint=initial,
            planning_episodes=planning_episodes,
            planning_score=PlanningSelection,
        )
    best = summary["best"]
    windows = summary["contact_windows"]
    if windows is not None:
        typer.echo(
            f"{100 * windows['share_in_contact']:.1f} % of the {windows['window_s']:g} s "
            "training windows touch a wall or a ceiling; weighted "
            f"{windows['weight']:g} x, they make {100 * windows['share_drawn']:.1f} % of draws"
        )
    spearman = f", planning Spearman {best['spearman']:.3f}" if "spearman" in best else ""
    typer.echo(
        f"best validation {train_config.selection_horizon:g} s rollout: "
        f"e_pos {best['e_pos']:.5f} m, "
        f"e_rot {np.degrees(best['e_rot']):.2f} deg{spearman} at step {best['step']} "
        f"(chosen by {train_config.selection_metric}); model {out / 'best.pt'}"
    )


@app.command("evaluate-model")
@user_errors_as_one_line
def evaluate_model(
    model: Annotated[
        list[str], typer.Option(help="NAME=CHECKPOINT or CHECKPOINT; repeat for several.")
    ],
    data: Annotated[list[Path], typer.Option(help="Held-out dataset folder(s).")],
    out: Annotated[Path, typer.Option(help="Folder for JSON, CSV, plot and table.")],
    starts: Annotated[
        int, typer.Option(help="Start states per trajectory.", min=1, max=10_000)
    ] = 10,
    horizon: Annotated[float, typer.Option(help="Rollout horizon (s).", min=0.01, max=60.0)] = 2.0,
    seed: Annotated[
        int, typer.Option(help="Seed of the start-state draw.", min=0, max=SEED_MAX)
    ] = 0,
    skip_corrupt: Annotated[bool, typer.Option(help="Skip corrupt episodes.")] = False,
) -> None:
    """The paper's e_pos / e_rot of one or more models on held-out trajectories."""
    from tensegrity_mpc.model.checkpoint import named_checkpoints
    from tensegrity_mpc.model.evaluate import evaluate_models, write_evaluation

    checkpoints = named_checkpoints(model)
    check_output_folder(out)
    results = evaluate_models(
        checkpoints, data, starts=starts, horizon=horizon, seed=seed, skip_corrupt=skip_corrupt
    )
    paths = write_evaluation(results, out)
    for name, values in results["models"].items():
        overall = values["courses"]["all"]
        typer.echo(
            f"{name:16s} e_pos {overall['e_pos']:.5f} m  e_rot "
            f"{np.degrees(overall['e_rot']):.2f} deg ({overall['windows']} windows)"
        )
    for label, path in paths.items():
        typer.echo(f"{label}: {path}")


@app.command("evaluate-planning", context_settings={"allow_extra_args": True})
@user_errors_as_one_line
def evaluate_planning(
    context: typer.Context,
    model: Annotated[
        list[str],
        typer.Option(
            help="NAME=CHECKPOINT (or NAME=oracle: MuJoCo itself, a check; NAME=oracle-observed: "
            "MuJoCo from what the observations show, a ceiling); repeat for several."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Folder for JSON, CSV, Markdown and plot.")],
    courses: Annotated[
        list[str] | None,
        typer.Option(help="Courses to record states on: names or TOML paths (--courses a b c)."),
    ] = None,
    episodes: Annotated[
        Path | None,
        typer.Option(help="A dataset of controller episodes to take the states from."),
    ] = None,
    states: Annotated[int, typer.Option(help="States per course.", min=1, max=10_000)] = 10,
    samples: Annotated[int, typer.Option(help="Candidates per state.", min=2, max=4096)] = 128,
    record_seconds: Annotated[
        float, typer.Option(help="s of hybrid episode recorded per course.", min=5.0)
    ] = 60.0,
    record_starts: Annotated[
        str,
        typer.Option(
            help="Where the recorded episodes start: anywhere (over the course, random "
            "heading), course (its own start, facing the goal) or route (along its path to "
            "the goal, facing along it)."
        ),
    ] = "anywhere",
    seed: Annotated[
        int, typer.Option(help="Seed of the states and candidates.", min=0, max=SEED_MAX)
    ] = 0,
    preset: Annotated[
        str,
        typer.Option(
            help="The MPPI preset whose horizon, noise and navigation cost make and judge "
            "the candidates: tuned (the hybrid's), gentle (MPPI alone's), turning, paper "
            "or hill."
        ),
    ] = DEFAULT_PRESET,
    reuse: Annotated[
        list[Path] | None,
        typer.Option(
            help="An earlier run's planning.json on the same --episodes, --states, --samples, "
            "--seed and --preset: its models join the tables (first, so the paired comparison "
            "is against its first model) without being scored again; repeat for several."
        ),
    ] = None,
) -> None:
    """Planning-relevant accuracy: Spearman, top-1 regret and top-10 % share of each model's
    ranking of MPPI's candidates against MuJoCo's."""
    from tensegrity_mpc.experiments.planning import (
        check_reusable,
        merge_planning,
        model_factories,
        read_planning,
        record_states,
        write_planning,
    )
    from tensegrity_mpc.experiments.planning import evaluate_planning as run

    factories = model_factories(model, samples)
    mppi_options(preset)  # an unknown preset is refused before any work
    courses = with_extra_values(courses, context)
    if (episodes is None) == (not courses):
        raise UserError("give --courses (states are recorded here) or --episodes, not both")
    from tensegrity_mpc.data.manifest import STARTS

    if record_starts not in STARTS:
        raise UserError(f"--record-starts: give {' or '.join(STARTS)}, not {record_starts!r}")
    earlier = [(path, read_planning(path)) for path in reuse or []]
    if earlier and episodes is None:
        raise UserError("--reuse needs --episodes: the earlier run's states")
    named = set(factories)
    for path, results in earlier:
        check_reusable(results, path, episodes, samples=samples, seed=seed, preset=preset)
        for name in results["models"]:
            if name in named:
                raise UserError(f"--reuse {path}: model name {name!r} given twice")
            named.add(name)
    check_output_folder(out)
    if episodes is None:
        typer.echo(f"recording {len(courses)} hybrid episodes of {record_seconds:g} s")
        episodes = record_states(courses, out / "episodes", record_seconds, seed, record_starts)
    with progress_bar("states", None) as bar:
        results = run(
            factories,
            episodes,
            states=states,
            samples=samples,
            seed=seed,
            preset=preset,
            progress=lambda done, total: bar.update(completed=done, total=total),
        )
    if earlier:
        results = merge_planning(earlier, results)
    paths = write_planning(results, out)
    for name, per_course in results["models"].items():
        overall = per_course["all"]
        typer.echo(
            f"{name:12s} Spearman {overall['spearman']:.2f}  regret {overall['regret']:.3f} m  "
            f"top 10 % {100 * overall['top10']:.0f} % ({overall['states']} states)"
        )
    for label, path in paths.items():
        typer.echo(f"{label}: {path}")


@app.command("export-model")
@user_errors_as_one_line
def export_model(
    checkpoint: Annotated[Path, typer.Argument(help="A training checkpoint (best.pt).")],
    out: Annotated[Path, typer.Option(help="Where to write the slim checkpoint.")],
) -> None:
    """Write a checkpoint without its optimiser state (for shipping a model)."""
    from tensegrity_mpc.model.checkpoint import read_checkpoint, save_checkpoint

    payload = read_checkpoint(checkpoint)
    payload.pop("optimizer", None)
    check_writable_file(out)
    save_checkpoint(out, payload)
    typer.echo(f"{out}: {out.stat().st_size / 1e6:.2f} MB (step {payload['step']})")
