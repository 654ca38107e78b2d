"""The wavefront cost map and the generic MPPI on toy systems."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import course_text
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra

from tensegrity_mpc.control.costmap import NEIGHBOURS, CostMap
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.courses import load_course, parse_course
from tensegrity_mpc.errors import UserError


def scipy_wavefront(cost_map: CostMap, goal: tuple[int, int]) -> np.ndarray:
    ny, nx = cost_map.shape
    graph = lil_matrix((ny * nx, ny * nx))
    for iy in range(ny):
        for ix in range(nx):
            if cost_map.blocked[iy, ix]:
                continue
            for dy, dx in NEIGHBOURS:
                jy, jx = iy + dy, ix + dx
                if 0 <= jy < ny and 0 <= jx < nx and not cost_map.blocked[jy, jx]:
                    graph[iy * nx + ix, jy * nx + jx] = cost_map.resolution * np.hypot(dy, dx)
    distances = dijkstra(graph.tocsr(), indices=goal[0] * nx + goal[1])
    return distances.reshape(ny, nx)


@pytest.mark.parametrize("name", ["flat_obstacles", "narrow_passage"])
def test_wavefront_equals_plain_dijkstra(name):
    course = load_course(name)
    cost_map = CostMap.from_course(course, resolution=0.1)
    expected = scipy_wavefront(cost_map, cost_map.cell_of(course.goal.x, course.goal.y))
    np.testing.assert_allclose(cost_map.values, expected, atol=1e-9)
    assert np.isinf(cost_map.values[cost_map.blocked]).all()
    assert cost_map.blocked.any()


def test_values_are_metres_to_the_goal_on_open_ground():
    course = load_course("flat")
    cost_map = CostMap.from_course(course, resolution=0.05)
    assert cost_map.value_at(course.start.x, course.start.y) == pytest.approx(2.0, abs=1e-9)
    assert cost_map.value_at(course.goal.x, course.goal.y) == 0.0


def test_ceilings_block_only_when_asked():
    course = load_course("low_clearance")
    walkable = CostMap.from_course(course, resolution=0.05)
    blocking = CostMap.from_course(course, resolution=0.05, block_ceilings=True)
    assert np.isfinite(walkable.value_at(course.start.x, course.start.y))
    assert np.isinf(blocking.value_at(course.start.x, course.start.y))  # cut off


def test_clearance_penalty_raises_costs_near_walls():
    course = load_course("flat_obstacles")
    plain = CostMap.from_course(course, resolution=0.05)
    careful = CostMap.from_course(course, resolution=0.05, clearance_penalty=2.0)
    start = (course.start.x, course.start.y)
    assert careful.value_at(*start) > plain.value_at(*start)


def test_lookup_is_bilinear_and_descent_points_downhill():
    course = load_course("flat")
    cost_map = CostMap.from_course(course, resolution=0.1)
    xy = torch.tensor([[0.0, 0.0], [0.05, 0.0], [1.0, 0.5]], dtype=torch.float64)
    values = cost_map.lookup(xy)
    assert values.shape == (3,)
    iy, ix = cost_map.cell_of(0.0, 0.0)
    jy, jx = cost_map.cell_of(0.1, 0.0)
    assert values[1].item() == pytest.approx(
        0.5 * (cost_map.values[iy, ix] + cost_map.values[jy, jx])
    )
    direction = cost_map.descent_direction(np.array([0.0, 0.0]), radius=0.3)
    np.testing.assert_allclose(direction, [1.0, 0.0], atol=1e-9)


def test_navigation_cost_slopes_out_of_an_inflated_wall():
    """Regression: blocked cells used to cost one flat value, so a robot whose CoM was in
    a wall's inflated footprint saw every plan cost the same and stalled there."""
    from tensegrity_mpc.control.navigation import MPPISettings, NavigationCost
    from tensegrity_mpc.model.dynamics import Prediction

    course = load_course("flat_obstacles")
    cost_map = CostMap.from_course(course, resolution=0.02)
    wall = next(box for box in course.boxes if box.kind == "wall")
    x = wall.center[0] - wall.half_size[0] - 0.08  # inside the 0.16 m inflation, left side
    assert cost_map.blocked[cost_map.cell_of(x, 0.0)]
    deeper, shallower, free = (x + 0.03, 0.0), (x - 0.04, 0.0), (x - 0.2, 0.0)
    caps = torch.zeros(3, 1, 6, 3, dtype=torch.float64)
    for sample, (px, py) in enumerate((deeper, shallower, free)):
        caps[sample, 0, :, 0], caps[sample, 0, :, 1] = px, py
    cost = NavigationCost(course, cost_map, MPPISettings())
    prediction = Prediction(end_caps=caps, rest_lengths=torch.zeros(3, 1, 6))
    values = cost(prediction, torch.zeros(3, 1, 6))
    assert torch.isfinite(values).all()
    assert values[0] > values[1] > values[2], "leaving the inflated zone must pay"


def test_a_blocked_goal_is_refused(tmp_path):
    text = course_text(
        goal="[goal]\nx = 1.12\ny = 0.0\nradius = 0.1\n",  # just beside the wall
    )
    with pytest.raises(UserError, match="the goal is blocked"):
        CostMap.from_course(parse_course(text, "test"), resolution=0.05)


# --- MPPI on a double integrator -------------------------------------------------------

DT = 0.1
GOAL = torch.tensor([1.0, 0.0])
OBSTACLE = torch.tensor([0.5, 0.0])


def double_integrator(state: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """state [4] (x, y, vx, vy); controls [M, T, 2] accelerations -> states [M, T, 4]."""
    _samples, _steps, _ = controls.shape
    velocity = state[2:] + DT * torch.cumsum(controls, dim=1)
    position = state[:2] + DT * torch.cumsum(velocity, dim=1)
    return torch.cat([position, velocity], dim=-1)


def reach_cost(states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    distance = (states[..., :2] - GOAL).norm(dim=-1)
    inside = (states[..., :2] - OBSTACLE).norm(dim=-1) < 0.2
    return distance.sum(1) + 1000.0 * inside.any(dim=1) + 0.01 * (controls**2).sum((1, 2))


def make_mppi(**changes) -> MPPI:
    settings = dict(
        dynamics=double_integrator,
        cost=reach_cost,
        nu=2,
        horizon=20,
        num_samples=256,
        temperature=0.5,
        noise_sigma=1.0,
        u_min=-2.0,
        u_max=2.0,
        execute_steps=1,
        seed=0,
    )
    settings.update(changes)
    return MPPI(**settings)


def simulate(controller: MPPI, steps: int = 60) -> torch.Tensor:
    state = torch.zeros(4)
    path = [state]
    for _ in range(steps):
        plan = controller.command(state)
        state = double_integrator(state, plan[:1].unsqueeze(0))[0, 0]
        path.append(state)
    return torch.stack(path)


def test_mppi_reaches_the_goal_around_an_obstacle():
    path = simulate(make_mppi())
    assert (path[-1, :2] - GOAL).norm() < 0.1
    assert ((path[:, :2] - OBSTACLE).norm(dim=-1) >= 0.2).all()


def test_mppi_plans_stay_within_bounds():
    controller = make_mppi(u_min=torch.tensor([-0.5, -1.0]), u_max=torch.tensor([0.5, 1.0]))
    for _ in range(5):
        plan = controller.command(torch.zeros(4))
        assert plan.shape == (20, 2)
        assert (plan[:, 0].abs() <= 0.5 + 1e-6).all() and (plan[:, 1].abs() <= 1.0 + 1e-6).all()


def test_warm_start_lowers_the_cost():
    def open_ground_cost(states, controls):
        return (states[..., :2] - GOAL).norm(dim=-1).sum(1)

    warm = make_mppi(execute_steps=0, num_samples=64, cost=open_ground_cost)
    costs = []
    for _ in range(8):
        warm.command(torch.zeros(4))
        costs.append(warm.last.nominal_cost)
    assert costs[-1] < 0.8 * costs[0]


def test_a_diverged_sample_is_ignored():
    def dynamics_with_nan(state, controls):
        states = double_integrator(state, controls)
        states[1] = float("nan")  # sample 1 blows up
        return states

    controller = make_mppi(dynamics=dynamics_with_nan, num_samples=16)
    plan = controller.command(torch.zeros(4))
    assert torch.isfinite(plan).all()
    assert controller.last.diverged == 1
    assert controller.last.weights[1] == 0.0 and torch.isclose(
        controller.last.weights.sum(), torch.tensor(1.0)
    )


def test_knots_hold_controls_piecewise_constant():
    controller = make_mppi(horizon=20, knot_steps=5, execute_steps=5)
    plan = controller.command(torch.zeros(4))
    for knot in range(4):
        block = plan[5 * knot : 5 * knot + 5]
        assert torch.allclose(block, block[:1].expand_as(block))


def test_mppi_is_reproducible_from_its_seed():
    first = make_mppi(seed=4).command(torch.zeros(4))
    second = make_mppi(seed=4).command(torch.zeros(4))
    torch.testing.assert_close(first, second)


def test_mppi_refuses_bad_settings():
    with pytest.raises(ValueError, match="whole number of knots"):
        make_mppi(knot_steps=3)
    with pytest.raises(ValueError, match="u_min must be <= u_max"):
        make_mppi(u_min=1.0, u_max=-1.0)
    with pytest.raises(ValueError, match=r"\[2\] tensor"):
        make_mppi(noise_sigma=torch.ones(3))
