"""Motion primitives: symmetry, tracking, the bundled gaits' effect, search, effects."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from tensegrity_mpc.courses import hill_course, load_course
from tensegrity_mpc.courses.schema import Course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.primitives import NAMES, PrimitiveRunner, execute, load_gait_library
from tensegrity_mpc.primitives.effects import (
    CONDITIONS,
    format_table,
    load_effects_table,
    measure_effects,
)
from tensegrity_mpc.primitives.gaits import gait_library_to_toml, parse_gait_library
from tensegrity_mpc.primitives.search import evaluate, search_gaits
from tensegrity_mpc.primitives.symmetry import SYMMETRIES, ground_face, symmetry_onto
from tensegrity_mpc.primitives.tracking import CableLengthTracker
from tensegrity_mpc.robot import (
    ACTUATED_CABLE_END_CAPS,
    PASSIVE_TENDON_END_CAPS,
    RobotParameters,
)
from tensegrity_mpc.sim import TensegritySim

FACES = RobotParameters().side_faces()


def test_names():
    assert NAMES == ("roll_forward", "roll_backward", "cw", "ccw")


def test_symmetries_preserve_the_structure_and_act_simply_on_faces():
    assert len({g.end_cap_map for g in SYMMETRIES}) == 6
    cables = {frozenset(pair) for pair in ACTUATED_CABLE_END_CAPS}
    tendons = {frozenset(pair) for pair in PASSIVE_TENDON_END_CAPS}
    rods = {frozenset((2 * i, 2 * i + 1)) for i in range(3)}
    for g in SYMMETRIES:
        for members in (cables, tendons, rods):
            assert {frozenset(g.end_cap_map[a] for a in pair) for pair in members} == members
        # Left ends stay left unless the symmetry is a half-turn.
        assert all((g.end_cap_map[a] % 2 != a % 2) == g.swaps_ends for a in range(6))
    for face in FACES:
        symmetry = symmetry_onto(FACES[0], face)
        assert {symmetry.end_cap_map[a] for a in FACES[0]} == set(face)
    with pytest.raises(ValueError, match="not a side face"):
        symmetry_onto(FACES[0], (0, 2, 4))


def test_ground_face_is_the_lowest_face(flat_sim):
    caps = flat_sim.true_end_caps()
    assert ground_face(caps, FACES) == FACES[0]


def test_tracker_saturates_and_converges():
    library = load_gait_library()
    tracker = CableLengthTracker(library.tracking, 0.01)
    far = tracker.command(np.full(6, 0.15), np.full(6, 0.10))
    np.testing.assert_array_equal(far, np.ones(6))  # too long: reel in at full speed
    near = tracker.command(np.full(6, 0.1001), np.full(6, 0.10))
    assert np.all((near > 0) & (near < 1))
    assert tracker.reached(np.full(6, 0.1001), np.full(6, 0.10))


def _random_start_sim(face: int, trial: int, course_name: str = "flat") -> TensegritySim:
    rng = np.random.default_rng(100 * face + trial)
    data = load_course(course_name).model_dump()
    data["start"] = {
        "x": float(rng.uniform(-1, 1)),
        "y": float(rng.uniform(-1, 1)),
        "heading": float(rng.uniform(-np.pi, np.pi)),
    }
    sim = TensegritySim(Course.model_validate(data), seed=trial, face=face)
    sim.reset()
    for _ in range(20):  # a short disturbance, so that no two starts are alike
        sim.step(rng.uniform(-1, 1, 6))
    return sim


REQUIREMENT = {
    "roll_forward": lambda d: d[0] >= 0.10,
    "roll_backward": lambda d: d[0] <= -0.10,
    "cw": lambda d: d[2] <= -np.deg2rad(15),
    "ccw": lambda d: d[2] >= np.deg2rad(15),
}


@pytest.mark.parametrize("name", NAMES)
def test_each_primitive_works_from_every_resting_face(name):
    """From every face: at least 3 of 4 random starts meet the issue's bound."""
    for face in range(6):
        successes = sum(
            REQUIREMENT[name](execute(_random_start_sim(face, trial), name).delta)
            for trial in range(4)
        )
        assert successes >= 3, (name, face, successes)


def test_a_roll_uphill_on_the_incline_makes_net_progress():
    data = load_course("incline").model_dump()
    data["start"] = {"x": 2.0, "y": 0.0, "heading": 0.0}  # mid-ramp, heading up the slope
    course = Course.model_validate(data)
    progress = []
    for face in range(6):
        sim = TensegritySim(course, seed=face, face=face)
        sim.reset()
        progress.append(execute(sim, "roll_forward").delta[0])
    assert np.mean(progress) > 0.0


def test_execute_reports_what_it_did_and_ends_at_rest(flat_sim):
    result = execute(flat_sim, "ccw")
    assert result.name == "ccw" and result.face_before == FACES[0]
    assert result.commands.shape == (round(result.duration / 0.01), 6)
    assert np.abs(result.commands).max() <= 1.0
    np.testing.assert_allclose(
        flat_sim.true_rest_lengths(), flat_sim.params.initial_rest_lengths(), atol=0.003
    )
    before = flat_sim.true_end_caps()
    for _ in range(20):
        flat_sim.step(np.zeros(6))
    assert np.abs(flat_sim.true_end_caps() - before).max() < 0.01


def test_runner_refuses_unknown_names():
    with pytest.raises(ValueError, match="unknown primitive 'hop'"):
        PrimitiveRunner("hop")


def test_rolls_swap_on_reversed_faces():
    """A face reached by a half-turn runs the other roll's canonical gait."""
    sim = TensegritySim(load_course("flat"), seed=0)
    used = set()
    for face in range(6):
        sim.reset(face=face)
        runner = PrimitiveRunner("roll_forward")
        runner.start(sim.observation())
        used.add((symmetry_onto(FACES[0], runner.face).swaps_ends, runner.gait_used))
    assert used == {(False, "roll_forward"), (True, "roll_backward")}


def test_gait_library_round_trips_through_toml():
    library = load_gait_library()
    text = gait_library_to_toml(library)
    assert parse_gait_library(text, "<text>") == library


def test_bad_gait_files_are_refused(tmp_path: Path):
    path = tmp_path / "gaits.toml"
    path.write_text("[tracking]\nproportional = 1.0\n")
    with pytest.raises(UserError, match=r"gait file .*gaits.toml: field 'tracking.integral'"):
        load_gait_library(path)
    with pytest.raises(UserError, match="no such file"):
        load_gait_library(tmp_path / "none.toml")


def test_the_search_is_reproducible_from_its_seed():
    runs = [
        gait_library_to_toml(search_gaits(seed=3, generations=1, population=2, names=("ccw",)))
        for _ in range(2)
    ]
    assert runs[0] == runs[1]
    assert "objective_ccw" in runs[0] and "seed = 3" in runs[0]


def test_a_search_on_a_slope_scores_the_gaits_on_the_hill_and_records_it(tmp_path):
    library = load_gait_library()
    level = evaluate("roll_forward", library.gait("roll_forward"), dict(library.gaits), 0)
    hill = evaluate(
        "roll_forward", library.gait("roll_forward"), dict(library.gaits), 0, math.radians(7)
    )
    # The level-ground roll loses most of its progress up 7 degrees (rough_terrain README).
    assert hill > level + 0.05
    on_slope = search_gaits(
        seed=3, generations=1, population=2, names=("ccw",), slope=math.radians(7)
    )
    assert on_slope.search["slope"] == 7.0
    assert on_slope.search["command"].endswith("--slope 7")
    level_search = search_gaits(seed=3, generations=1, population=2, names=("ccw",))
    assert "slope" not in level_search.search
    assert on_slope.search["objective_ccw"] != level_search.search["objective_ccw"]
    bumpy = search_gaits(
        seed=3, generations=1, population=2, names=("ccw",), slope=math.radians(7), bumps=0.05
    )
    assert bumpy.search["bumps"] == 0.05 and bumpy.search["command"].endswith("--bumps 0.05")
    assert bumpy.search["objective_ccw"] != on_slope.search["objective_ccw"]
    assert np.ptp(hill_course(0.0, bumps=0.05).heightfield().heights) == pytest.approx(
        0.05, abs=1e-3
    )
    out = tmp_path / "gaits.toml"
    result = run_cli("primitives", "search", "--slope", "31", "--out", str(out))
    assert result.returncode != 0 and "less than or equal to 30" in result.stderr
    assert not out.exists()


def test_effects_take_any_dynamics():
    built = []

    def factory(course, seed, face):
        built.append((course.name, face))
        sim = TensegritySim(course, seed=seed, face=face)
        sim.reset()
        return sim

    table = measure_effects(
        factory=factory, faces=(0, 3), conditions=CONDITIONS[:1], names=("roll_forward",)
    )
    assert built == [("flat", 0), ("flat", 3)]
    (row,) = table
    assert row.trials == 2 and row.mean[0] > 0.1 and row.std[0] >= 0.0
    assert "roll_forward" in format_table(table)[1]


def test_the_stored_effects_table_covers_every_condition_and_primitive():
    table = load_effects_table()
    assert {(row.condition, row.primitive) for row in table} == {
        (condition.name, name) for condition in CONDITIONS for name in NAMES
    }


def test_primitives_show_and_video_on_the_cli(tmp_path: Path):
    shown = run_cli("primitives", "show")
    assert shown.returncode == 0 and "incline up" in shown.stdout
    video = tmp_path / "ccw.mp4"
    made = run_cli("primitives", "video", "ccw", "--repeat", "1", "--out", str(video))
    assert made.returncode == 0, made.stderr
    assert video.stat().st_size > 0 and "ccw: dx" in made.stdout
    bad = run_cli("primitives", "video", "hop")
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("error: unknown primitive 'hop'")


def test_heavier_heading_and_slide_weights_price_a_rolls_turn_and_a_turns_slide():
    library = load_gait_library("bumpy_hill")
    roll = library.gait("roll_forward")
    hill = math.radians(7)
    default = evaluate("roll_forward", roll, dict(library.gaits), 0, hill, 0.05)
    heavy = evaluate("roll_forward", roll, dict(library.gaits), 0, hill, 0.05, heading_weight=1.05)
    # The bumpy-hill roll turns the robot 2-13 degrees per roll up that hill (measured):
    # one more m/rad costs at least 1 degree's worth on average.
    assert heavy - default > math.radians(1.0)
    searched = search_gaits(
        seed=3, generations=1, population=2, names=("ccw",), slope=hill, heading_weight=0.3
    )
    assert searched.search["heading_weight"] == 0.3
    assert searched.search["command"].endswith("--slope 7 --heading-weight 0.3")
    turn = library.gait("ccw")
    slides = evaluate("ccw", turn, dict(library.gaits), 0, hill, 0.05)
    held = evaluate("ccw", turn, dict(library.gaits), 0, hill, 0.05, slide_weight=3.0)
    assert held - slides > 0.02  # the bumpy-hill ccw turn slides 4-11 cm there (measured)
    grounded = search_gaits(
        seed=3, generations=1, population=2, names=("ccw",), slope=hill, slide_weight=5
    )
    assert grounded.search["command"].endswith("--slope 7 --slide-weight 5")
    assert grounded.search["objective_ccw"] != searched.search["objective_ccw"]
    assert (
        "heading_weight"
        not in search_gaits(seed=3, generations=1, population=2, names=("ccw",)).search
    )
