"""The ``tensegrity-mpc`` command. Thin: parses arguments, calls the package, prints.

A user's mistake (a bad file, an unknown name, a bad number) ends with one line on
stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import os

# Headless rendering: MuJoCo picks its OpenGL back end when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from tensegrity_mpc.errors import UserError

app = typer.Typer(
    help="Model predictive control of tensegrity robots over a learned GNN dynamics model.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
courses_app = typer.Typer(help="List and inspect navigation courses.", no_args_is_help=True)
app.add_typer(courses_app, name="courses")

EXIT_USER_ERROR = 2


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def user_errors_as_one_line(function: Callable[..., Any]) -> Callable[..., Any]:
    """Turn ``UserError`` (and bad values) raised by a command into one line and exit 2."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except UserError as error:
            _fail(str(error))
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


CourseArgument = Annotated[str, typer.Argument(help="A bundled course name or a course TOML path.")]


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
    variant_seed: Annotated[int, typer.Option(help="Seed of a NAME_random variant.")] = 0,
) -> None:
    """Summarise a course and write a top-down picture of it."""
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.courses.picture import save_course_picture
    from tensegrity_mpc.courses.summary import summarize_course
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    loaded = load_course(course, variant_seed=variant_seed)
    _, width, height = resting_dimensions(RobotParameters())
    for line in summarize_course(loaded).lines(robot_width=width, robot_height=height):
        typer.echo(line)
    for box in loaded.boxes:
        typer.echo(
            f"  box {box.name} ({box.kind}): centre {tuple(round(v, 3) for v in box.center)} m,"
            f" half size {tuple(round(v, 3) for v in box.half_size)} m, euler {box.euler} deg"
        )
    path = out if out is not None else Path(f"{loaded.name}.png")
    _check_writable_file(path)
    save_course_picture(loaded, path)
    typer.echo(f"picture written to {path}")


def _check_writable_file(path: Path) -> None:
    if path.exists() and path.is_dir():
        raise UserError(f"{path} is a folder, not a file")


def _check_output_folder(path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise UserError(f"output folder {path} is a file")


@app.command()
@user_errors_as_one_line
def demo(
    course: Annotated[str, typer.Option(help="Course name or TOML path.")] = "flat_obstacles",
    seconds: Annotated[float, typer.Option(help="Simulated time (s).", min=0.1)] = 12.0,
    seed: Annotated[int, typer.Option(help="Seed: resting face and commands.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("outputs/demo"),
    fps: Annotated[int, typer.Option(help="Video frames per second.", min=1, max=100)] = 25,
) -> None:
    """Simulate the robot under a scripted cable pattern; write a video and pictures."""
    from tensegrity_mpc.demo import run_simulation_demo

    _check_output_folder(out)
    result = run_simulation_demo(course, seconds=seconds, seed=seed, out=out, fps=fps)
    for label, path in result.items():
        typer.echo(f"{label}: {path}")


@app.command()
@user_errors_as_one_line
def robot() -> None:
    """Print every robot parameter with its unit and source, and the resting size."""
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    params = RobotParameters()
    for name, value, unit, source in params.as_table():
        typer.echo(f"{name:28s} {value:12.6g} {unit:10s} {source}")
    depth, width, height = resting_dimensions(params)
    typer.echo(
        f"at rest: {height:.3f} m high, {width:.3f} m wide along the axis, "
        f"{depth:.3f} m deep along the heading; mass {3 * params.rod_mass:.2f} kg; "
        f"cables reel at up to {params.max_cable_speed * 100:.2f} cm/s"
    )


@app.command()
@user_errors_as_one_line
def version() -> None:
    """Print the package version."""
    from tensegrity_mpc import __version__

    typer.echo(__version__)


def main() -> None:
    """Entry point of the ``tensegrity-mpc`` command."""
    try:
        app()
    except UserError as error:  # raised outside a command body (argument callbacks)
        typer.echo(f"error: {error}", err=True)
        sys.exit(EXIT_USER_ERROR)
