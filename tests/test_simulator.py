"""The simulated robot: cables, motors, rest, drops, collisions, tipping, stability."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from tensegrity_mpc import geometry
from tensegrity_mpc.courses import load_course, parse_course
from tensegrity_mpc.robot import ACTUATED_CABLE_END_CAPS, RobotParameters
from tensegrity_mpc.sim import ObservationNoise, TensegritySim

SINK_LIMIT = 0.005  # m, the bound on how far end caps may sink into surfaces


def touching_end_caps(sim: TensegritySim) -> tuple[int, ...]:
    heights = sim.true_end_caps()[:, 2]
    return tuple(int(i) for i in np.where(heights < sim.params.end_cap_radius + 0.004)[0])


def run_and_track_sinking(sim: TensegritySim, physics_steps: int) -> float:
    deepest = 0.0
    for _ in range(physics_steps):
        mujoco.mj_step(sim.model, sim.data)
        deepest = max(deepest, sim.lowest_penetration())
        assert np.all(np.isfinite(sim.data.qpos)) and np.all(np.isfinite(sim.data.qvel))
    return deepest


def test_slack_cables_have_exactly_zero_force(flat_sim):
    # Let cable 0 out to its longest rest length at once: it hangs slack.
    flat_sim.data.act[0] = flat_sim.params.max_rest_length
    mujoco.mj_forward(flat_sim.model, flat_sim.data)
    lengths = flat_sim.cable_lengths()
    rest = flat_sim.true_rest_lengths()
    assert lengths[0] < rest[0]
    assert flat_sim.cable_tensions()[0] == 0.0
    assert flat_sim.data.actuator_force[0] == 0.0  # MuJoCo's own force, same state


def test_cables_only_pull_under_random_commands(flat_sim):
    rng = np.random.default_rng(1)
    params = flat_sim.params
    slack_seen = 0
    for step in range(1000):
        # Full-speed commands held for 0.5 s reach the extremes where cables go slack.
        if step % 50 == 0:
            command = rng.choice([-1.0, 1.0], 6)
        flat_sim.step(command)
        tensions = flat_sim.cable_tensions()
        lengths = flat_sim.cable_lengths()
        assert np.all(tensions >= 0.0)
        slack = lengths[:6] < flat_sim.true_rest_lengths()
        slack_seen += int(slack.sum())
        assert np.all(tensions[:6][slack] == 0.0)
        passive_slack = lengths[6:] < params.passive_rest_lengths()
        assert np.all(tensions[6:][passive_slack] == 0.0)
    assert slack_seen > 0, "the random commands should slacken some cable at some point"


def test_motor_reels_at_the_rated_speed_within_limits(flat_sim):
    params = flat_sim.params
    before = flat_sim.true_rest_lengths()
    flat_sim.step(np.ones(6))
    after = flat_sim.true_rest_lengths()
    # u > 0 reels in: one control period at full speed.
    np.testing.assert_allclose(before - after, params.max_cable_speed * params.control_period)
    assert 0.060 < params.max_cable_speed < 0.070  # about 6.5 cm/s (prior work)
    for _ in range(300):
        flat_sim.step(np.ones(6))
    np.testing.assert_allclose(flat_sim.true_rest_lengths(), params.min_rest_length)
    for _ in range(400):
        flat_sim.step(-np.ones(6))
    np.testing.assert_allclose(flat_sim.true_rest_lengths(), params.max_rest_length)
    # Commands beyond [-1, 1] saturate.
    flat_sim.step(np.full(6, 5.0))
    np.testing.assert_allclose(
        flat_sim.true_rest_lengths(),
        params.max_rest_length - params.max_cable_speed * params.control_period,
    )


def test_the_robot_holds_its_shape_at_rest():
    params = RobotParameters()
    design = params.design_end_caps()
    design_distances = np.linalg.norm(design[:, None] - design[None], axis=-1)
    sim = TensegritySim(load_course("flat"), seed=0)
    for face in range(len(sim.faces())):
        sim.reset(face=face)
        for _ in range(100):
            sim.step(np.zeros(6))
        caps = sim.true_end_caps()
        distances = np.linalg.norm(caps[:, None] - caps[None], axis=-1)
        for a, b in itertools.combinations(range(6), 2):
            relative = abs(distances[a, b] - design_distances[a, b]) / design_distances[a, b]
            assert relative < 0.02, (face, a, b, relative)
        # At rest, and on the face it was placed on.
        assert np.abs(sim.data.qvel).max() < 0.05
        assert touching_end_caps(sim) == sim.faces()[face]


def test_resting_pose_is_on_a_side_with_the_axis_near_horizontal(flat_sim):
    caps = flat_sim.true_end_caps()
    face = touching_end_caps(flat_sim)
    assert len(face) == 3 and {i % 2 for i in face} == {0, 1}, "caps from both ends touch"
    axis = geometry.robot_principal_axis(caps)
    assert abs(axis[2]) < np.sin(np.deg2rad(15))
    # Resting height about 20 cm, as the real robot (prior work).
    height = caps[:, 2].max() + flat_sim.params.end_cap_radius
    assert 0.17 < height < 0.23


def test_end_cap_order_left_ends_form_one_triangle(flat_sim):
    caps = flat_sim.true_end_caps()
    axes = geometry.rod_principal_axes(caps)
    robot_axis = geometry.robot_principal_axis(caps)
    assert np.all(axes @ robot_axis > 0.3), "all rods point the same way, left to right"
    left_triangle = {a for pair in ACTUATED_CABLE_END_CAPS[:3] for a in pair}
    right_triangle = {a for pair in ACTUATED_CABLE_END_CAPS[3:] for a in pair}
    assert left_triangle == {0, 2, 4} and right_triangle == {1, 3, 5}
    # The left ends lie on the left side of the robot, along its axis.
    projection = (caps - caps.mean(axis=0)) @ robot_axis
    assert projection[0::2].max() < projection[1::2].min()


def test_reset_places_the_robot_at_the_start_pose():
    course = load_course("flat_obstacles")
    sim = TensegritySim(course, seed=3)
    observation = sim.reset()
    pose = geometry.se2_pose(observation.end_caps)
    assert np.hypot(pose[0] - course.start.x, pose[1] - course.start.y) < 0.02
    assert abs(geometry.wrap_angle(pose[2] - course.start.heading)) < np.deg2rad(5)
    assert observation.time == 0.0


def test_seed_chooses_the_face_and_face_option_fixes_it():
    course = load_course("flat")
    chosen = set()
    for seed in range(12):
        sim = TensegritySim(course, seed=seed)
        sim.reset()
        chosen.add(sim.face)
    assert len(chosen) >= 3
    fixed = TensegritySim(course, seed=5, face=2)
    fixed.reset()
    assert fixed.face == 2
    with pytest.raises(ValueError, match="face"):
        fixed.reset(face=6)


def test_the_same_seed_gives_the_same_episode():
    course = load_course("flat")
    noise = ObservationNoise(end_cap_std=0.003, rest_length_std=0.001)
    commands = np.random.default_rng(7).uniform(-1, 1, (150, 6))
    runs = []
    for _ in range(2):
        sim = TensegritySim(course, seed=11, noise=noise)
        observations = [sim.reset()] + [sim.step(u) for u in commands]
        runs.append(np.stack([o.end_caps for o in observations]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_half_metre_drop_stays_finite_and_sinks_less_than_5_mm(flat_sim):
    flat_sim.data.qpos[2::7] += 0.5
    mujoco.mj_forward(flat_sim.model, flat_sim.data)
    deepest = run_and_track_sinking(flat_sim, 1000)
    assert deepest < SINK_LIMIT
    assert np.abs(flat_sim.data.qvel).max() < 0.5  # it comes back to rest


COLLISION_COURSE = """
name = "collisions"
time_limit = 10.0
bounds = [-1.0, 1.0, -1.0, 1.0]
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = -0.5
y = -0.5
radius = 0.1
[[boxes]]
name = "wall"
kind = "wall"
center = [0.45, 0.0, 0.25]
half_size = [0.05, 0.8, 0.25]
[[boxes]]
name = "ceiling"
kind = "ceiling"
center = [0.0, 0.0, 0.45]
half_size = [0.3, 0.8, 0.02]
"""


@pytest.mark.parametrize("direction", ["wall", "ceiling"])
def test_collisions_with_a_wall_and_a_ceiling_stay_stable(direction):
    sim = TensegritySim(parse_course(COLLISION_COURSE, "collisions"), seed=0, face=0)
    sim.reset()
    velocity = [2.0, 0.0, 0.0] if direction == "wall" else [0.0, 0.0, 3.0]
    for rod in range(3):
        sim.data.qvel[6 * rod : 6 * rod + 3] = velocity
    deepest = run_and_track_sinking(sim, 1500)
    assert deepest < SINK_LIMIT
    assert np.abs(sim.data.qvel).max() < 0.5
    geom = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, f"box_{direction}")
    # It really hit: the box's geom was in contact during the run is implied by the
    # robot having stopped short of where it was thrown.
    caps = sim.true_end_caps()
    if direction == "wall":
        assert caps[:, 0].max() < 0.4 + sim.params.end_cap_radius + 0.005
    else:
        assert caps[:, 2].max() < 0.43
    assert geom >= 0


def test_changing_cable_lengths_tips_the_robot_to_its_next_face(flat_sim):
    start_face = touching_end_caps(flat_sim)
    start = geometry.se2_pose(flat_sim.observation().end_caps)
    reel_in_cable_0 = np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(150):
        flat_sim.step(reel_in_cable_0)
    for _ in range(100):
        flat_sim.step(np.zeros(6))
    new_face = touching_end_caps(flat_sim)
    assert len(new_face) == 3 and new_face != start_face
    assert len(set(new_face) & set(start_face)) == 2, "it rolled over an edge"
    assert new_face in flat_sim.faces()
    moved = geometry.se2_pose(flat_sim.observation().end_caps)[:2] - start[:2]
    assert np.linalg.norm(moved) > 0.02


def test_twenty_seconds_of_random_commands_stay_stable(flat_sim):
    rng = np.random.default_rng(3)
    deepest = 0.0
    for _ in range(2000):
        observation = flat_sim.step(rng.uniform(-1, 1, 6))
        deepest = max(deepest, flat_sim.lowest_penetration())
        caps = observation.end_caps
        rod_lengths = np.linalg.norm(caps[1::2] - caps[0::2], axis=-1)
        np.testing.assert_allclose(rod_lengths, flat_sim.params.rod_length, atol=1e-6)
    assert np.all(np.isfinite(flat_sim.data.qpos))
    assert np.abs(flat_sim.data.qvel).max() < 10.0
    assert deepest < SINK_LIMIT
    assert flat_sim.cable_tensions().max() < flat_sim.params.max_cable_force


def test_observation_noise_has_the_configured_statistics():
    noise = ObservationNoise(end_cap_std=0.004, rest_length_std=0.002)
    sim = TensegritySim(load_course("flat"), seed=2, noise=noise, face=0)
    sim.reset()
    true_caps, true_rest = sim.true_end_caps(), sim.true_rest_lengths()
    cap_errors, rest_errors = [], []
    for _ in range(400):
        observation = sim.set_physics_state(sim.physics_state())
        cap_errors.append(observation.end_caps - true_caps)
        rest_errors.append(observation.rest_lengths - true_rest)
    cap_errors, rest_errors = np.array(cap_errors), np.array(rest_errors)
    # 7200 and 2400 samples: the standard error of the std is under 2 %.
    assert abs(cap_errors.std() - 0.004) < 0.0002
    assert abs(rest_errors.std() - 0.002) < 0.0001
    assert abs(cap_errors.mean()) < 0.0002 and abs(rest_errors.mean()) < 0.0001
    # Noise-free by default.
    clean = TensegritySim(load_course("flat"), seed=2, face=0)
    observation = clean.reset()
    np.testing.assert_array_equal(observation.end_caps, clean.true_end_caps())


def test_state_and_physics_state_round_trip(flat_sim):
    rng = np.random.default_rng(0)
    for _ in range(50):
        flat_sim.step(rng.uniform(-1, 1, 6))
    saved = flat_sim.physics_state()
    state = flat_sim.state()
    assert state.positions.shape == (3, 3) and state.orientations.shape == (3, 4)
    assert state.linear_velocities.shape == (3, 3) and state.angular_velocities.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(state.orientations, axis=1), 1.0)
    commands = rng.uniform(-1, 1, (30, 6))
    first = [flat_sim.step(u).end_caps for u in commands]
    flat_sim.set_physics_state(saved)
    second = [flat_sim.step(u).end_caps for u in commands]
    np.testing.assert_array_equal(np.array(first), np.array(second))


def test_step_refuses_bad_commands(flat_sim):
    with pytest.raises(ValueError, match="6 entries"):
        flat_sim.step(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        flat_sim.step(np.array([np.nan, 0, 0, 0, 0, 0]))


def test_the_robot_rests_on_the_incline_without_sliding():
    course = load_course("incline")
    data = course.model_dump()
    data["start"] = {"x": 2.5, "y": 0.0, "heading": 0.0}
    sim = TensegritySim(parse_course_from_dict(data), seed=0, face=1)
    first = geometry.robot_center_of_mass(sim.reset().end_caps)
    for _ in range(300):
        last = geometry.robot_center_of_mass(sim.step(np.zeros(6)).end_caps)
    assert np.linalg.norm(last - first) < 0.01
    # On the ramp, about (2.5 - 0.5) tan 5 degrees above the floor.
    assert first[2] > 0.1


def parse_course_from_dict(data: dict):
    from tensegrity_mpc.courses.schema import Course

    return Course.model_validate(data)


def test_observed_quantities_match_mujoco_at_the_current_state(flat_sim):
    rng = np.random.default_rng(4)
    for _ in range(80):
        flat_sim.step(rng.uniform(-1, 1, 6))
    end_caps, tensions, lengths = (
        flat_sim.true_end_caps(),
        flat_sim.cable_tensions(),
        flat_sim.cable_lengths(),
    )
    # Recompute MuJoCo's derived quantities at the current state and compare.
    mujoco.mj_forward(flat_sim.model, flat_sim.data)
    sites = flat_sim.data.site_xpos[flat_sim._site_ids]
    np.testing.assert_allclose(end_caps, sites, atol=1e-12)
    np.testing.assert_allclose(lengths, flat_sim.data.ten_length, atol=1e-12)
    np.testing.assert_allclose(tensions[:6], -flat_sim.data.actuator_force, atol=1e-9)


def test_a_drop_onto_the_ramp_stays_finite_and_sinks_less_than_5_mm():
    data = load_course("incline").model_dump()
    data["start"] = {"x": 2.0, "y": 0.3, "heading": 0.7}
    sim = TensegritySim(parse_course_from_dict(data), seed=0, face=3)
    sim.reset()
    sim.data.qpos[2::7] += 0.5
    mujoco.mj_forward(sim.model, sim.data)
    assert run_and_track_sinking(sim, 1500) < SINK_LIMIT
    assert np.abs(sim.data.qvel).max() < 0.5
    # It came to rest on the ramp, not through it.
    assert sim.true_end_caps()[:, 2].min() > 0.1
