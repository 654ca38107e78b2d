"""The ``tensegrity-mpc`` Typer application and its command groups; the commands
register themselves on these from their modules."""

from __future__ import annotations

import typer

app = typer.Typer(
    help="Model predictive control of tensegrity robots over a learned GNN dynamics model.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
courses_app = typer.Typer(help="List and inspect navigation courses.", no_args_is_help=True)
primitives_app = typer.Typer(
    help="Motion primitives: their effect, videos, and the gait search.", no_args_is_help=True
)
