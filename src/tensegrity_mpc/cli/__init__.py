"""The ``tensegrity-mpc`` command. Thin: parses arguments, calls the package, prints.

One module per command group (``courses``, ``info``, ``primitives``, ``data``,
``model``, ``navigation``, ``experiments``); the options they share are declared once in
``cli.common`` and the one progress display is ``cli.progress``. A user's mistake (a bad
file, an unknown name, a bad number) ends with one line on stderr and exit status 2,
never a traceback.
"""

from __future__ import annotations

import os

# Headless rendering: MuJoCo picks its OpenGL back end when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import importlib
import sys

import typer

from tensegrity_mpc.cli.app import app, courses_app, primitives_app
from tensegrity_mpc.cli.common import EXIT_USER_ERROR, mppi_settings
from tensegrity_mpc.errors import UserError

__all__ = ["app", "main", "mppi_settings"]

# The help lists the groups, then the commands in the order their modules register them.
app.add_typer(courses_app, name="courses")
app.add_typer(primitives_app, name="primitives")
COMMAND_MODULES = ("courses", "primitives", "info", "navigation", "data", "model", "experiments")
for _module in COMMAND_MODULES:
    importlib.import_module(f"tensegrity_mpc.cli.{_module}")


def main() -> None:
    """Entry point of the ``tensegrity-mpc`` command."""
    try:
        app()
    except UserError as error:  # raised outside a command body (argument callbacks)
        typer.echo(f"error: {error}", err=True)
        sys.exit(EXIT_USER_ERROR)
