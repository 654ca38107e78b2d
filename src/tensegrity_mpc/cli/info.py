"""``tensegrity-mpc demo``, ``robot`` and ``version``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_mpc.cli.app import app
from tensegrity_mpc.cli.common import SEED_MAX, check_output_folder, user_errors_as_one_line


@app.command()
@user_errors_as_one_line
def demo(
    course: Annotated[str, typer.Option(help="Course name or TOML path.")] = "flat_obstacles",
    seconds: Annotated[float, typer.Option(help="Simulated time (s).", min=0.1)] = 12.0,
    seed: Annotated[
        int, typer.Option(help="Seed: resting face and commands.", min=0, max=SEED_MAX)
    ] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("outputs/demo"),
    fps: Annotated[int, typer.Option(help="Video frames per second.", min=1, max=100)] = 25,
) -> None:
    """Simulate the robot under a scripted cable pattern; write a video and pictures."""
    from tensegrity_mpc.demo import run_simulation_demo

    check_output_folder(out)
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
