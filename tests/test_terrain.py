"""Rough terrain: the ``[terrain]`` table, the heightfield in MuJoCo, and the
differentiable contact against it (against brute force and against MuJoCo's own)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from conftest import assert_option_refused, hybrid_settings_recorded, navigate_result, run_cli

from tensegrity_mpc import geometry
from tensegrity_mpc.cli.common import mppi_settings
from tensegrity_mpc.control.costmap import CostMap, climbs_hill
from tensegrity_mpc.control.hybrid import HybridController
from tensegrity_mpc.control.settings import FOOTPRINT_RADIUS
from tensegrity_mpc.courses import Course, load_course
from tensegrity_mpc.courses import hill_course as plane_hill
from tensegrity_mpc.courses.terrain import TerrainSpec, make_heightfield
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.model.terrain_contact import (
    TerrainTensors,
    capsule_terrain,
    point_terrain,
    sphere_terrain,
)
from tensegrity_mpc.primitives import execute, load_gait_library
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.contacts import sphere_terrain_contact

BOUNDS = (-0.5, 1.5, -0.6, 0.6)


@pytest.fixture(scope="module")
def rough():
    course = load_course("rough")
    field = course.heightfield()
    return course, field, TerrainTensors.from_heightfield(field, dtype=torch.float64)


def test_the_heightfield_has_the_asked_bumps_slope_and_seed():
    level = make_heightfield(TerrainSpec(seed=4, amplitude=0.06, feature_size=0.3), BOUNDS)
    assert level.heights.min() == pytest.approx(0.0) and level.heights.max() == pytest.approx(0.06)
    again = make_heightfield(TerrainSpec(seed=4, amplitude=0.06, feature_size=0.3), BOUNDS)
    assert np.array_equal(level.heights, again.heights), "the same seed, the same ground"
    other = make_heightfield(TerrainSpec(seed=5, amplitude=0.06, feature_size=0.3), BOUNDS)
    assert not np.array_equal(level.heights, other.heights)
    hill = make_heightfield(TerrainSpec(seed=4, amplitude=0.0, slope=10.0), BOUNDS)
    rise = hill.height_at(1.0, 0.0) - hill.height_at(0.0, 0.0)
    assert rise == pytest.approx(np.tan(np.radians(10.0)), rel=1e-6)
    # Bilinear between samples: exact at the samples, linear along an edge.
    x0, y0 = level.origin
    r = level.resolution
    assert level.height_at(x0 + 3 * r, y0 + 2 * r) == pytest.approx(level.heights[2, 3])
    middle = level.height_at(x0 + 3.5 * r, y0 + 2 * r)
    assert middle == pytest.approx(0.5 * (level.heights[2, 3] + level.heights[2, 4]))


def test_mujoco_sees_the_same_surface_and_the_robot_rests_on_it(rough):
    course, field, _ = rough
    sim = TensegritySim(course, seed=0)
    observation = sim.reset()
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(50):
        x, y = rng.uniform(1.0, 4.0), rng.uniform(-0.9, 0.9)  # away from the robot at 0, 0
        geom = np.zeros(1, np.int32)
        down = mujoco.mj_ray(
            sim.model,
            sim.data,
            np.array([x, y, 2.0]),
            np.array([0.0, 0.0, -1.0]),
            None,
            1,
            -1,
            geom,
        )
        errors.append(abs((2.0 - down) - float(field.height_at(x, y))))
    assert max(errors) < 1e-4, "MuJoCo's triangles and the bilinear surface agree"
    ground = course.ground_height(observation.end_caps[:, 0], observation.end_caps[:, 1])
    lowest = np.sort(observation.end_caps[:, 2] - ground)[:3]
    radius = sim.params.end_cap_radius
    assert np.all(np.abs(lowest - radius) < 0.005), "three end caps rest on the bumps"
    for _ in range(200):
        observation = sim.step(np.zeros(6))
    assert not sim.unstable


def test_a_terrain_course_renders_its_heights(tmp_path: Path):
    result = run_cli("courses", "show", "rough_hill", "--out", str(tmp_path / "hill.png"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "hill.png").read_bytes()[:4] == b"\x89PNG"
    assert "terrain: 5 cm bumps about 0.40 m wide, slope 7 degrees" in result.stdout


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("amplitude = -0.1", "amplitude"),
        ("amplitude = 0.05\nslope = 45.0", "slope"),
        ("amplitude = 0.05\nresolution = 0.0", "resolution"),
        ("amplitude = 0.05\nroughness = 2", "roughness"),
        ("amplitude = nan", "amplitude"),
        ("amplitude = 0.05\nresolution = 0.005", "height samples exceed"),
    ],
)
def test_bad_terrain_tables_are_refused_in_one_line(table: str, message: str, tmp_path: Path):
    course = tmp_path / "bad.toml"
    course.write_text(
        'name = "bad"\ntime_limit = 10.0\nbounds = [-5.0, 5.0, -5.0, 5.0]\n'
        "[start]\nx = 0.0\ny = 0.0\nheading = 0.0\n[goal]\nx = 1.0\ny = 0.0\nradius = 0.3\n"
        f"[terrain]\n{table}\n"
    )
    result = run_cli("courses", "show", str(course), "--out", str(tmp_path / "bad.png"))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.png").exists()


def test_point_distances_match_brute_force(rough):
    _, field, terrain = rough
    rng = np.random.default_rng(1)
    points = []
    for _ in range(20):
        x, y = rng.uniform(0.5, 3.5), rng.uniform(-0.7, 0.7)
        points.append([x, y, float(field.height_at(x, y)) + rng.uniform(0.0, 0.08)])
    points = np.array(points)
    distances = point_terrain(torch.tensor(points), terrain).distance.numpy()  # batched
    brute = np.array([field.dense_distance(p) for p in points])
    np.testing.assert_allclose(distances, brute, atol=5e-5)
    below = points.copy()
    below[:, 2] -= 0.1
    assert np.all(point_terrain(torch.tensor(below), terrain).distance.numpy() < 0), "signed"


def test_resting_spheres_match_mujocos_contacts(rough):
    """Penetration depth and normal of spheres pressed 1-8 mm into the terrain, against
    MuJoCo's own contact on the same hfield (tolerances: 0.1 mm and 1 degree)."""
    course, field, terrain = rough
    radius = 0.02
    rng = np.random.default_rng(2)
    for _ in range(10):
        x, y = rng.uniform(0.5, 3.5), rng.uniform(-0.7, 0.7)
        z = float(field.height_at(x, y)) + radius - rng.uniform(0.001, 0.008)
        found = sphere_terrain_contact(course, np.array([x, y, z]), radius)
        assert found is not None
        mujoco_distance, mujoco_normal = found
        ours = sphere_terrain(
            torch.tensor([x, y, z], dtype=torch.float64),
            torch.tensor(radius, dtype=torch.float64),
            terrain,
        )
        assert float(ours.distance) == pytest.approx(mujoco_distance, abs=1e-4)
        angle = np.degrees(np.arccos(np.clip(mujoco_normal @ ours.normal.numpy(), -1.0, 1.0)))
        assert angle < 1.0


def test_a_capsule_takes_its_lowest_axis_point(rough):
    _, field, terrain = rough
    rng = np.random.default_rng(3)
    for _ in range(10):
        x, y, turn = rng.uniform(0.5, 3.5), rng.uniform(-0.7, 0.7), rng.uniform(0, np.pi)
        a0 = np.array([x, y, float(field.height_at(x, y)) + rng.uniform(0.02, 0.06)])
        a1 = a0 + 0.33 * np.array([np.cos(turn), np.sin(turn), rng.uniform(-0.3, 0.3)])
        ours = capsule_terrain(
            torch.tensor(a0), torch.tensor(a1), torch.tensor(0.01, dtype=torch.float64), terrain
        )
        along = a0 + np.linspace(0.0, 1.0, 2001)[:, None] * (a1 - a0)
        dense = point_terrain(torch.tensor(along), terrain).distance.numpy().min() - 0.01
        assert float(ours.distance) == pytest.approx(dense, abs=2e-5)


def test_terrain_contact_gradients_pass_gradcheck():
    field = make_heightfield(TerrainSpec(seed=7, amplitude=0.05, feature_size=0.3), BOUNDS)
    terrain = TerrainTensors.from_heightfield(field, dtype=torch.float64)
    # Points and capsules away from cell edges (the surface is smooth inside a cell).
    r = field.resolution
    center = torch.tensor(
        [[0.31 * r + 0.3, 0.37 * r + 0.1, 0.06], [0.62 * r + 0.7, 0.41 * r - 0.2, 0.05]],
        dtype=torch.float64,
        requires_grad=True,
    )
    radius = torch.tensor([0.02, 0.015], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda c, rad: sphere_terrain(c, rad, terrain).distance, (center, radius)
    )
    # The gradient with respect to the heights themselves, on a small patch of samples.
    patch = torch.tensor(field.heights[:6, :6], dtype=torch.float64, requires_grad=True)
    origin = torch.tensor(field.origin, dtype=torch.float64)
    inside = torch.tensor(
        [
            [origin[0] + 2.3 * r, origin[1] + 1.6 * r, 0.05],
            [origin[0] + 3.7 * r, origin[1] + 3.2 * r, 0.04],
        ],
        dtype=torch.float64,
    )

    def by_heights(heights: torch.Tensor) -> torch.Tensor:
        return sphere_terrain(inside, radius.detach(), TerrainTensors(heights, origin, r)).distance

    assert torch.autograd.gradcheck(by_heights, (patch,))


def test_rough_random_draws_new_ground_for_training_at_every_seed():
    from tensegrity_mpc.courses.variants import TERRAIN_AMPLITUDE, TERRAIN_SEED_FLOOR, TERRAIN_SLOPE

    variants = [load_course("rough_random", variant_seed=seed) for seed in range(5)]
    assert all(course.training for course in variants), "training ground, unlike rough"
    seeds = {course.terrain.seed for course in variants}
    assert len(seeds) == 5 and min(seeds) >= TERRAIN_SEED_FLOOR
    for course in variants:
        assert TERRAIN_AMPLITUDE[0] <= course.terrain.amplitude <= TERRAIN_AMPLITUDE[1]
        assert TERRAIN_SLOPE[0] <= course.terrain.slope <= TERRAIN_SLOPE[1]
    assert load_course("rough_random", variant_seed=3) == variants[3]


def test_the_cost_map_charges_slopes_by_the_measured_loss_of_progress():
    from tensegrity_mpc.control.costmap import (
        CLIMB_LIMIT,
        CLIMB_WEIGHT_MAX,
        CostMap,
        terrain_step_weight,
    )

    assert terrain_step_weight(np.array([0.0]))[0] == 1.0
    assert terrain_step_weight(np.array([CLIMB_LIMIT / 2]))[0] == pytest.approx(2.0)
    assert terrain_step_weight(np.array([-CLIMB_LIMIT / 2]))[0] == pytest.approx(2.0)
    assert terrain_step_weight(np.array([30.0]))[0] == CLIMB_WEIGHT_MAX

    small = (-0.5, 2.5, -0.5, 0.5)
    level = CostMap.from_course(hill_course(0.0, small, 2.0), 0.02).value_at(0.0, 0.0)
    steep = CostMap.from_course(hill_course(CLIMB_LIMIT / 2, small, 2.0), 0.02).value_at(0.0, 0.0)
    assert level == pytest.approx(2.0, abs=0.02)
    assert steep == pytest.approx(2 * level, rel=0.02), "half the progress, twice the cost"
    hill_map = CostMap.from_course(load_course("rough_hill"), 0.02)
    assert np.isfinite(hill_map.value_at(0.0, 0.0)) and not hill_map.blocked.any()


def write_ramp_png(path: Path, rows: int = 21, columns: int = 41) -> np.ndarray:
    """A 16-bit greyscale ramp, black at the left edge to white at the right, with a
    bright top row (the image's +y edge); its pixels in [0, 1]."""
    import imageio.v3 as iio

    pixels = np.tile(np.linspace(0.0, 1.0, columns), (rows, 1))
    pixels[0] = 1.0
    iio.imwrite(path, np.round(pixels * 65535).astype(np.uint16))
    return pixels


PNG_COURSE = (
    'name = "from_png"\ntime_limit = 10.0\nbounds = [0.0, 4.0, -1.0, 1.0]\n'
    "[start]\nx = 0.5\ny = 0.0\nheading = 0.0\n[goal]\nx = 3.5\ny = 0.0\nradius = 0.3\n"
    "[terrain]\n{table}\n"
)


def test_a_png_terrain_loads_beside_its_course_and_keeps_its_ground(tmp_path: Path, monkeypatch):
    folder = tmp_path / "courses"
    folder.mkdir()
    write_ramp_png(folder / "ramp.png")
    course_file = folder / "png.toml"
    course_file.write_text(
        PNG_COURSE.format(table='image = "ramp.png"\nsize = [4.0, 2.0]\nheight_scale = 0.1')
    )
    monkeypatch.chdir(tmp_path)  # the image is found beside the course, not in the cwd
    course = load_course(course_file)
    assert Path(course.terrain.image).is_absolute() and course.terrain.image_sha256
    # Black at x = 0, white (0.1 m) at x = 4, linear between; the top row (y = 1) white.
    heights = course.ground_height(np.array([0.0, 1.0, 2.0, 4.0, 6.0]), np.zeros(5))
    assert heights == pytest.approx([0.0, 0.025, 0.05, 0.1, 0.1], abs=1e-4)
    assert course.ground_height(0.0, 1.0) == pytest.approx(0.1, abs=1e-4)
    # A course stored in a dataset or result.json comes back with the same ground.
    again = type(course).model_validate(course.model_dump(mode="json"))
    assert np.array_equal(again.heightfield().heights, course.heightfield().heights)
    sim = TensegritySim(course, seed=0)
    start = sim.reset()
    for _ in range(100):
        observation = sim.step(np.zeros(6))
    assert np.isfinite(observation.end_caps).all()
    # Resting on the ramp: the lowest end cap is on the image's ground, not at z = 0.
    lowest = start.end_caps[start.end_caps[:, 2].argmin()]
    assert lowest[2] > course.ground_height(lowest[0], lowest[1]) > 0.005
    result = run_cli("courses", "show", str(course_file), "--out", str(tmp_path / "png.png"))
    assert result.returncode == 0, result.stderr
    assert "image ramp.png (4 x 2 m, white 10 cm)" in result.stdout
    # The image edited afterwards: the stored course refuses to read another ground.
    write_ramp_png(folder / "ramp.png", rows=5)
    from tensegrity_mpc.courses.terrain import make_heightfield

    make_heightfield.cache_clear()
    with pytest.raises(Exception, match="changed since its course was loaded"):
        again.heightfield()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('image = "missing.png"\nsize = [4.0, 2.0]\nheight_scale = 0.1', "does not exist"),
        ('image = "colour.png"\nsize = [4.0, 2.0]\nheight_scale = 0.1', "not greyscale"),
        ('image = "text.png"\nsize = [4.0, 2.0]\nheight_scale = 0.1', "not a readable PNG"),
        ('image = "ramp.png"\nheight_scale = 0.1', "needs size"),
        ('image = "ramp.png"\nsize = [0.0, 2.0]\nheight_scale = 0.1', "size"),
        ("size = [4.0, 2.0]\namplitude = 0.05", "only go with an image"),
        ("slope = 3.0", "amplitude is required"),
    ],
)
def test_bad_png_terrain_is_refused_in_one_line(table: str, message: str, tmp_path: Path):
    import imageio.v3 as iio

    write_ramp_png(tmp_path / "ramp.png")
    iio.imwrite(tmp_path / "colour.png", np.zeros((4, 4, 3), dtype=np.uint8))
    (tmp_path / "text.png").write_text("not an image")
    course_file = tmp_path / "bad.toml"
    course_file.write_text(PNG_COURSE.format(table=table))
    result = run_cli("courses", "show", str(course_file), "--out", str(tmp_path / "bad.png"))
    assert result.returncode == 2, result.stdout
    assert "Traceback" not in result.stderr
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad.png").exists()


def hill_course(
    slope: float, bounds: tuple[float, ...] = (-0.5, 4.5, -1.0, 1.0), goal_x: float = 4.0
) -> Course:
    """A bump-free plane rising ``slope`` degrees along +x; the start at the origin."""
    return Course.model_validate(
        {
            "name": "hill",
            "time_limit": 60.0,
            "bounds": list(bounds),
            "start": {"x": 0.0, "y": 0.0, "heading": 0.0},
            "goal": {"x": goal_x, "y": 0.0, "radius": 0.3},
            "terrain": {"amplitude": 0.0, "slope": slope, "resolution": 0.05},
        }
    )


def test_switchbacks_slant_up_steep_hills_and_turn_before_the_bounds():
    from tensegrity_mpc.control.costmap import SWITCHBACK_ANGLE, SWITCHBACK_TOLERANCE, CostMap

    uphill = np.array([1.0, 0.0])
    steep = CostMap.from_course(hill_course(7.0), 0.05)
    heading = np.array([np.cos(0.4), np.sin(0.4)])  # rolling up and to the left
    direction, tolerance = steep.switchback_direction(np.array([1.0, 0.0]), uphill, heading)
    assert tolerance == pytest.approx(SWITCHBACK_TOLERANCE)
    assert np.degrees(np.arctan2(direction[1], direction[0])) == pytest.approx(
        np.degrees(SWITCHBACK_ANGLE)
    ), "the side nearer the rolling axis: the leg goes on"
    # Rolling backwards along the same axis is the same leg.
    backwards, _ = steep.switchback_direction(np.array([1.0, 0.0]), uphill, -heading)
    assert np.allclose(backwards, direction)
    # At the left bound the slant to the left has no room: the other side.
    turned, _ = steep.switchback_direction(np.array([1.0, 0.55]), uphill, heading)
    assert turned[1] < 0 and turned[0] > 0
    # Going down or across the hill: no slant.
    downhill = np.array([-1.0, 0.0])
    assert steep.switchback_direction(np.array([2.0, 0.0]), downhill, heading) == (downhill, None)
    # A hill the robot climbs head-on, and level ground: the descent itself.
    gentle = CostMap.from_course(hill_course(4.0), 0.05)
    assert gentle.switchback_direction(np.array([1.0, 0.0]), uphill, heading) == (uphill, None)
    level = CostMap.from_course(load_course("flat"), 0.05)
    assert level.ground_gradient is None
    assert level.switchback_direction(np.array([1.0, 0.0]), uphill, heading) == (uphill, None)


def test_the_switchbacks_option_reaches_the_hybrid_and_its_record(tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli(
        "navigate", "--course", "rough_hill", "--controller", "hybrid", "--switchbacks",
        "--time-limit", "1", "--no-video", "--out", str(out),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "result.json").read_text())
    assert summary["mppi_settings"]["switchbacks"] is True
    config = tmp_path / "bad.toml"
    config.write_text('courses = ["rough"]\ncontrollers = ["hybrid"]\nswitchbacks = "maybe"\n')
    refused = run_cli("experiment", "--config", str(config), "--out", str(tmp_path / "grid"))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "switchbacks" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("gaits", ["hill", "bumpy_hill"])
def test_the_hill_gaits_climb_a_seven_degree_hill_head_on(gaits: str):
    """The bundled hill gaits (``primitives search --slope 7``, ``--bumps 0.05`` for
    ``bumpy_hill``) roll up 7 degrees from a face the search never started from; measured
    over all six faces: at least 6.5 cm per roll (``benchmarks/climbable_slope.py
    --gaits``)."""
    hill = load_gait_library(gaits)
    assert hill.search["slope"] == 7.0
    assert hill.search.get("bumps", 0.0) == (0.05 if gaits == "bumpy_hill" else 0.0)
    sim = TensegritySim(plane_hill(math.radians(7.0)), seed=0, face=1)
    start = geometry.robot_center_of_mass(sim.reset().end_caps)[0]
    for _ in range(2):
        execute(sim, "roll_forward", hill)
    climbed = geometry.robot_center_of_mass(sim.observation().end_caps)[0] - start
    assert climbed > 0.10, f"two {gaits} rolls climbed {climbed:.3f} m"


def test_the_gaits_option_reaches_the_hybrids_primitives_and_mppis_proposals(tmp_path: Path):
    settings = mppi_settings(
        "tuned", samples=12, horizon=1.0, gaits="hill", primitive_proposals=True
    )
    course = load_course("rough_hill")
    sim = TensegritySim(course, seed=0)
    controller = build_controller("hybrid", course, sim, None, 0, settings)
    hybrid = controller.inner  # inside the stall recovery of the tuned preset
    assert hybrid.gaits.search["slope"] == 7.0
    assert hybrid.mppi.proposals.library.search["slope"] == 7.0
    with pytest.raises(UserError, match="astar-wavefront plays the bundled gaits only"):
        build_controller("astar-wavefront", course, sim, None, 0, settings)
    saved = navigate_result(
        tmp_path / "run", "--course", "rough_hill", "--controller", "hybrid", "--gaits", "hill",
        "--samples", "12", "--time-limit", "1",
    )  # fmt: skip
    assert saved["mppi_settings"]["gaits"] == "hill"
    refused = run_cli(
        "navigate", "--course", "rough_hill", "--controller", "hybrid", "--gaits",
        str(tmp_path / "none.toml"), "--out", str(tmp_path / "refused"),
    )  # fmt: skip
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "--gaits: gait file" in refused.stderr and "no such file" in refused.stderr
    assert not (tmp_path / "refused").exists()


def test_hill_rolling_hands_the_climb_to_the_roll_primitive_only_uphill():
    settings = dict(samples=12, horizon=1.0, gaits="hill")
    hill = plane_hill(math.radians(7.0))
    for rolling, expected in ((True, {"roll_forward", "roll_backward"}), (False, {"mppi"})):
        sim = TensegritySim(hill, seed=0, face=0)
        observation = sim.reset()
        controller = build_controller(
            "hybrid", hill, sim, None, 0, mppi_settings("tuned", hill_rolling=rolling, **settings)
        )
        controller.reset(observation)
        assert controller.next_commands(observation).mode in expected
    hybrid = controller.inner
    # The same test on level ground and down the hill: no terrain / not uphill.
    assert not hybrid.cost_map.leads_up_a_hill(np.zeros(2), np.array([-1.0, 0.0]), 3.0)
    assert hybrid.cost_map.leads_up_a_hill(np.zeros(2), np.array([1.0, 0.0]), 3.0)
    assert not hybrid.cost_map.leads_up_a_hill(np.zeros(2), np.array([1.0, 0.0]), 8.0)
    flat = load_course("flat")
    sim = TensegritySim(flat, seed=0)
    level = build_controller("hybrid", flat, sim, None, 0, mppi_settings("tuned", **settings))
    assert not level.inner.cost_map.leads_up_a_hill(np.zeros(2), np.array([1.0, 0.0]), 0.0)


def test_the_hill_roll_tolerance_lets_the_roll_primitive_climb_at_a_slant(tmp_path: Path):
    """Up a 7 degree hill with the rolling axis 35-45 degrees off the fall line (inside
    Algorithm 1's 45, outside the corridor's 25): MPPI decides by default, the roll
    primitive with ``hill_roll_tolerance`` 50; the option reaches ``result.json``, the
    report names it and a value beyond 90 is refused in one line."""
    from dataclasses import asdict

    from test_ceiling_turns import AlwaysMPPI

    from tensegrity_mpc.report.table import settings_label

    hill = plane_hill(math.radians(7.0))
    start = hill.start.model_copy(update={"heading": math.radians(40.0)})
    hill = hill.model_copy(update={"start": start})
    observation = TensegritySim(hill, seed=0, face=0).reset()
    cost_map = CostMap.from_course(hill, 0.02, 2.0)
    com = geometry.robot_center_of_mass(observation.end_caps)[:2]
    descent = cost_map.descent_direction(com, 0.3)
    heading = geometry.heading_vector(observation.end_caps)
    off = math.degrees(math.acos(min(1.0, abs(float(heading @ descent) / np.linalg.norm(descent)))))
    assert 25.0 < off < 45.0, off
    modes = {}
    for degrees in (None, 50.0):
        extra = {} if degrees is None else {"hill_roll_tolerance": math.radians(degrees)}
        hybrid = HybridController(AlwaysMPPI(), cost_map, hill, hill_rolling=True, **extra)
        hybrid.reset(observation)
        modes[degrees] = hybrid.next_commands(observation).mode
    assert modes[None] == "mppi" and modes[50.0] in ("roll_forward", "roll_backward"), modes
    # The same slanted roll beside the course's edge (the bound 0.2 m to the side the roll
    # leads to, the bounds as walls, no clearance penalty to turn the descent away): 0.2 m
    # along the roll the cost map is blocked, so MPPI decides instead; straight down the
    # descent a roll would still descend.
    along = heading if modes[50.0] == "roll_forward" else -heading
    xmin, xmax, ymin, ymax = hill.bounds
    bounds = (xmin, xmax, ymin, 0.2) if along[1] > 0 else (xmin, xmax, -0.2, ymax)
    narrow = hill.model_copy(update={"bounds": bounds})
    walled = CostMap.from_course(narrow, 0.02, bounds_as_walls=True)
    wide = math.radians(70.0)  # Algorithm 1's too: the edge turns the descent
    hybrid = HybridController(
        AlwaysMPPI(), walled, narrow, alpha=wide, hill_rolling=True, hill_roll_tolerance=wide
    )
    assert hybrid.aligned(heading, walled.descent_direction(com, 0.3), wide)
    assert not hybrid.roll_descends(com, along) and hybrid.roll_descends(com, descent)
    hybrid.reset(observation)
    assert hybrid.next_commands(observation).mode == "mppi"
    saved = navigate_result(
        tmp_path / "run", "--course", "rough_hill", "--controller", "hybrid", "--hill-rolling",
        "--hill-roll-tolerance", "70", "--samples", "12", "--time-limit", "1",
    )  # fmt: skip
    assert math.degrees(saved["mppi_settings"]["hill_roll_tolerance"]) == pytest.approx(70.0)
    label = settings_label({"controller": "hybrid", "mppi_settings": saved["mppi_settings"]})
    assert "hill rolling within 70 degrees" in label
    plain = asdict(mppi_settings("tuned", hill_rolling=True))
    assert "within" not in settings_label({"controller": "hybrid", "mppi_settings": plain})
    assert_option_refused(
        tmp_path / "bad", "--hill-roll-tolerance", "91",
        "--hill-roll-tolerance: Input should be less than or equal to 90",
    )  # fmt: skip


def test_the_hill_preset_is_tuned_plus_the_hill_settings(tmp_path: Path):
    from tensegrity_mpc.control.settings import PRESETS

    hill, tuned = PRESETS["hill"], PRESETS["tuned"]
    changed = {name for name in hill if hill[name] != tuned[name]}
    assert changed == {
        "gaits", "hill_rolling", "bounds_as_walls", "orientation_tolerance", "hill_roll_tolerance"
    }  # fmt: skip
    recorded = hybrid_settings_recorded(
        tmp_path / "run", "--preset", "hill", "--hill-roll-tolerance", "60", course="rough_hill"
    )
    assert recorded["preset"] == "hill" and recorded["gaits"] == "steep_hill"
    assert recorded["hill_rolling"] and recorded["bounds_as_walls"]
    assert math.degrees(recorded["orientation_tolerance"]) == pytest.approx(70.0)
    assert math.degrees(recorded["hill_roll_tolerance"]) == pytest.approx(60.0)  # given wins


def test_a_course_climbs_a_hill_only_where_its_goal_lies_uphill_of_its_start():
    assert climbs_hill(load_course("rough_hill"))  # 7 degrees up to the goal
    assert not climbs_hill(load_course("rough"))  # bumps, level on average
    assert not climbs_hill(load_course("incline"))  # a ramp is a box, not terrain
    assert climbs_hill(hill_course(5.0))
    assert not climbs_hill(hill_course(2.0))  # below HILL_ROLL_GRADE
    assert not climbs_hill(hill_course(-7.0))  # downhill all the way to the goal


def test_navigate_runs_the_hybrid_with_the_hill_preset_up_a_hill_unless_told(tmp_path: Path):
    def run(*options: str, controller: str = "hybrid") -> tuple[dict, str]:
        out = tmp_path / "-".join((controller, *options)).replace("-", "")
        result = run_cli(
            "navigate", "--controller", controller, "--samples", "16", "--time-limit", "0.5",
            "--no-video", "--out", str(out), *options,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        return json.loads((out / "result.json").read_text())["mppi_settings"], result.stderr

    settings, note = run("--course", "rough_hill", "--orientation-tolerance", "60")
    assert settings["preset"] == "hill" and settings["hill_rolling"] and "hill preset" in note
    assert math.degrees(settings["orientation_tolerance"]) == pytest.approx(60.0)  # given wins
    settings, note = run("--course", "rough_hill", "--preset", "tuned")
    assert settings["preset"] == "tuned" and not settings["hill_rolling"]
    assert "hill preset" not in note
    settings, note = run("--course", "flat")  # climbs_hill: rough's bumps are no hill either
    assert settings["preset"] == "tuned" and "hill preset" not in note
    settings, note = run("--course", "rough_hill", controller="mppi")
    assert settings["preset"] == "gentle" and "hill preset" not in note


def test_bounds_as_walls_turn_the_descent_back_from_the_edge_of_the_course(tmp_path: Path):
    """On rough_hill the slope-weighted wavefront leads out at the side (the bumps there
    are gentler than the hill's axis): 2 m up, 0.2 m inside the lower bound, its descent
    points further out. With the bounds as walls the cells within the footprint of them
    are blocked and the descent turns back inward; the option reaches ``result.json``."""
    course = load_course("rough_hill")
    edge = np.array([2.0, -0.8])
    plain = CostMap.from_course(course, 0.02, 2.0)
    walled = CostMap.from_course(course, 0.02, 2.0, bounds_as_walls=True)
    assert not plain.blocked.any()
    assert plain.descent_direction(edge, 0.3)[1] < -0.3  # out of the course
    assert walled.descent_direction(edge, 0.3)[1] > 0.1  # back into it
    xmin, xmax, ymin, ymax = course.bounds
    ys = walled.origin[1] + walled.resolution * np.arange(walled.shape[0])
    xs = walled.origin[0] + walled.resolution * np.arange(walled.shape[1])
    inner_x = (xs >= xmin + FOOTPRINT_RADIUS) & (xs <= xmax - FOOTPRINT_RADIUS)
    inner_y = (ys >= ymin + FOOTPRINT_RADIUS) & (ys <= ymax - FOOTPRINT_RADIUS)
    np.testing.assert_array_equal(~walled.blocked, inner_y[:, None] & inner_x[None, :])
    settings = mppi_settings("tuned", samples=12, horizon=1.0, bounds_as_walls=True)
    sim = TensegritySim(course, seed=0)
    hybrid = build_controller("hybrid", course, sim, None, 0, settings).inner
    assert hybrid.cost_map.blocked.any() and hybrid.mppi.cost_map is hybrid.cost_map
    saved = navigate_result(
        tmp_path / "run", "--course", "rough_hill", "--controller", "hybrid",
        "--bounds-as-walls", "--samples", "12", "--time-limit", "1",
    )  # fmt: skip
    assert saved["mppi_settings"]["bounds_as_walls"] is True


def test_the_report_names_the_hill_options_a_trial_ran_with():
    from dataclasses import asdict

    from tensegrity_mpc.report.table import settings_label

    plain = asdict(mppi_settings("tuned"))
    hill = {**plain, "hill_rolling": True, "bounds_as_walls": True, "gaits": "runs/g/best.toml"}
    label = settings_label({"controller": "hybrid", "mppi_settings": hill})
    assert "hill rolling" in label and "bounds as walls" in label and "best.toml gaits" in label
    plain_label = settings_label({"controller": "hybrid", "mppi_settings": plain})
    assert "hill" not in plain_label and "bounds" not in plain_label and "gaits" not in plain_label


def test_the_steep_hill_rolls_keep_their_heading_up_rough_hill():
    """The steep-hill gaits (``primitives search --slope 9 --bumps 0.05 --heading-weight
    0.3``): four roll_forwards up rough_hill from its start climb more than 20 cm and turn
    the robot less than 30 degrees; the bumpy-hill rolls, searched with the default
    heading weight, turn it more than 40 (measured from face 1: 22 against 56 degrees)."""
    course = load_course("rough_hill")
    turned = {}
    for gaits in ("steep_hill", "bumpy_hill"):
        library = load_gait_library(gaits)
        sim = TensegritySim(course, seed=0, face=1)
        start = sim.reset().end_caps
        total = 0.0
        for _ in range(4):
            before = sim.observation().end_caps
            execute(sim, "roll_forward", library)
            after = sim.observation().end_caps
            total += float(geometry.axis_turn(before, after))
        end = sim.observation().end_caps
        climbed = geometry.robot_center_of_mass(end)[0] - geometry.robot_center_of_mass(start)[0]
        turned[gaits] = abs(math.degrees(total))
        if gaits == "steep_hill":
            assert load_gait_library(gaits).search["heading_weight"] == 0.3
            assert climbed > 0.20, f"four steep-hill rolls climbed {climbed:.3f} m"
    assert turned["steep_hill"] < 30.0 < 40.0 < turned["bumpy_hill"], turned
