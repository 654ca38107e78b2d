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


@pytest.mark.parametrize(
    "path", sorted(CONFIGS.glob("courses/*/*.toml")), ids=lambda p: str(p.relative_to(CONFIGS))
)
def test_shipped_held_out_course_file_loads(path: Path):
    """The course files in folders under configs/courses/ (the held-out hills, the 3D
    course's final-wall screen) load and are kept out of training."""
    from tensegrity_mpc.courses import load_course

    assert not load_course(str(path)).training


NESTED = sorted(
    p for p in CONFIGS.glob("*/**/*.toml") if p.relative_to(CONFIGS).parts[0] != "courses"
)


@pytest.mark.parametrize("path", NESTED, ids=lambda p: str(p.relative_to(CONFIGS)))
def test_shipped_config_in_a_folder_parses(path: Path):
    """The experiment, loop and training files of the write-ups' folders (configs/*/):
    a loop names its training_config, a training file has a [model] table, the rest are
    experiments."""
    text = path.read_text(encoding="utf-8")
    if "training_config" in text:
        config = parse_toml_model(LoopConfig, text, str(path))
        for training in (config.training_config, config.initial_training_config):
            if training is not None:
                load_train_config(CONFIGS.parent / training)
    elif "[model]" in text:
        load_train_config(path)
    else:
        parse_toml_model(ExperimentConfig, text, str(path))
