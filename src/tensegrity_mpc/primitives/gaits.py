"""Gaits: the motion primitives as sequences of cable rest-length targets.

A gait is written for the canonical resting face (``CANONICAL_FACE``) and run on any face
through the prism's symmetry (``symmetry``). Each phase gives a normalised target per
actuated cable (0 = the shortest rest length, 1 = the longest) and how long to hold it
once reached. Every primitive ends by returning the cables to their resting lengths and
waiting until the robot is still.

The gait parameters are found by a search (``tensegrity_mpc.primitives.search``) and
stored in ``data/gaits.toml``, which this module loads.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.validation import parse_toml_model, require_file

#: Names of the primitives, in a fixed order.
NAMES: tuple[str, ...] = ("roll_forward", "roll_backward", "cw", "ccw")
#: The face the gaits are written for: end caps 0 and 2 (left) and 5 (right) on the ground.
CANONICAL_FACE: tuple[int, int, int] = (0, 2, 5)
#: What each primitive becomes on a face reached by a half-turn symmetry (heading reversed).
ON_REVERSED_FACE = {"roll_forward": "roll_backward", "roll_backward": "roll_forward"}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class GaitPhase(_Strict):
    targets: tuple[float, float, float, float, float, float] = Field(
        description="normalised rest-length target per canonical cable, 0 shortest, 1 longest"
    )
    hold: float = Field(ge=0.0, description="s to hold the targets once reached")


class Gait(_Strict):
    phases: tuple[GaitPhase, ...] = Field(min_length=1)


class Tracking(_Strict):
    """PID on each cable's rest length; the output is the motor command, saturated at 1."""

    proportional: float = Field(gt=0.0, description="1/m: command per metre of error")
    integral: float = Field(ge=0.0, description="1/(m s)")
    derivative: float = Field(ge=0.0, description="s/m")
    tolerance: float = Field(gt=0.0, description="m: a target counts as reached within this")
    phase_timeout: float = Field(gt=0.0, description="s: a phase ends after this regardless")
    settle_speed: float = Field(gt=0.0, description="m/s: end caps slower than this are still")
    settle_time: float = Field(ge=0.0, description="s the robot must stay still at the end")
    settle_timeout: float = Field(gt=0.0, description="s: the final rest ends after this")


class GaitLibrary(_Strict):
    """The contents of ``gaits.toml``."""

    description: str = ""
    search: dict[str, str | int | float] = Field(default_factory=dict)
    tracking: Tracking
    gaits: dict[str, Gait]

    def gait(self, name: str) -> Gait:
        if name not in self.gaits:
            raise UserError(f"unknown primitive {name!r}; known: {', '.join(NAMES)}")
        return self.gaits[name]


def parse_gait_library(text: str, source: str) -> GaitLibrary:
    library = parse_toml_model(GaitLibrary, text, f"gait file {source}")
    missing = [name for name in NAMES if name not in library.gaits]
    if missing:
        raise UserError(f"gait file {source}: missing gaits: {', '.join(missing)}")
    return library


#: The bundled gait libraries by name: ``bundled``, searched on level ground (the paper's
#: primitives); ``hill``, searched on a 7 degree hill (``primitives search --slope 7``):
#: rolls that climb 7-10 degrees head-on from every face, turns that slide about half as
#: far down it; ``bumpy_hill``, searched on the same hill with 5 cm bumps (``--bumps
#: 0.05``): rolls that climb further, on smooth and bumpy hills alike
#: (docs/results/rough_terrain/README.md).
BUNDLED_GAITS = {
    "bundled": "gaits.toml",
    "hill": "hill_gaits.toml",
    "bumpy_hill": "bumpy_hill_gaits.toml",
    "steep_hill": "steep_hill_gaits.toml",
}


def load_gait_library(path: Path | str | None = None) -> GaitLibrary:
    """The bundled gaits (``None`` or ``"bundled"``), another bundled library by its name in
    ``BUNDLED_GAITS``, or the gaits in the TOML file at ``path``."""
    if path is None or (isinstance(path, str) and path in BUNDLED_GAITS):
        file = BUNDLED_GAITS[path or "bundled"]
        text = resources.files("tensegrity_mpc.primitives.data").joinpath(file).read_text()
        return parse_gait_library(text, f"<bundled {file}>")
    path = Path(path)
    require_file(path, f"gait file {path}")
    return parse_gait_library(path.read_text(encoding="utf-8"), str(path))


def gait_library_to_toml(library: GaitLibrary) -> str:
    """TOML text of a library, written so that the same library gives the same bytes."""
    lines = []
    if library.description:
        lines.append(f"description = {_quote(library.description)}")
    lines.append("")
    lines.append("[search]")
    for key in sorted(library.search):
        value = library.search[key]
        lines.append(f"{key} = {_quote(value) if isinstance(value, str) else _number(value)}")
    lines.append("")
    lines.append("[tracking]")
    for key, value in library.tracking.model_dump().items():
        lines.append(f"{key} = {_number(value)}")
    for name in NAMES:
        for phase in library.gaits[name].phases:
            lines.append("")
            lines.append(f"[[gaits.{name}.phases]]")
            lines.append("targets = [" + ", ".join(_number(t) for t in phase.targets) + "]")
            lines.append(f"hold = {_number(phase.hold)}")
    return "\n".join(lines) + "\n"


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _number(value: float | int) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return repr(round(float(value), 6))
