"""Every config shipped in configs/ parses against its schema (typos would fail here)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tensegrity_mpc.experiments.grid import ExperimentConfig
from tensegrity_mpc.experiments.loop import LoopConfig
from tensegrity_mpc.model.config import load_train_config
from tensegrity_mpc.validation import parse_toml_model

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_shipped_config_parses(path: Path):
    text = path.read_text(encoding="utf-8")
    if path.name.startswith("experiment_"):
        parse_toml_model(ExperimentConfig, text, str(path))
    elif path.name.startswith("loop_"):
        config = parse_toml_model(LoopConfig, text, str(path))
        load_train_config(CONFIGS.parent / config.training_config)
    elif path.name.startswith("train_"):
        load_train_config(path)
    else:
        pytest.fail(f"{path.name}: no schema known for this config name")


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("courses/*.toml")), ids=lambda p: p.name)
def test_shipped_course_file_loads(path: Path):
    from tensegrity_mpc.courses import load_course

    assert load_course(str(path)).training
