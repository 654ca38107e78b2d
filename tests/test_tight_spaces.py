"""The tight-spaces cost terms (body, heading), the correlated exploration noise, and the
validation of their options."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_cli

from tensegrity_mpc import geometry
from tensegrity_mpc.control.body import BodyClearance, heading_vectors, misalignment
from tensegrity_mpc.control.cost import NavigationCost
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.control.settings import MPPIOptions, MPPISettings
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.interfaces import Prediction
from tensegrity_mpc.robot import RobotParameters
from tensegrity_mpc.sim import TensegritySim

STEPS = 8


@pytest.fixture(scope="module")
def resting_end_caps() -> np.ndarray:
    """A resting robot's end caps ``[6, 3]`` (m), CoM moved to the origin in the plane and
    heading turned to +x."""
    sim = TensegritySim(load_course("flat"), seed=0, face=0)
    end_caps = sim.reset().end_caps.copy()
    end_caps[:, :2] -= geometry.robot_center_of_mass(end_caps)[:2]
    turn = geometry.rotation_about_z(-float(geometry.heading_angle(end_caps)))
    return end_caps @ turn.T


def placed(end_caps: np.ndarray, x: float, y: float, heading: float) -> np.ndarray:
    """``end_caps`` turned to ``heading`` (rad) and moved to (x, y)."""
    turned = end_caps @ geometry.rotation_about_z(heading).T
    return turned + np.array([x, y, 0.0])


def rollout(frames: list[np.ndarray]) -> torch.Tensor:
    """``[1, T, 6, 3]`` float32 from ``T`` frames of end caps."""
    return torch.as_tensor(np.stack(frames)[None], dtype=torch.float32)


def test_the_body_term_charges_pushing_into_a_wall_more_than_sliding_along_it(resting_end_caps):
    course = load_course("narrow_passage")
    radius = RobotParameters().end_cap_radius
    body = BodyClearance(course, radius)
    # In the first leg, along +x, the south wall's north face at y = -0.30: put the robot
    # so that its lowest-y end cap just touches it.
    start = placed(resting_end_caps, 0.6, 0.0, 0.0)
    start[:, 1] += -0.30 + radius - start[:, 1].min()
    sliding = [start + np.array([0.01 * k, 0.0, 0.0]) for k in range(STEPS)]
    pushing = [start + np.array([0.01 * k, -0.005 * k, 0.0]) for k in range(STEPS)]
    depth_sliding = body.penetration(rollout(sliding))
    depth_pushing = body.penetration(rollout(pushing))
    assert float(depth_sliding.max()) < 1e-4, "touching the wall costs nothing"
    # The push is 3.5 cm: each end cap less than that from the wall goes in by the rest.
    push = 0.005 * (STEPS - 1)
    expected = np.clip(push - (start[:, 1] - start[:, 1].min()), 0.0, None).sum()
    assert float(depth_pushing[0, -1]) == pytest.approx(expected, abs=2e-3)
    settings = MPPISettings(body_weight=20.0)
    cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
    slide_terms = cost.terms(Prediction(rollout(sliding), None))
    push_terms = cost.terms(Prediction(rollout(pushing), None))
    assert float(push_terms["body"][0]) > float(slide_terms["body"][0]) + 0.1
    total = cost(Prediction(torch.cat([rollout(sliding), rollout(pushing)]), None), None)
    assert float(total[1]) > float(total[0])
    # Off (the paper's cost): no body term at all.
    plain = NavigationCost(course, CostMap.from_settings(course, MPPISettings()), MPPISettings())
    assert "body" not in plain.terms(Prediction(rollout(pushing), None))


def test_box_signed_distances_are_exact_outside_inside_and_for_a_turned_box():
    from tensegrity_mpc.courses import parse_course

    text = (
        'name = "turned"\ntime_limit = 10.0\nbounds = [-2.0, 2.0, -2.0, 2.0]\n'
        "[start]\nx = -1.5\ny = 0.0\nheading = 0.0\n[goal]\nx = 1.5\ny = 0.0\nradius = 0.3\n"
        '[[boxes]]\nname = "w"\nkind = "wall"\ncenter = [0.0, 0.0, 0.2]\n'
        "half_size = [0.1, 0.5, 0.2]\neuler = [0.0, 0.0, 90.0]\n"
    )
    body = BodyClearance(parse_course(text, "turned"), 0.0175)
    points = torch.tensor(
        [
            [0.0, 0.3, 0.1],  # turned 90 degrees: 0.2 m beyond the face at y = 0.1
            [0.7, 0.0, 0.1],  # 0.2 m beyond the end at x = 0.5
            [0.0, 0.05, 0.1],  # inside, 0.05 m from the face at y = 0.1
            [0.6, 0.2, 0.5],  # beyond a corner: (0.1, 0.1, 0.1)
        ],
        dtype=torch.float64,
    )
    distances = body.signed_distances(points)[:, 0]
    expected = [0.2, 0.2, -0.05, math.sqrt(0.03)]
    assert distances.tolist() == pytest.approx(expected, abs=1e-9)


def test_torch_headings_match_the_geometry_module(resting_end_caps):
    frames = [placed(resting_end_caps, 0.1 * k, 0.0, 0.4 * k) for k in range(STEPS)]
    ours = heading_vectors(torch.as_tensor(np.stack(frames), dtype=torch.float64)).numpy()
    assert ours == pytest.approx(geometry.heading_vector(np.stack(frames)), abs=1e-9)


def test_the_heading_term_ranks_facing_the_passage_below_facing_the_wall(resting_end_caps):
    course = load_course("narrow_passage")
    settings = MPPISettings(heading_weight=0.5)
    cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
    # In the 0.40 m passage (x in [1.8, 2.2]), which runs along +y to the goal.
    along = rollout([placed(resting_end_caps, 2.0, 1.0, math.pi / 2)] * STEPS)
    across = rollout([placed(resting_end_caps, 2.0, 1.0, 0.0)] * STEPS)
    both = Prediction(torch.cat([along, across]), None)
    terms = cost.terms(both)
    assert float(terms["heading"][0]) < 0.01
    assert float(terms["heading"][1]) == pytest.approx(0.5, abs=0.01)
    assert float(terms["running"][0]) == pytest.approx(float(terms["running"][1]), abs=1e-6)
    total = cost(both, None)
    assert float(total[0]) < float(total[1])
    # Rolling backwards is rolling along the passage too: the heading is a line, not a ray.
    backwards = rollout([placed(resting_end_caps, 2.0, 1.0, -math.pi / 2)] * STEPS)
    assert float(cost.terms(Prediction(backwards, None))["heading"][0]) < 0.01


@pytest.mark.parametrize("degrees", [0.0, 24.0, 60.0, 90.0, 156.0, -24.0])
def test_the_angle_measure_is_the_angle_to_the_nearer_rolling_direction(resting_end_caps, degrees):
    """``heading_measure = "angle"``: the angle itself over 90 degrees (24 degrees cost
    0.27, where ``1 - |cos|`` gives 0.09); the robot rolls either way, so 156 degrees off
    is 24 degrees off."""
    end_caps = torch.as_tensor(placed(resting_end_caps, 0.0, 0.0, 0.0), dtype=torch.float64)
    heading = heading_vectors(end_caps)
    turn = math.radians(degrees)
    descent = torch.stack(
        [
            heading[0] * math.cos(turn) - heading[1] * math.sin(turn),
            heading[0] * math.sin(turn) + heading[1] * math.cos(turn),
        ]
    )
    nearer = min(abs(degrees) % 180.0, 180.0 - abs(degrees) % 180.0)
    angle = float(misalignment(end_caps, descent, "angle"))
    cosine = float(misalignment(end_caps, descent))
    assert angle == pytest.approx(nearer / 90.0, abs=1e-6)
    assert cosine == pytest.approx(1.0 - math.cos(math.radians(nearer)), abs=1e-6)
    if 0.0 < nearer < 90.0:
        assert angle > cosine, "the angle charges small errors more than 1 - |cos|"
    # Where the descent is undefined (a zero vector) neither measure charges anything.
    assert float(misalignment(end_caps, torch.zeros(2, dtype=torch.float64), "angle")) == 0.0


def test_the_heading_measure_reaches_the_cost(resting_end_caps):
    """A robot 30 degrees off the passage's axis costs ``weight x 30 / 90`` with the angle
    and ``weight x (1 - cos 30)`` with the cosine; the position terms are the same."""
    course = load_course("narrow_passage")
    frames = rollout([placed(resting_end_caps, 2.0, 1.0, math.pi / 2 + math.radians(30))] * STEPS)
    terms = {}
    for measure in ("cosine", "angle"):
        settings = MPPISettings(heading_weight=0.5, heading_measure=measure)
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        terms[measure] = cost.terms(Prediction(frames, None))
    assert float(terms["angle"]["heading"][0]) == pytest.approx(0.5 / 3.0, abs=0.01)
    assert float(terms["cosine"]["heading"][0]) == pytest.approx(
        0.5 * (1.0 - math.cos(math.radians(30))), abs=0.01
    )
    assert float(terms["angle"]["running"][0]) == float(terms["cosine"]["running"][0])


def test_the_terminal_heading_term_reads_the_last_step_only(resting_end_caps):
    """``heading_terminal_weight``: a plan that ends facing the passage costs nothing by it,
    however it began; one that turns away at its end costs the whole weight."""
    course = load_course("narrow_passage")
    settings = MPPISettings(heading_terminal_weight=0.5, heading_measure="angle")
    cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
    across = placed(resting_end_caps, 2.0, 1.0, 0.0)
    along = placed(resting_end_caps, 2.0, 1.0, math.pi / 2)
    turned_in = rollout([across] * (STEPS - 1) + [along])
    turned_away = rollout([along] * (STEPS - 1) + [across])
    terms = cost.terms(Prediction(torch.cat([turned_in, turned_away]), None))
    assert "heading" not in terms, "the mean over steps stays off at heading_weight 0"
    assert float(terms["heading_terminal"][0]) < 0.01
    assert float(terms["heading_terminal"][1]) == pytest.approx(0.5, abs=0.01)


# 45 degrees off the descent: 0.5 by the angle measure, 1 - cos 45 by the cosine.
COSINE_45 = 1.0 - math.cos(math.radians(45))


@pytest.mark.parametrize(
    ("course_name", "option", "positions", "measures"),
    [
        # low_clearance: its ceiling's footprint spans x = 1.0-1.5 m; off under it and
        # within the footprint radius (0.16 m) of it.
        (
            "low_clearance",
            {"heading_off_under_ceilings": True},
            [(0.3, 0.0), (1.25, 0.0), (0.9, 0.0)],
            [0.5, 0.0, 0.0],
        ),
        (
            "low_clearance",
            {"heading_cosine_under_ceilings": True},
            [(0.3, 0.0), (1.25, 0.0), (0.9, 0.0)],
            [0.5, COSINE_45, COSINE_45],
        ),
        # incline: a 5 degree ramp from x = 0.5 to 4.5 m, a level platform beyond; off on
        # the ramp only, not within the footprint radius of its top edge; measured by the
        # cosine on the whole ramp.
        (
            "incline",
            {"heading_on_slopes": "off"},
            [(0.2, 0.0), (2.5, 0.0), (4.4, 0.0)],
            [0.5, 0.0, 0.5],
        ),
        (
            "incline",
            {"heading_on_slopes": "cosine"},
            [(0.2, 0.0), (2.5, 0.0), (4.4, 0.0)],
            [0.5, COSINE_45, COSINE_45],
        ),
    ],
)
def test_the_heading_terms_change_only_where_asked(
    resting_end_caps, course_name, option, positions, measures
):
    """``heading_off_under_ceilings``, ``heading_cosine_under_ceilings`` and
    ``heading_on_slopes``: a robot 45 degrees off
    the descent pays both heading terms by the angle measure everywhere without the
    option, and with it elsewhere than the masked places; the running term does not
    change."""
    course = load_course(course_name)
    frames = torch.cat(
        [rollout([placed(resting_end_caps, x, y, math.radians(45))] * STEPS) for x, y in positions]
    )
    terms = {}
    for on in (False, True):
        settings = MPPISettings(
            heading_weight=1.0,
            heading_terminal_weight=0.5,
            heading_measure="angle",
            **(option if on else {}),
        )
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        terms[on] = cost.terms(Prediction(frames, None))
    for name, weight in (("heading", 1.0), ("heading_terminal", 0.5)):
        assert terms[False][name].tolist() == pytest.approx([weight / 2] * 3, abs=0.02)
        expected = [weight * measure for measure in measures]
        assert terms[True][name].tolist() == pytest.approx(expected, abs=0.02)
    assert torch.equal(terms[True]["running"], terms[False]["running"])


def test_the_sloping_mask_covers_ramps_and_steep_terrain_only():
    """``CostMap.sloping_mask``: the incline's ramp and not its level platform; none of
    flat_obstacles (walls only); on rough_hill (a 6-8 degree hill) nearly all of it."""
    from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE, surface_tilt

    incline = load_course("incline")
    cost_map = CostMap.from_settings(incline, MPPISettings())
    mask = cost_map.sloping_mask(incline, HILL_ROLL_GRADE)
    assert mask[cost_map.cell_of(2.5, 0.0)] and mask[cost_map.cell_of(1.0, 1.5)]
    assert not mask[cost_map.cell_of(0.2, 0.0)] and not mask[cost_map.cell_of(5.0, 0.0)]
    ramp = next(box for box in incline.boxes if box.name == "ramp")
    assert math.degrees(surface_tilt(ramp)) == pytest.approx(5.0)
    assert not cost_map.sloping_mask(incline, 6.0).any(), "a 5 degree ramp is not above 6"
    # With a margin the mask stops that far from the ramp's ends (x = 0.5 and 4.5 m).
    inner = cost_map.sloping_mask(incline, HILL_ROLL_GRADE, margin=0.16)
    assert inner[cost_map.cell_of(2.5, 0.0)] and inner[cost_map.cell_of(4.3, 0.0)]
    assert mask[cost_map.cell_of(4.44, 0.0)] and not inner[cost_map.cell_of(4.44, 0.0)]
    assert mask[cost_map.cell_of(0.6, 0.0)] and not inner[cost_map.cell_of(0.6, 0.0)]
    flat = load_course("flat_obstacles")
    assert not CostMap.from_settings(flat, MPPISettings()).sloping_mask(flat, 3.0).any()
    hill = load_course("rough_hill")
    hill_map = CostMap.from_settings(hill, MPPISettings())
    steep = hill_map.sloping_mask(hill, 3.0)
    assert steep.mean() > 0.9
    eroded = hill_map.sloping_mask(hill, 3.0, margin=0.16)
    assert (eroded <= steep).all() and eroded.sum() < steep.sum(), "the margin only removes"


def test_the_climbing_mask_covers_slopes_the_descent_leads_up_only():
    """``CostMap.climbing_mask``: the 3D course's ramp up (its descent leads up it) and not
    its ramp down; the incline's ramp where the descent runs up it, not at its top corners,
    where the descent swings across the slope towards the goal; on rough_hill, some of
    the hill, not all; the ground's gradient points uphill, of the ramp's 5 degrees."""
    from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE

    course = load_course("obstacle_course_3d")
    cost_map = CostMap.from_settings(course, MPPISettings(clearance_penalty=2.0))
    climbing = cost_map.climbing_mask(course, HILL_ROLL_GRADE)
    sloping = cost_map.sloping_mask(course, HILL_ROLL_GRADE)
    assert (climbing <= sloping).all()
    for x, y in ((2.0, 0.0), (2.5, 1.0)):  # on the ramp up
        assert climbing[cost_map.cell_of(x, y)]
    for x, y in ((4.3, 0.3), (4.8, 0.0), (5.3, 0.5)):  # on the ramp down
        assert sloping[cost_map.cell_of(x, y)] and not climbing[cost_map.cell_of(x, y)]
    gradient = cost_map.ground_slope_field(course)
    tan5 = math.tan(math.radians(5.0))
    assert gradient[cost_map.cell_of(2.5, 0.0)] == pytest.approx([tan5, 0.0], abs=1e-9)
    assert gradient[cost_map.cell_of(4.8, 0.0)] == pytest.approx([-tan5, 0.0], abs=1e-9)
    assert gradient[cost_map.cell_of(3.6, 0.0)] == pytest.approx([0.0, 0.0])  # the platform
    incline = load_course("incline")
    incline_map = CostMap.from_settings(incline, MPPISettings(clearance_penalty=2.0))
    up = incline_map.climbing_mask(incline, HILL_ROLL_GRADE)
    assert up[incline_map.cell_of(2.5, 0.0)] and up[incline_map.cell_of(4.4, 0.3)]
    assert not up[incline_map.cell_of(4.4, 1.3)] and not up[incline_map.cell_of(5.0, 0.0)]
    hill = load_course("rough_hill")
    hill_map = CostMap.from_settings(hill, MPPISettings())
    hill_up = hill_map.climbing_mask(hill, HILL_ROLL_GRADE)
    assert 0.2 < hill_up.mean() < hill_map.sloping_mask(hill, HILL_ROLL_GRADE).mean()


def test_the_cosine_up_slopes_is_the_cosine_uphill_and_the_same_measure_downhill(
    resting_end_caps,
):
    """``heading_on_slopes = "cosine-uphill"`` on the 3D course: on its ramp up both heading
    terms are those of ``"cosine"`` (the misalignment 1 - |cos|), on its ramp down those of
    ``"same"`` (the angle measure), and the two measures differ there."""
    course = load_course("obstacle_course_3d")
    frames = torch.cat(
        [
            rollout([placed(resting_end_caps, x, y, math.radians(60))] * STEPS)
            for x, y in ((2.5, 0.0), (4.8, 0.0))
        ]
    )
    terms = {}
    for on_slopes in ("same", "cosine", "cosine-uphill"):
        settings = MPPISettings(
            heading_weight=1.0,
            heading_terminal_weight=0.5,
            heading_measure="angle",
            heading_on_slopes=on_slopes,
        )
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        terms[on_slopes] = cost.terms(Prediction(frames, None))
    for name in ("heading", "heading_terminal"):
        uphill, same, cosine = (terms[key][name] for key in ("cosine-uphill", "same", "cosine"))
        assert float(uphill[0]) == float(cosine[0]) and float(uphill[1]) == float(same[1])
        assert float(same[0]) > float(cosine[0]) + 0.05 and float(same[1]) > float(cosine[1]) + 0.05


def test_the_level_ground_past_a_climb_is_past_its_top_only():
    """``CostMap.beyond_climbs_mask``: on the incline the platform's first 0.3 m past the
    ramp's lip (x 4.5 to 4.8), not the ground before the ramp's foot, nor the ramp, nor
    the platform further on; on the 3D course the platform after the ramp up, not the
    ground after the ramp down (where the climbing mask has a few cells by the final
    wall); none on a course without slopes, or at distance 0."""
    from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE

    incline = load_course("incline")
    cost_map = CostMap.from_settings(incline, MPPISettings(clearance_penalty=2.0))
    beyond = cost_map.beyond_climbs_mask(incline, HILL_ROLL_GRADE, 0.3)
    for x, y in ((4.55, 0.0), (4.7, 0.4), (4.78, -0.3)):
        assert beyond[cost_map.cell_of(x, y)], (x, y)
    for x, y in ((0.4, 0.0), (0.0, 0.0), (2.5, 0.0), (4.45, 0.0), (4.9, 0.0), (5.5, 0.0)):
        assert not beyond[cost_map.cell_of(x, y)], (x, y)
    assert not (beyond & cost_map.sloping_mask(incline, HILL_ROLL_GRADE)).any()
    assert not cost_map.beyond_climbs_mask(incline, HILL_ROLL_GRADE, 0.0).any()
    course = load_course("obstacle_course_3d")
    course_map = CostMap.from_settings(course, MPPISettings(clearance_penalty=2.0))
    past = course_map.beyond_climbs_mask(course, HILL_ROLL_GRADE, 0.3)
    assert past[course_map.cell_of(3.2, 0.0)] and not past[course_map.cell_of(3.6, 0.0)]
    assert not past[course_map.cell_of(5.8, 1.0)] and not past[course_map.cell_of(1.0, 0.0)]
    # Below the ramp down's foot by the final wall the descent leads back up the ramp (a
    # climb to the climbing mask), but that ground is on the ramp's downhill side.
    for x, y in ((5.62, -0.16), (5.66, -0.7), (5.7, -0.04)):
        assert not past[course_map.cell_of(x, y)], (x, y)
    assert not (past & (course_map._cell_centres()[:, 0] > 5.0).reshape(past.shape)).any()
    flat = load_course("flat_obstacles")
    flat_map = CostMap.from_settings(flat, MPPISettings(clearance_penalty=2.0))
    assert not flat_map.beyond_climbs_mask(flat, HILL_ROLL_GRADE, 0.3).any()


def test_the_cosine_past_climbs_keeps_the_cosine_over_the_lip(resting_end_caps):
    """``heading_cosine_past_climbs``: a robot 60 degrees off just past the incline's lip
    pays the cosine's heading terms (those it pays just below the lip, where the heading
    and the descent are the same), not the angle measure's; further on the platform the
    angle measure's as before; with 0 the lip is where the measure changes."""
    course = load_course("incline")
    heading = math.radians(60)
    frames = torch.cat(
        [rollout([placed(resting_end_caps, x, 0.0, heading)] * STEPS) for x in (4.4, 4.6, 5.2)]
    )
    gentle = {
        "heading_weight": 1.0,
        "heading_terminal_weight": 0.5,
        "heading_measure": "angle",
        "heading_on_slopes": "cosine-uphill",
    }
    terms = {}
    for past in (0.0, 0.3):
        settings = MPPISettings(**gentle, heading_cosine_past_climbs=past)
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        terms[past] = cost.terms(Prediction(frames, None))
    for name in ("heading", "heading_terminal"):
        below, over, further = terms[0.3][name].tolist()
        assert over == pytest.approx(below, abs=0.01), name  # the cosine on both sides
        assert terms[0.0][name][1] > over + 0.05, name  # without: the angle measure
        assert further == float(terms[0.0][name][2]) > over + 0.05, name


@pytest.mark.parametrize("course_name", ["flat_obstacles", "narrow_passage"])
def test_the_gentle_options_change_nothing_without_slopes_or_ceilings(
    resting_end_caps, course_name
):
    """With no slope and no ceiling the cosine up slopes, past their tops and under
    ceilings leave the cost-to-go's cost exactly as it is (the same terms, bit for bit)."""
    course = load_course(course_name)
    frames = torch.cat(
        [
            rollout([placed(resting_end_caps, 0.4, 0.0, math.radians(heading))] * STEPS)
            for heading in (10, 60)
        ]
    )
    cost_to_go = {"heading_weight": 1.0, "heading_terminal_weight": 0.5, "heading_measure": "angle"}
    terms = []
    for extra in (
        {},
        {
            "heading_on_slopes": "cosine-uphill",
            "heading_cosine_under_ceilings": True,
            "heading_cosine_past_climbs": 0.3,
        },
    ):
        settings = MPPISettings(**cost_to_go, **extra)
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        assert cost.heading_cosine is None and cost.heading_off is None
        terms.append(cost.terms(Prediction(frames, None)))
    assert terms[0].keys() == terms[1].keys()
    assert all(torch.equal(terms[0][name], terms[1][name]) for name in terms[0])


def test_the_cosine_past_climbs_changes_nothing_without_a_climb():
    """Under the low clearance (a ceiling, no slope) the gentle preset's cosine past climbs
    leaves the masks as they are without it: the same cost as the gentle cost-to-go."""
    course = load_course("low_clearance")
    masks = []
    for past in (0.0, 0.3):
        settings = MPPIOptions(preset="gentle", heading_cosine_past_climbs=past).settings()
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        masks.append(cost.heading_cosine)
    assert masks[0] is not None and torch.equal(masks[0], masks[1])


def test_the_descent_field_runs_along_the_passage_and_around_the_corner():
    course = load_course("narrow_passage")
    cost_map = CostMap.from_settings(course, MPPISettings(clearance_penalty=2.0))
    field = cost_map.descent_field()
    assert field[cost_map.cell_of(0.5, 0.0)] == pytest.approx([1.0, 0.0], abs=0.05)
    for y in (0.8, 1.2, 1.6):
        assert field[cost_map.cell_of(2.0, y)] == pytest.approx([0.0, 1.0], abs=0.05)
    inside_wall = field[cost_map.cell_of(1.75, 1.0)]  # a blocked cell: its neighbour's
    assert np.linalg.norm(inside_wall) == pytest.approx(1.0, abs=1e-6)


def test_correlated_noise_has_the_asked_correlation_and_unit_variance():
    knots, samples = 4, 40000
    mppi = MPPI(
        dynamics=lambda state, controls: controls,
        cost=lambda states, controls: states.sum(dim=(1, 2)),
        nu=2,
        horizon=knots,
        num_samples=samples,
        temperature=1.0,
        noise_sigma=1.0,
        u_min=-100.0,
        u_max=100.0,
        noise_correlation=0.6,
    )
    mppi.command(None)
    noise = mppi.last.states[1:, :, 0]  # nominal 0: the controls are the noise
    lag_one = torch.corrcoef(torch.stack([noise[:, 0], noise[:, 1]]))[0, 1]
    lag_two = torch.corrcoef(torch.stack([noise[:, 1], noise[:, 3]]))[0, 1]
    assert float(lag_one) == pytest.approx(0.6, abs=0.02)
    assert float(lag_two) == pytest.approx(0.36, abs=0.02)
    assert noise.std(dim=0).tolist() == pytest.approx([1.0] * knots, abs=0.02)
    with pytest.raises(ValueError, match="noise_correlation"):
        MPPI(
            dynamics=lambda state, controls: controls,
            cost=lambda states, controls: states.sum(dim=(1, 2)),
            nu=2,
            horizon=knots,
            num_samples=4,
            temperature=1.0,
            noise_sigma=1.0,
            u_min=-1.0,
            u_max=1.0,
            noise_correlation=1.0,
        )


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (("--body-weight", "-1"), "--body-weight: Input should be greater than or equal to 0"),
        (("--heading-weight", "nan"), "--heading-weight:"),
        (("--footprint-radius", "2"), "--footprint-radius: Input should be less than or equal"),
        (("--noise-correlation", "1"), "--noise-correlation: Input should be less than 1"),
        (("--solve-iterations", "0"), "--solve-iterations: Input should be greater than or equal"),
        (("--solve-iterations", "17"), "--solve-iterations: Input should be less than or equal"),
        (("--noise-anneal", "0"), "--noise-anneal: Input should be greater than 0"),
        (("--temperature", "0"), "--temperature: Input should be greater than 0"),
        (("--orientation-tolerance", "0"), "--orientation-tolerance: Input should be greater"),
        (("--orientation-tolerance", "120"), "--orientation-tolerance: Input should be less"),
        (("--noise-anneal", "1.5"), "--noise-anneal: Input should be less than or equal to 1"),
        (
            ("--preset", "fancy"),
            "--preset: Input should be 'paper', 'tuned', 'turning', 'gentle' or 'hill'",
        ),
        (("--heading-measure", "sine"), "--heading-measure: Input should be 'cosine' or 'angle'"),
        (("--heading-terminal-weight", "-1"), "--heading-terminal-weight: Input should be greater"),
        (
            ("--heading-on-slopes", "steep"),
            "--heading-on-slopes: Input should be 'same', 'cosine', 'cosine-uphill' or 'off'",
        ),
        (
            ("--heading-cosine-past-climbs", "-0.1"),
            "--heading-cosine-past-climbs: Input should be greater than or equal to 0",
        ),
        (
            ("--heading-cosine-past-climbs", "11"),
            "--heading-cosine-past-climbs: Input should be less than or equal to 10",
        ),
    ],
)
def test_each_new_option_is_refused_in_one_line(arguments, message, tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli(
        "navigate", "--course", "flat", "--controller", "mppi", "--out", str(out), *arguments
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not out.exists(), "nothing written"


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('preset = "fancy"', "preset"),
        ("body_weight = -2.0", "body_weight"),
        ("noise_correlation = 1.5", "noise_correlation"),
        ("solve_iterations = 0", "solve_iterations"),
        ("noise_anneal = -0.5", "noise_anneal"),
    ],
)
def test_bad_presets_and_weights_in_an_experiment_file_are_refused(line, message, tmp_path):
    config = tmp_path / "experiment.toml"
    config.write_text(f'courses = ["flat"]\ncontrollers = ["mppi"]\ntrials = 1\n{line}\n')
    result = run_cli("experiment", "--config", str(config), "--out", str(tmp_path / "run"))
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def test_navigate_records_the_preset_and_every_option(tmp_path: Path):
    import json

    result = run_cli(
        "navigate",
        "--course",
        "narrow_passage",
        "--controller",
        "mppi",
        "--out",
        str(tmp_path / "run"),
        "--time-limit",
        "0.5",
        "--samples",
        "16",
        "--heading-weight",
        "0.5",
        "--body-weight",
        "20",
        "--heading-measure",
        "angle",
        "--heading-terminal-weight",
        "0.25",
        "--heading-off-under-ceilings",
        "--heading-cosine-under-ceilings",
        "--heading-on-slopes",
        "cosine",
        "--heading-cosine-past-climbs",
        "0.3",
    )
    assert result.returncode == 0, result.stderr
    record = json.loads((tmp_path / "run" / "result.json").read_text())
    settings = record["mppi_settings"]
    assert settings["preset"] == "gentle", "MPPI alone defaults to the gentle preset"
    assert (settings["heading_weight"], settings["body_weight"], settings["samples"]) == (
        0.5,
        20.0,
        16,
    )
    assert (settings["horizon"], settings["primitive_proposals"]) == (4.0, True)
    assert {"heading", "body"} <= set(record["decisions"][0]["costs"])
    assert (settings["heading_measure"], settings["heading_terminal_weight"]) == ("angle", 0.25)
    assert "heading_terminal" in record["decisions"][0]["costs"]
    assert settings["heading_off_under_ceilings"] is True
    assert settings["heading_cosine_under_ceilings"] is True
    assert settings["heading_on_slopes"] == "cosine"
    assert settings["heading_cosine_past_climbs"] == 0.3


def test_the_hybrid_takes_its_orientation_tolerance_from_the_settings():
    """``--orientation-tolerance`` reaches Algorithm 1's alpha: a robot 30 degrees off
    the descent rolls on with MPPI at the default 45 degrees and turns at 20."""
    from tensegrity_mpc.cli.common import mppi_settings
    from tensegrity_mpc.control.hybrid import turn_choice
    from tensegrity_mpc.experiments.controllers import build_controller

    course = load_course("flat")
    sim = TensegritySim(course, seed=0, face=0)
    for degrees in (45.0, 20.0):
        settings = mppi_settings("tuned", samples=4, orientation_tolerance=degrees)
        controller = build_controller("hybrid", course, sim, None, 0, settings, "table")
        hybrid = getattr(controller, "inner", controller)  # inside the stall recovery
        assert hybrid.alpha == pytest.approx(math.radians(degrees))
    off = np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0))])
    assert turn_choice(off, np.array([1.0, 0.0]), math.radians(45.0)) == "mppi"
    assert turn_choice(off, np.array([1.0, 0.0]), math.radians(20.0)) == "cw"


def test_the_report_names_the_angle_measure_only_where_a_trial_ran_with_it():
    from dataclasses import asdict

    from tensegrity_mpc.report.table import settings_label

    turning = asdict(MPPISettings(heading_weight=1.0))
    angle = {**turning, "heading_measure": "angle"}
    assert "heading measured by the angle" in settings_label(
        {"controller": "mppi", "mppi_settings": angle}
    )
    assert "measured" not in settings_label({"controller": "mppi", "mppi_settings": turning})
    older = {key: value for key, value in turning.items() if key != "heading_measure"}
    assert "measured" not in settings_label({"controller": "mppi", "mppi_settings": older})
    terminal = {**angle, "heading_terminal_weight": 0.5}
    assert "terminal heading weight 0.5" in settings_label(
        {"controller": "mppi", "mppi_settings": terminal}
    )
    assert "under ceilings" not in settings_label({"controller": "mppi", "mppi_settings": terminal})
    ceilings = {**terminal, "heading_off_under_ceilings": True}
    assert "no heading terms under ceilings" in settings_label(
        {"controller": "mppi", "mppi_settings": ceilings}
    )
    assert "on slopes" not in settings_label({"controller": "mppi", "mppi_settings": ceilings})
    squeezed = {**terminal, "heading_cosine_under_ceilings": True}
    assert "heading measured by the cosine under ceilings" in settings_label(
        {"controller": "mppi", "mppi_settings": squeezed}
    )
    assert "ceilings" not in settings_label(
        {"controller": "mppi", "mppi_settings": {**turning, "heading_cosine_under_ceilings": True}}
    ), "the cosine under ceilings is no change where the measure is the cosine everywhere"
    slopes = {**terminal, "heading_on_slopes": "off"}
    assert "no heading terms on slopes" in settings_label(
        {"controller": "mppi", "mppi_settings": slopes}
    )
    cosine = {**terminal, "heading_on_slopes": "cosine"}
    assert "heading measured by the cosine on slopes" in settings_label(
        {"controller": "mppi", "mppi_settings": cosine}
    )
    assert "slopes" not in settings_label(
        {"controller": "mppi", "mppi_settings": {**turning, "heading_on_slopes": "cosine"}}
    ), "the cosine on slopes is no change where the measure is the cosine everywhere"
    uphill = {**terminal, "heading_on_slopes": "cosine-uphill"}
    assert "heading measured by the cosine up slopes" in settings_label(
        {"controller": "mppi", "mppi_settings": uphill}
    )
    assert "slopes" not in settings_label(
        {"controller": "mppi", "mppi_settings": {**turning, "heading_on_slopes": "cosine-uphill"}}
    )
    assert "past their tops" not in settings_label({"controller": "mppi", "mppi_settings": uphill})
    over = {**uphill, "heading_cosine_past_climbs": 0.3}
    assert "cosine up slopes, and 0.3 m past their tops" in settings_label(
        {"controller": "mppi", "mppi_settings": over}
    )
