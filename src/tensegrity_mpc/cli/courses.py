"""``tensegrity-mpc courses list|show``: the bundled courses and their pictures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_mpc.cli.app import courses_app
from tensegrity_mpc.cli.common import (
    SEED_MAX,
    CourseArgument,
    check_writable_file,
    user_errors_as_one_line,
)


@courses_app.command("list")
@user_errors_as_one_line
def courses_list() -> None:
    """List the bundled courses and their randomised training variants."""
    from tensegrity_mpc.courses import known_course_names, load_course

    for name in known_course_names():
        course = load_course(name)
        use = "training" if course.training else "evaluation only"
        typer.echo(f"{name:24s} {course.time_limit:6.0f} s  {use:15s}  {course.description}")


@courses_app.command("show")
@user_errors_as_one_line
def courses_show(
    course: CourseArgument,
    out: Annotated[
        Path | None, typer.Option(help="PNG to write; default: COURSE-NAME.png here.")
    ] = None,
    variant_seed: Annotated[
        int, typer.Option(help="Seed of a NAME_random variant.", min=0, max=SEED_MAX)
    ] = 0,
) -> None:
    """Summarise a course and write a top-down picture of it."""
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.courses.picture import save_course_picture
    from tensegrity_mpc.courses.summary import summarize_course
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    loaded = load_course(course, variant_seed=variant_seed)
    # The course name is a plain word (courses.schema.NAME_PATTERN): the file stays here.
    path = out if out is not None else Path(f"{loaded.name}.png")
    check_writable_file(path)
    _, width, height = resting_dimensions(RobotParameters())
    for line in summarize_course(loaded).lines(robot_width=width, robot_height=height):
        typer.echo(line)
    for box in loaded.boxes:
        typer.echo(
            f"  box {box.name} ({box.kind}): centre {tuple(round(v, 3) for v in box.center)} m,"
            f" half size {tuple(round(v, 3) for v in box.half_size)} m, euler {box.euler} deg"
        )
    save_course_picture(loaded, path)
    typer.echo(f"picture written to {path}")
