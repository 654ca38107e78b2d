"""Course files: the bundled ones load and build; bad ones are refused in one line."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from conftest import course_text, run_cli

from tensegrity_mpc.courses import (
    RANDOMIZED_BASES,
    bundled_course_names,
    known_course_names,
    load_course,
    parse_course,
    randomize_course,
)
from tensegrity_mpc.courses.summary import distance_to_footprint, summarize_course
from tensegrity_mpc.courses.variants import START_CLEARANCE
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.mjcf import build_mjcf

PAPER_COURSES = (
    "flat_obstacles",
    "incline",
    "narrow_passage",
    "low_clearance",
    "obstacle_course_3d",
)


def test_the_bundled_courses_are_there():
    names = bundled_course_names()
    assert set(names) == {"flat", *PAPER_COURSES, "rough", "rough_hill"}
    for rough in ("rough", "rough_hill"):
        course = load_course(rough)
        assert course.terrain is not None and not course.training, "evaluation terrain"
    limits = {name: load_course(name).time_limit for name in PAPER_COURSES}
    assert limits == {
        "flat_obstacles": 1200.0,
        "incline": 600.0,
        "narrow_passage": 400.0,
        "low_clearance": 120.0,
        "obstacle_course_3d": 900.0,
    }
    assert not load_course("obstacle_course_3d").training


@pytest.mark.parametrize("name", known_course_names())
def test_each_course_loads_and_its_boxes_exist_in_the_model(name):
    course = load_course(name)
    model = mujoco.MjModel.from_xml_string(build_mjcf(RobotParameters(), course))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for box in course.boxes:
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"box_{box.name}")
        assert geom >= 0, box.name
        assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX
        np.testing.assert_allclose(model.geom_size[geom], box.half_size)
        np.testing.assert_allclose(data.geom_xpos[geom], box.center, atol=1e-9)
        # Our Euler convention is MuJoCo's.
        np.testing.assert_allclose(data.geom_xmat[geom].reshape(3, 3), box.rotation(), atol=1e-9)


def test_the_incline_is_five_degrees_and_the_goal_is_at_the_top():
    course = load_course("incline")
    summary = summarize_course(course)
    assert summary.steepest_slope == pytest.approx(5.0)
    sim = TensegritySim(course, seed=0)
    assert sim.terrain_height(course.goal.x, course.goal.y) == pytest.approx(0.35, abs=0.005)
    assert sim.terrain_height(0.5, 0.0) == pytest.approx(0.0, abs=1e-3)
    assert sim.terrain_height(2.5, 0.0) == pytest.approx(2.0 * np.tan(np.deg2rad(5)), abs=1e-3)


def test_key_ratios_make_the_courses_hard_but_feasible():
    width, height = 0.323, 0.202  # resting width along the axis and height (rest poses)
    passage = summarize_course(load_course("narrow_passage")).smallest_wall_gap
    assert 1.1 < passage / width < 1.4
    clearance = summarize_course(load_course("low_clearance")).lowest_clearance
    assert 0.6 < clearance / height < 0.85


def test_an_unknown_course_name_lists_the_known_ones():
    with pytest.raises(UserError, match="unknown course 'nowhere'; known courses: flat, "):
        load_course("nowhere")


def test_a_course_file_with_only_the_documented_fields_loads(tmp_path: Path):
    path = tmp_path / "mine.toml"
    path.write_text(course_text())
    course = load_course(str(path))
    assert course.name == "test" and course.boxes[0].kind == "wall"
    assert course.training and course.description == ""


def one_box(kind: str, half_size: str) -> str:
    return (
        f'[[boxes]]\nname = "w"\nkind = "{kind}"\ncenter = [1.0, 0.0, 0.2]\n'
        f"half_size = {half_size}\n"
    )


BAD_FILES = {
    "toml syntax": (course_text(top='name = "test\ntime_limit = 60.0\n'), "TOML syntax error"),
    "unknown key": (
        course_text(goal="[goal]\nx = 2.0\ny = 0.0\nradius = 0.3\ncolour = 1\n"),
        "field 'goal.colour': unknown key",
    ),
    "missing key": (
        course_text(start="[start]\nx = 0.0\ny = 0.0\n"),
        "field 'start.heading': missing key",
    ),
    "negative size": (
        course_text(boxes=one_box(kind="wall", half_size="[-0.05, 0.3, 0.2]")),
        "field 'boxes.0.half_size': every half_size must be > 0",
    ),
    "goal radius zero": (
        course_text(goal="[goal]\nx = 2.0\ny = 0.0\nradius = 0.0\n"),
        "field 'goal.radius': Input should be greater than 0",
    ),
    "start outside": (
        course_text(start="[start]\nx = -5.0\ny = 0.0\nheading = 0.0\n"),
        "start (-5.0, 0.0) is outside the bounds",
    ),
    "goal outside": (
        course_text(goal="[goal]\nx = 2.0\ny = 4.0\nradius = 0.3\n"),
        "goal (2.0, 4.0) is outside the bounds",
    ),
    "goal in obstacle": (
        course_text(goal="[goal]\nx = 1.0\ny = 0.1\nradius = 0.3\n"),
        "goal (1.0, 0.1) is inside box 'wall'",
    ),
    "start in obstacle": (
        course_text(start="[start]\nx = 1.02\ny = 0.0\nheading = 0.0\n"),
        "start (1.02, 0.0) is inside box 'wall'",
    ),
    "unknown box kind": (
        course_text(boxes=one_box(kind="lava", half_size="[0.05, 0.3, 0.2]")),
        "field 'boxes.0.kind'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_course_files_are_refused_naming_file_and_field(case, tmp_path: Path):
    text, expected = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError) as error:
        load_course(str(path))
    message = str(error.value)
    assert message.startswith(f"course file {path}: ")
    assert expected in message
    assert "\n" not in message


def test_the_cli_refuses_a_bad_course_with_one_line_and_no_traceback(tmp_path: Path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILES["goal radius zero"][0])
    result = run_cli("courses", "show", str(path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "goal.radius" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in result.stderr
    assert not list(tmp_path.glob("*.png"))


def test_a_missing_course_file_is_named():
    with pytest.raises(UserError, match=r"course file missing/nothing\.toml: no such file"):
        load_course("missing/nothing.toml")


@pytest.mark.parametrize("base", RANDOMIZED_BASES)
def test_randomised_variants_are_valid_reproducible_and_different(base):
    course = load_course(base)
    first, again, other = (randomize_course(course, s) for s in (5, 5, 6))
    assert first == again
    assert first != other
    assert first.name == f"{base}_random"
    point = np.array([first.start.x, first.start.y])
    for wall in (b for b in first.boxes if b.kind == "wall"):
        assert distance_to_footprint(point, wall) >= START_CLEARANCE
    assert load_course(f"{base}_random", variant_seed=5) == first


@pytest.mark.parametrize("base", RANDOMIZED_BASES)
def test_every_randomised_variant_leaves_the_goal_reachable_on_the_cost_map(base):
    """A wall shifted over the goal used to make MPPI-driven collection on
    ``narrow_passage_random`` stop with "the goal is blocked on the cost map"."""
    from tensegrity_mpc.control.costmap import CostMap
    from tensegrity_mpc.control.settings import MPPISettings

    course = load_course(base)
    for seed in range(40):
        variant = randomize_course(course, seed)
        cost_map = CostMap.from_settings(variant, MPPISettings())  # raises if blocked
        assert np.isfinite(cost_map.value_at(variant.start.x, variant.start.y)), seed


def test_parse_course_names_its_source():
    with pytest.raises(UserError, match="course file <memory>: "):
        parse_course("name = 3", "<memory>")


def test_a_course_over_a_cost_map_outlines_floors_and_ramps_only():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tensegrity_mpc.courses.picture import draw_course

    figure, axes = plt.subplots()
    # The ramp and platform would hide the cost map drawn under them if they were filled.
    draw_course(load_course("incline"), axes, over_cost_map=True)
    filled = {patch.get_label(): patch.get_fill() for patch in axes.patches if patch.get_label()}
    assert filled["ramp"] is False and filled["floor"] is False
    draw_course(load_course("flat_obstacles"), axes, over_cost_map=True)
    assert [p.get_fill() for p in axes.patches if p.get_label() == "wall"] == [True]
    plt.close(figure)
