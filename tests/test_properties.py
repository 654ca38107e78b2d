"""Property-based tests (hypothesis): any course, training, experiment or loop file, however
hostile, is either refused in one clean line or accepted and usable.

A course file is generated from a valid one by hostile edits: numbers replaced by NaN,
infinities, huge, negative or zero values; strings by names with path characters; values
of the wrong type or length; keys removed or added; up to 150 boxes. Each accepted course
must simulate 1 s and build its cost map (or refuse that in one line).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
from conftest import course_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tensegrity_mpc.errors import UserError

HOSTILE_NUMBERS = [
    math.nan, math.inf, -math.inf, 1e308, -1e308, 1e9, -1e9, -1.0, 0.0, 1e-300, 3.0, 250.0,
]  # fmt: skip
HOSTILE_STRINGS = ["", "../../escape", "a/b", "..", ".hidden", "x" * 500, "ok_name", "é", "<x>"]
HOSTILE_VALUES = st.one_of(
    st.sampled_from(HOSTILE_NUMBERS),
    st.sampled_from(HOSTILE_STRINGS),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.booleans(),
    st.lists(st.sampled_from(HOSTILE_NUMBERS), max_size=5),
    st.just({}),
)
SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def to_toml(data: dict) -> str:
    """A small TOML writer: top-level keys, tables and arrays of tables of plain values."""
    lines = []
    tables = {k: v for k, v in data.items() if isinstance(v, dict) and v}
    arrays = {k: v for k, v in data.items() if isinstance(v, list) and v and isinstance(v[0], dict)}
    for key, value in data.items():
        if key not in tables and key not in arrays:
            lines.append(f"{key} = {toml_value(value)}")
    for key, table in tables.items():
        lines.append(f"[{key}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    for key, rows in arrays.items():
        for row in rows:
            lines.append(f"[[{key}]]")
            lines += [f"{k} = {toml_value(v)}" for k, v in row.items()]
    return "\n".join(lines) + "\n"


@st.composite
def hostile_courses(draw) -> str:
    data = tomllib.loads(course_text())
    for _ in range(draw(st.integers(0, 4))):
        where = draw(st.sampled_from(["top", "start", "goal", "box", "delete", "boxes"]))
        if where == "top":
            key = draw(st.sampled_from(["name", "time_limit", "bounds", "description", "extra"]))
            data[key] = draw(HOSTILE_VALUES)
        elif where in ("start", "goal") and isinstance(data.get(where), dict):
            key = draw(st.sampled_from(["x", "y", "heading", "radius"]))
            data[where][key] = draw(HOSTILE_VALUES)
        elif where == "box" and isinstance(data.get("boxes"), list) and data["boxes"]:
            key = draw(st.sampled_from(["name", "kind", "center", "half_size", "euler"]))
            data["boxes"][0][key] = draw(HOSTILE_VALUES)
        elif where == "delete":
            key = draw(st.sampled_from(["name", "time_limit", "bounds", "start", "goal", "boxes"]))
            data.pop(key, None)
        else:
            count = draw(st.sampled_from([0, 2, 50, 150]))
            data["boxes"] = [
                {
                    "name": f"b{k}",
                    "kind": "floor",
                    "center": [-0.9 + 0.01 * (k % 50), 0.9, 0.0],
                    "half_size": [0.004, 0.05, 0.01],
                }
                for k in range(count)
            ]
    return to_toml(data)


def assert_one_clean_line(error: UserError) -> None:
    message = str(error)
    assert message and "\n" not in message and "Traceback" not in message


@SETTINGS
@given(text=hostile_courses())
def test_any_course_file_is_refused_cleanly_or_simulates(text: str, tmp_path: Path):
    from tensegrity_mpc.control.costmap import CostMap
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.sim import TensegritySim

    path = tmp_path / "course.toml"
    path.write_text(text)
    try:
        course = load_course(path)
    except UserError as error:
        assert_one_clean_line(error)
        return
    sim = TensegritySim(course, seed=0)
    sim.reset()
    for _ in range(100):  # 1 s
        observation = sim.step(np.zeros(6))
    assert np.all(np.isfinite(observation.end_caps))
    try:
        CostMap.from_course(course, 0.02)
    except UserError as error:  # e.g. a goal inside a floor's footprint: refused, not a crash
        assert_one_clean_line(error)


CONFIG_KEYS = {
    "train": ["steps", "seed", "batch_size", "learning_rate", "final_learning_rate", "variant"],
    "experiment": ["courses", "controllers", "trials", "seed", "time_limit", "samples", "horizon"],
    "loop": ["iterations", "seed", "duration", "mppi_samples", "mppi_horizon", "courses"],
}


@st.composite
def hostile_configs(draw) -> tuple[str, str]:
    kind = draw(st.sampled_from(sorted(CONFIG_KEYS)))
    data = {}
    for key in draw(st.lists(st.sampled_from(CONFIG_KEYS[kind]), max_size=4, unique=True)):
        data[key] = draw(HOSTILE_VALUES)
    if draw(st.booleans()):
        data[draw(st.sampled_from(["unknown", "model", "[section]"]))] = draw(HOSTILE_VALUES)
    return kind, to_toml({k: v for k, v in data.items() if not k.startswith("[")})


@SETTINGS
@given(case=hostile_configs())
def test_any_config_file_is_refused_cleanly_or_loads(case: tuple[str, str], tmp_path: Path):
    from tensegrity_mpc.experiments.grid import load_experiment_config
    from tensegrity_mpc.experiments.loop import load_loop_config
    from tensegrity_mpc.model.config import load_train_config

    kind, text = case
    path = tmp_path / f"{kind}.toml"
    path.write_text(text)
    loaders = {
        "train": load_train_config,
        "experiment": load_experiment_config,
        "loop": load_loop_config,
    }
    try:
        loaders[kind](path)
    except UserError as error:
        assert_one_clean_line(error)
