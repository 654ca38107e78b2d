"""What every command shares: the one-line error handling, the option types declared
once, and the checks of output paths."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from tensegrity_mpc.control.settings import (
    DEFAULT_PRESET,
    MPPI_OPTION_NAMES,
    PRESETS,
    MPPIOptions,
    MPPISettings,
    default_preset,
)
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import check_output_folder

EXIT_USER_ERROR = 2

WorkersOption = Annotated[
    int | None,
    typer.Option(
        help="Parallel Ray workers (default: every core here; no cap on a cluster). "
        "1 runs serially in this process, without Ray.",
        min=1,
    ),
]
RayAddressOption = Annotated[
    str | None,
    typer.Option(help="An existing Ray cluster (e.g. auto, ray://HEAD:10001)."),
]
RetriesOption = Annotated[int, typer.Option(help="Re-runs of a task whose Ray worker died.", min=0)]
SEED_MAX = 2**32 - 1  # seeds are 32-bit (validation.SEED_LIMIT)
CourseArgument = Annotated[str, typer.Argument(help="A bundled course name or a course TOML path.")]

# The MPPI options of navigate and collect: control.settings.MPPIOptions. Each defaults to
# None, "take it from the preset" (--preset; by default gentle for mppi and oracle-mppi,
# tuned for the others); the help names every preset's value, so that a user sees what
# the plain command runs with.


def _both(name: str, unit: str = "") -> str:
    def shown(value: float | bool | str) -> str:
        if isinstance(value, bool):
            return "on" if value else "off"
        return value if isinstance(value, str) else f"{value:g}{unit}"

    # Parentheses, not brackets (here and in every help): the help is Rich markup, where
    # "[tuned: 2; ...]" reads as a style tag and vanishes.
    return "(" + "; ".join(f"{preset} {shown(PRESETS[preset][name])}" for preset in PRESETS) + ")"


#: What each preset is (the end of every ``--preset`` help).
PRESETS_HELP = (
    "tuned (the best measured), "
    "paper (the paper's settings, as in Table I's paper rows), turning (tuned, plus "
    "primitive proposals, heading weight 1 and a 4 s horizon, without stall recovery: "
    "MPPI that turns by itself), gentle (turning, plus a heading-aware cost-to-go: the "
    "angle measure, terminal heading weight 0.5, the cosine up slopes, 0.3 m past their "
    "tops and under ceilings) or hill (tuned, plus hill rolling within 70 degrees with "
    "the steep-hill gaits, the bounds as walls and an orientation tolerance of 70: the "
    "hybrid that climbs rough hills)."
)
PresetOption = Annotated[
    str | None,
    typer.Option(
        help="Where the MPPI options not given come from (default: gentle for mppi and "
        f"oracle-mppi, tuned for the others): {PRESETS_HELP}",
        show_default=False,
    ),
]
SamplesOption = Annotated[
    int | None, typer.Option(help=f"MPPI samples. {_both('samples')}", min=1, show_default=False)
]
ClearancePenaltyOption = Annotated[
    float | None,
    typer.Option(
        help="Cost-map weight that keeps paths off walls (0: plain metres). "
        + _both("clearance_penalty"),
        min=0.0,
        show_default=False,
    ),
]
HorizonOption = Annotated[
    float | None,
    typer.Option(
        help=f"MPPI planning horizon (s), whole 0.5 s knots. {_both('horizon', ' s')}",
        show_default=False,
    ),
]
StallRecoveryOption = Annotated[
    float | None,
    typer.Option(
        help="Release every cable after this many s of MPPI without 5 cm of progress "
        f"(0: off, as in the paper). {_both('stall_recovery', ' s')}",
        min=0.0,
        show_default=False,
    ),
]


def _valued(name: str, kind: type, help_text: str, unit: str = "") -> Any:
    """A valued MPPI option (``None``: from the preset), its help ending in every preset's
    value."""
    return Annotated[
        kind | None, typer.Option(help=help_text + _both(name, unit), show_default=False)
    ]


BodyWeightOption = _valued(
    "body_weight",
    float,
    "Cost (m) per m that predicted end caps push into walls and ceilings (0: off). ",
)
HeadingWeightOption = _valued(
    "heading_weight",
    float,
    "Cost (m) of rolling across the cost map's descent direction (0: off). ",
)
HeadingMeasureOption = _valued(
    "heading_measure",
    str,
    "How the heading term measures the misalignment with the descent: cosine (1 - |cos|, "
    "flat near 0) or angle (the angle over 90 degrees). ",
)
HeadingOnSlopesOption = _valued(
    "heading_on_slopes",
    str,
    "Where the ground under the CoM slopes more than 3 degrees the heading terms are the "
    "same as elsewhere, measure the misalignment by the cosine (1 - |cos|, flat near 0; "
    "cosine-uphill: only where the cost map's descent leads up the slope), or are off "
    "(more than the footprint radius from the slope's edge): "
    "same | cosine | cosine-uphill | off. ",
)
HeadingCosinePastClimbsOption = _valued(
    "heading_cosine_past_climbs",
    float,
    "With --heading-on-slopes cosine or cosine-uphill, the cosine also measures the "
    "misalignment on the level ground within this distance (m) past the top of a climb, "
    "so the measure does not change at a ramp's lip (0: off). ",
    " m",
)
HeadingTerminalWeightOption = _valued(
    "heading_terminal_weight",
    float,
    "Cost (m) of the misalignment with the descent at the plan's last step: a "
    "heading-aware cost-to-go (0: off). ",
)
FootprintRadiusOption = _valued(
    "footprint_radius", float, "Walls' inflation on the cost map (m). ", " m"
)
NoiseCorrelationOption = _valued(
    "noise_correlation",
    float,
    "Correlation of successive knots' exploration noise, in [0, 1). ",
)
TemperatureOption = _valued(
    "temperature",
    float,
    "MPPI's temperature (m of cost; the paper's beta): higher averages more samples into "
    "the plan. ",
    " m",
)
SolveIterationsOption = _valued(
    "solve_iterations",
    int,
    "Rounds of MPPI per solve, each around the plan the last one moved (1: the paper's). ",
)
NoiseAnnealOption = _valued(
    "noise_anneal",
    float,
    "Each further round's noise std as a fraction of the previous one's, in (0, 1]. ",
)
OrientationToleranceOption = _valued(
    "orientation_tolerance",
    float,
    "Hybrid: heading error (degrees) beyond which a turning primitive takes over from "
    "MPPI (Algorithm 1's alpha). ",
    " degrees",
)
CorridorWidthOption = _valued(
    "corridor_width",
    float,
    "Hybrid: where the free width across the cost map's descent is below this (m), the "
    "roll primitive rolls along the descent instead of MPPI (0: off). ",
    " m",
)
RealignToleranceOption = _valued(
    "realign_tolerance",
    float,
    "Hybrid: after a stall release the next decision turns unless the heading is within "
    "this (degrees) of the cost map's descent (0: off). ",
    " degrees",
)
HillRollToleranceOption = _valued(
    "hill_roll_tolerance",
    float,
    "Hybrid with --hill-rolling: up a hill the roll primitive rolls while the heading is "
    "within this (degrees) of the cost map's descent; MPPI decides beyond it, up to the "
    "orientation tolerance. ",
    " degrees",
)
NearGoalPatienceOption = _valued(
    "near_goal_patience",
    float,
    "Hybrid: near the goal MPPI decides only while the distance to the goal fell 5 cm "
    "within this many s; then turning primitives may take over (0: MPPI always). ",
    " s",
)


def _switch(name: str, help_text: str) -> Any:
    """An on/off MPPI option ``--NAME/--no-NAME`` (``None``: from the preset)."""
    flag = name.replace("_", "-")
    return Annotated[
        bool | None,
        typer.Option(f"--{flag}/--no-{flag}", help=help_text + _both(name), show_default=False),
    ]


PrimitiveProposalsOption = _switch(
    "primitive_proposals", "Put the motion primitives' cable patterns among MPPI's candidates. "
)
SwitchbacksOption = _switch(
    "switchbacks",
    "Hybrid: climb hills too steep to climb head-on slanting, turning at the bounds. ",
)
HeadingOffUnderCeilingsOption = _switch(
    "heading_off_under_ceilings",
    "The heading terms are 0 where the CoM is within the footprint radius of a ceiling's "
    "footprint (a body squeezed flat swings its rod axes without turning). ",
)
HeadingCosineUnderCeilingsOption = _switch(
    "heading_cosine_under_ceilings",
    "The heading terms measure the misalignment by the cosine (1 - |cos|, flat near 0) "
    "where the CoM is within the footprint radius of a ceiling's footprint, whatever "
    "--heading-measure. ",
)
MppiNearCeilingsOption = _switch(
    "mppi_near_ceilings",
    "Hybrid: MPPI decides within 0.3 m of a ceiling's footprint; no turn primitive is "
    "started there. ",
)


HillRollingOption = _switch(
    "hill_rolling",
    "Hybrid: up hills steeper than 3 degrees the roll primitive climbs instead of MPPI "
    "(with --gaits hill: rolls that climb 7 degrees head-on). ",
)
BoundsAsWallsOption = _switch(
    "bounds_as_walls",
    "The course bounds count as walls on the cost map (blocked within the footprint "
    "radius, the clearance penalty beside them): its descent turns back from the edge. ",
)
GaitsOption = Annotated[
    str | None,
    typer.Option(
        help="The gaits the primitives play (hybrid turns and corridor rolls, MPPI's "
        "primitive proposals): bundled (level ground), hill (searched on a 7 degree hill), "
        "bumpy_hill (the same with 5 cm bumps), steep_hill (on 9 degrees with bumps, rolls "
        "that keep their heading) or a gait TOML file. " + _both("gaits"),
        show_default=False,
    ),
]


def mppi_options(preset: str = DEFAULT_PRESET, **values: float | int | None) -> MPPIOptions:
    """The MPPI options of the command line (``None``: from ``preset``), checked before
    any work starts."""
    from pydantic import ValidationError

    given = {name: value for name, value in values.items() if value is not None}
    try:
        return MPPIOptions(preset=preset, **given)
    except ValidationError as error:
        first = error.errors()[0]
        message = first["msg"].removeprefix("Value error, ")
        if first["loc"]:
            name = str(first["loc"][0])
        else:  # a check across options names the first as "NAME: ..."
            name, _, message = message.partition(": ")
        raise UserError(f"--{name.replace('_', '-')}: {message}") from None


def mppi_options_of(arguments: dict[str, Any]) -> MPPIOptions:
    """The MPPI options among a command's arguments (its ``locals()``): ``preset`` (``None``:
    the ``controller``'s default preset) and each of ``MPPIOptions``' fields, ``None``
    where not given."""
    names = [name for name in MPPI_OPTION_NAMES if name != "preset"]
    preset = arguments["preset"] or default_preset(arguments.get("controller"))
    return mppi_options(preset, **{name: arguments[name] for name in names})


def mppi_settings(preset: str = DEFAULT_PRESET, **values: float | int | None) -> MPPISettings:
    """The full MPPI settings from the command line's options."""
    return mppi_options(preset, **values).settings()


def invocation() -> str:
    """This process's command line, as a user would type it again."""
    import shlex

    return " ".join(["tensegrity-mpc", *(shlex.quote(arg) for arg in sys.argv[1:])])


def parallel_settings(workers: int | None, ray_address: str | None, retries: int):
    from tensegrity_mpc.parallel import ParallelSettings

    return ParallelSettings(workers=workers, ray_address=ray_address, retries=retries)


def fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def user_errors_as_one_line(function: Callable[..., Any]) -> Callable[..., Any]:
    """Turn ``UserError`` (and bad values) raised by a command into one line and exit 2."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except UserError as error:
            fail(str(error))
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


def check_writable_file(path: Path) -> None:
    """Refuse, before any work, an output file that could not be written."""
    if path.exists() and path.is_dir():
        raise UserError(f"{path} is a folder, not a file")
    check_output_folder(path.parent if str(path.parent) else Path("."))


def with_extra_values(values: list[str] | None, context: typer.Context) -> list[str]:
    """``values`` of a list option and the command's extra arguments after them, so that
    ``--courses a b c`` gives ``[a, b, c]`` as ``--courses a --courses b --courses c`` does
    (for a command with ``context_settings={"allow_extra_args": True}``); an extra
    argument that looks like an option is refused."""
    unknown = [argument for argument in context.args if argument.startswith("-")]
    if unknown:
        raise UserError(f"unknown option {unknown[0]}")
    return list(values or []) + list(context.args)
