"""Reading user files: TOML parsing and pydantic validation with one-line errors.

Every error names what was read (``label``, e.g. ``course file mine.toml``), the field
and the problem, and is raised as ``UserError`` without the pydantic traceback.
"""

from __future__ import annotations

import tomllib
from typing import Annotated, Any, TypeVar

from pydantic import BaseModel, Field, ValidationError

from tensegrity_mpc.errors import UserError

ModelType = TypeVar("ModelType", bound=BaseModel)

#: Seeds are 32-bit: what numpy, torch and MuJoCo all take (negative or larger ones crashed
#: deep inside them).
SEED_LIMIT = 2**32
Seed = Annotated[int, Field(ge=0, lt=SEED_LIMIT, description="0 <= seed < 2**32")]


def describe_validation_error(error: ValidationError) -> str:
    """The first problem pydantic found, as ``field 'a.b': message``."""
    first = error.errors()[0]
    location = ".".join(str(part) for part in first["loc"]) or "(top level)"
    message = first["msg"]
    if first["type"] == "extra_forbidden":
        message = "unknown key"
    elif first["type"] == "missing":
        message = "missing key"
    message = message.removeprefix("Value error, ")
    return f"field '{location}': {message}"


def parse_toml(text: str, label: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise UserError(f"{label}: TOML syntax error: {error}") from None


def validate(model: type[ModelType], data: Any, label: str) -> ModelType:
    try:
        return model.model_validate(data)
    except ValidationError as error:
        raise UserError(f"{label}: {describe_validation_error(error)}") from None


def parse_toml_model(model: type[ModelType], text: str, label: str) -> ModelType:
    """Parse TOML ``text`` and validate it as ``model``."""
    return validate(model, parse_toml(text, label), label)


def known_names(values: tuple[str, ...], known, what: str) -> tuple[str, ...]:
    """``values`` unchanged if each is in ``known``; else a ValueError naming the unknown
    ones and the known ones (for pydantic field validators)."""
    unknown = [name for name in values if name not in known]
    if unknown:
        raise ValueError(f"unknown {what} {', '.join(unknown)}; known: {', '.join(known)}")
    return values


def require_file(path, label: str) -> None:
    """``UserError`` naming ``label`` (e.g. ``training config cfg.toml``) unless ``path``
    is a file: a folder is called a folder, not a missing file."""
    from pathlib import Path

    path = Path(path)
    if path.is_dir():
        raise UserError(f"{label}: a folder, not a file")
    if not path.is_file():
        raise UserError(f"{label}: no such file")
