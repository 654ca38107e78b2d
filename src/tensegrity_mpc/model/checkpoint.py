"""Checkpoints: everything needed to rebuild, resume or audit a model, in one file.

A checkpoint (``torch.save`` of a dict, written atomically) holds ``format``,
``format_version``, ``train_config`` (the full training config, model config inside),
``robot_parameters``, ``state_dict`` (weights and normaliser buffers), ``optimizer``
(its state), ``step``, ``best`` (the validation metrics that chose it and its step),
``history`` (logged metrics), ``datasets`` (each dataset folder's manifest: provenance),
``planning_episodes`` (the dataset whose states the planning selection drew on, or
``None``; absent from checkpoints written before it existed) and ``provenance`` (package
version, git commit).

Trust model: a checkpoint is data, not code. It is read with ``torch.load(...,
weights_only=True)``, which unpickles tensors and plain containers (dict, list, str,
numbers) only; a file that asks for any other Python object is refused before anything in
it runs.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path
from typing import Any

import torch
from pydantic import ValidationError

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import atomic_output_path
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.dynamics import GNNModel
from tensegrity_mpc.robot import RobotParameters

CHECKPOINT_FORMAT = "tensegrity-mpc/gnn-checkpoint"
CHECKPOINT_FORMAT_VERSION = 1


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    payload = dict(payload, format=CHECKPOINT_FORMAT, format_version=CHECKPOINT_FORMAT_VERSION)
    with atomic_output_path(path) as temporary:
        torch.save(payload, temporary)


def read_checkpoint(path: Path | str) -> dict[str, Any]:
    """The checkpoint's contents; one-line ``UserError`` when missing or corrupt."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"checkpoint {path}: a folder, not a checkpoint file")
    if not path.is_file():
        raise UserError(f"checkpoint {path}: no such file")
    try:
        # weights_only: tensors and plain data only; a pickled object is refused unrun.
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        # torch names the Python object a file asks for ("unsupported GLOBAL ..."); any
        # other unpickling error is a damaged or foreign file.
        if "unsupported global" not in str(error).lower():
            raise UserError(f"checkpoint {path}: unreadable (not a PyTorch checkpoint)") from None
        raise UserError(
            f"checkpoint {path}: refused: it holds Python objects other than tensors and "
            "plain data (a checkpoint is never run as code)"
        ) from None
    except Exception as error:  # torch raises many kinds for a damaged file
        raise UserError(f"checkpoint {path}: unreadable ({type(error).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise UserError(f"checkpoint {path}: not a tensegrity-mpc GNN checkpoint")
    if payload.get("format_version") != CHECKPOINT_FORMAT_VERSION:
        raise UserError(
            f"checkpoint {path}: format version {payload.get('format_version')}, "
            f"this package reads {CHECKPOINT_FORMAT_VERSION}"
        )
    return payload


def load_model(
    path: Path | str, params: RobotParameters | None = None
) -> tuple[GNNModel, dict[str, Any]]:
    """Rebuild the model of a checkpoint; refuse one trained for other robot parameters."""
    payload = read_checkpoint(path)
    params = params or RobotParameters()
    expected = {f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)}
    stored = payload.get("robot_parameters", {})
    differing = sorted(
        name
        for name, value in expected.items()
        if abs(stored.get(name, float("nan")) - value) > 1e-12
    )
    if differing:
        raise UserError(
            f"checkpoint {path}: trained for other robot parameters ({', '.join(differing[:3])}"
            f"{', ...' if len(differing) > 3 else ''})"
        )
    try:
        config = TrainConfig.model_validate(payload["train_config"])
        model = GNNModel(config.model, params)
        model.load_state_dict(payload["state_dict"])
    except (KeyError, ValidationError, RuntimeError, TypeError) as error:
        raise UserError(
            f"checkpoint {path}: its model cannot be built ({type(error).__name__}: "
            f"{str(error).splitlines()[0][:120]})"
        ) from None
    model.eval()
    return model, payload


def named_checkpoints(items: list[str]) -> dict[str, Path]:
    """``NAME=CHECKPOINT`` or ``CHECKPOINT`` items -> {name: path}; a bare checkpoint is named
    after its folder (or its file, where it has none). ``UserError`` for a name given twice."""
    checkpoints: dict[str, Path] = {}
    for item in items:
        name, _, path = item.rpartition("=")
        path_obj = Path(path)
        name = name or (path_obj.parent.name if path_obj.parent.name else path_obj.stem)
        if name in checkpoints:
            raise UserError(f"model name {name!r} given twice; use NAME=CHECKPOINT")
        checkpoints[name] = path_obj
    return checkpoints
