"""``tensegrity-mpc experiment``, ``report`` and ``loop``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from tensegrity_mpc.cli.app import app
from tensegrity_mpc.cli.common import (
    RayAddressOption,
    RetriesOption,
    WorkersOption,
    check_output_folder,
    invocation,
    parallel_settings,
    user_errors_as_one_line,
)
from tensegrity_mpc.cli.progress import progress_bar


@app.command()
@user_errors_as_one_line
def experiment(
    config: Annotated[Path, typer.Option(help="Experiment config TOML.")],
    out: Annotated[
        Path,
        typer.Option(
            help="Run folder; a restart runs only missing trials, and several processes may "
            "work on one folder at once (each skips the trials another holds)."
        ),
    ],
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    retries: RetriesOption = 2,
) -> None:
    """Run the grid of navigation trials (course x controller x model iteration x trial)."""
    from tensegrity_mpc.experiments.grid import load_experiment_config, run_experiment

    load_experiment_config(config)  # refuse a bad config before anything starts
    check_output_folder(out)
    with progress_bar(
        "trials", None, {"last": ""}, log_every=1, log_template="{completed:g} done {last}"
    ) as bar:
        grid_size = 0  # told by run_experiment's first progress call

        def report(done: int, total: int, result: dict | None) -> None:
            nonlocal grid_size
            grid_size = total
            last = ""
            if result is not None:
                last = (
                    f"{result['course']} {result['controller']}: "
                    f"{'success' if result['success'] else 'failure'}"
                )
            bar.update(completed=done, total=total, last=last)

        results = run_experiment(
            config,
            out,
            parallel_settings(workers, ray_address, retries),
            progress=report,
            command=invocation(),
            warn=lambda message: typer.echo(f"warning: {message}", err=True),
        )
    elsewhere = grid_size - len(results)
    typer.echo(
        f"{len(results)} trials in {out}"
        + (f" ({elsewhere} left to another process that held them)" if elsewhere > 0 else "")
        + f"; tables: tensegrity-mpc report {out}"
    )


@app.command()
@user_errors_as_one_line
def report(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="An experiment or loop run folder; or several experiment run folders, "
            "merged into one Table I (with --out).",
            show_default=False,
        ),
    ],
    ablation: Annotated[
        Path | None,
        typer.Option(help="evaluate-model output (evaluation.json) with the model variants."),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Report folder; default RUN/report.")] = None,
    copy_videos: Annotated[
        bool, typer.Option(help="Copy the videos into the report folder instead of linking.")
    ] = False,
) -> None:
    """Write Table I (Markdown, CSV; 95 % intervals), the figures and a summary page."""
    from tensegrity_mpc.report.build import write_report

    if out is not None:
        check_output_folder(out)
    written = write_report(
        runs, ablation, out, copy_videos, warn=lambda line: typer.echo(f"warning: {line}", err=True)
    )
    folder = out if out is not None else runs[0] / "report"
    table = folder / "table1.md"
    if table.exists():
        typer.echo(table.read_text(encoding="utf-8").split("\n\n")[0])
    typer.echo(f"written under {folder}: " + ", ".join(p.name for p in written))


@app.command()
@user_errors_as_one_line
def loop(
    config: Annotated[Path, typer.Option(help="Loop config TOML.")],
    out: Annotated[Path, typer.Option(help="Run folder; a restart resumes where it stopped.")],
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    retries: RetriesOption = 2,
) -> None:
    """The GNN-MPPI data-collection loop: collect, retrain, evaluate, iteration by iteration.
    Collection episodes run in parallel on Ray; training runs in this process."""
    from tensegrity_mpc.experiments.loop import load_loop_config, run_loop

    load_loop_config(config)
    check_output_folder(out)
    status = run_loop(
        config,
        out,
        progress=lambda message: typer.echo(message, err=True),
        parallel=parallel_settings(workers, ray_address, retries),
    )
    for iteration, record in sorted(status["iterations"].items(), key=lambda kv: int(kv[0])):
        typer.echo(
            f"iteration {iteration}: held-out e_pos {record['e_pos']:.5f} m, "
            f"e_rot {np.degrees(record['e_rot']):.2f} deg"
        )
    typer.echo(f"artefacts in {out}")
