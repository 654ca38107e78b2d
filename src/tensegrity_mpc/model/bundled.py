"""The model shipped with the package (see ``data/MODEL_CARD.md``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from tensegrity_mpc.errors import UserError


def bundled_model_path() -> Path:
    path = Path(str(resources.files("tensegrity_mpc.model.data").joinpath("bundled.pt")))
    if not path.is_file():
        raise UserError(f"the bundled model {path} is missing; pass --model CHECKPOINT")
    return path
