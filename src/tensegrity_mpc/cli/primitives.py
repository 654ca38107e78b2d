"""``tensegrity-mpc primitives show|video|search``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from tensegrity_mpc.cli.app import primitives_app
from tensegrity_mpc.cli.common import SEED_MAX, check_writable_file, user_errors_as_one_line
from tensegrity_mpc.cli.progress import progress_bar
from tensegrity_mpc.courses.terrain import AMPLITUDE_MAX, SLOPE_MAX
from tensegrity_mpc.errors import UserError


@primitives_app.command("show")
@user_errors_as_one_line
def primitives_show(
    measure: Annotated[
        bool, typer.Option(help="Measure now in simulation instead of printing the stored table.")
    ] = False,
    trials: Annotated[int, typer.Option(help="Trials per resting face when measuring.", min=1)] = 2,
    gaits: Annotated[Path | None, typer.Option(help="Gait TOML file; default: bundled.")] = None,
    out: Annotated[Path | None, typer.Option(help="Write the measured table here (JSON).")] = None,
) -> None:
    """Print each primitive's SE(2) effect: mean ± std of dx, dy, dtheta and duration."""
    from tensegrity_mpc.primitives import load_gait_library
    from tensegrity_mpc.primitives.effects import (
        CONDITIONS,
        format_table,
        load_effects_table,
        measure_effects,
        save_effects_table,
    )

    if not measure:
        if gaits is not None or out is not None:
            raise UserError("--gaits and --out need --measure")
        table = load_effects_table()
        typer.echo("stored table (measure again with --measure):")
    else:
        library = load_gait_library(gaits)
        total = len(CONDITIONS) * 4 * 6 * trials
        with progress_bar("measuring primitives", total) as bar:
            table = measure_effects(library=library, trials_per_face=trials, progress=bar.advance)
        if out is not None:
            check_writable_file(out)
            save_effects_table(table, out)
    for line in format_table(table):
        typer.echo(line)


@primitives_app.command("video")
@user_errors_as_one_line
def primitives_video(
    name: Annotated[str, typer.Argument(help="roll_forward, roll_backward, cw or ccw.")],
    course: Annotated[str, typer.Option(help="Course name or TOML path.")] = "flat",
    face: Annotated[int, typer.Option(help="Resting face index (0-5).", min=0, max=5)] = 0,
    repeat: Annotated[int, typer.Option(help="Times to run it in a row.", min=1)] = 3,
    seed: Annotated[int, typer.Option(help="Simulation seed.", min=0, max=SEED_MAX)] = 0,
    out: Annotated[Path | None, typer.Option(help="MP4 to write; default: NAME.mp4.")] = None,
) -> None:
    """Render a primitive, run a few times in a row from a resting face, to MP4."""
    from tensegrity_mpc.primitives import NAMES
    from tensegrity_mpc.primitives.video import render_primitive_video

    if name not in NAMES:
        raise UserError(f"unknown primitive {name!r}; known: {', '.join(NAMES)}")
    path = out if out is not None else Path(f"{name}.mp4")
    check_writable_file(path)
    results = render_primitive_video(name, course, face=face, repeat=repeat, seed=seed, out=path)
    for result in results:
        dx, dy, dtheta = result.delta
        typer.echo(
            f"{name}: dx {100 * dx:+.1f} cm, dy {100 * dy:+.1f} cm, "
            f"dtheta {np.degrees(dtheta):+.1f} deg in {result.duration:.2f} s"
        )
    typer.echo(f"video written to {path}")


@primitives_app.command("search")
@user_errors_as_one_line
def primitives_search(
    seed: Annotated[int, typer.Option(help="Search seed.", min=0, max=SEED_MAX)] = 0,
    generations: Annotated[int, typer.Option(help="CMA-ES generations.", min=1)] = 20,
    population: Annotated[int, typer.Option(help="CMA-ES population.", min=2)] = 10,
    out: Annotated[Path, typer.Option(help="Gait TOML file to write.")] = Path("gaits.toml"),
    slope: Annotated[
        float,
        typer.Option(
            help="Search on a plane rising at this slope (degrees) instead of level "
            "ground: gaits that climb head-on and turn without sliding.",
            min=0.0,
            max=SLOPE_MAX,  # a course's own limit: a searched hill is one a course can have
        ),
    ] = 0.0,
    bumps: Annotated[
        float,
        typer.Option(
            help="Bumps (m, lowest to highest, 0.4 m wide) on the searched plane: gaits for "
            "rough hills.",
            min=0.0,
            max=AMPLITUDE_MAX,
        ),
    ] = 0.0,
    heading_weight: Annotated[
        float | None,
        typer.Option(
            help="m of the rolls' objective per rad a roll turns the robot (default: the "
            "bundled gaits' weight): heavier for rolls that keep their heading (on a hill "
            "every turn back slides downhill).",
            min=0.0,
            max=10.0,
            show_default=False,
        ),
    ] = None,
    slide_weight: Annotated[
        float | None,
        typer.Option(
            help="rad of the turns' objective per m a turn moves the robot (default: the "
            "bundled gaits' weight): heavier for turns that hold their ground on a hill.",
            min=0.0,
            max=100.0,
            show_default=False,
        ),
    ] = None,
) -> None:
    """Search the gaits by CMA-ES in simulation and write them as a gait TOML file.

    The bundled file is src/tensegrity_mpc/primitives/data/gaits.toml; the same seed and
    settings give the same file.
    """
    from tensegrity_mpc.io import write_text_atomic
    from tensegrity_mpc.primitives.gaits import NAMES, gait_library_to_toml
    from tensegrity_mpc.primitives.search import (
        ROLL_HEADING_WEIGHT,
        TURN_SLIDE_WEIGHT,
        search_gaits,
    )

    check_writable_file(out)
    with progress_bar("searching gaits", len(NAMES) * generations) as bar:
        library = search_gaits(
            seed=seed,
            generations=generations,
            population=population,
            progress=lambda name, generation, best: bar.advance(),
            slope=math.radians(slope),
            bumps=bumps,
            heading_weight=ROLL_HEADING_WEIGHT if heading_weight is None else heading_weight,
            slide_weight=TURN_SLIDE_WEIGHT if slide_weight is None else slide_weight,
        )
    write_text_atomic(out, gait_library_to_toml(library))
    for name in NAMES:
        typer.echo(f"{name}: objective {library.search[f'objective_{name}']}")
    typer.echo(f"gaits written to {out}")
