"""Annealed MPPI iterations: several rounds of sample, roll out and update per solve."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from conftest import run_cli

from tensegrity_mpc.control.mppi import MPPI

TARGET = torch.tensor([0.37, -0.81])  # m, where the toy integrator should end


def integrator(state: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """A point that moves 0.1 m per unit control per step: ``[M, T, 2]`` -> ``[M, T, 2]``."""
    return state + 0.1 * controls.cumsum(dim=1)


def final_distance(states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """``[M]``: the distance (m) of each sample's last position from ``TARGET``."""
    return (states[:, -1] - TARGET).norm(dim=-1)


def toy(iterations: int, seed: int, noise_anneal: float = 0.5) -> MPPI:
    return MPPI(
        dynamics=integrator,
        cost=final_distance,
        nu=2,
        horizon=10,
        num_samples=16,
        temperature=0.01,
        noise_sigma=1.0,
        u_min=-1.0,
        u_max=1.0,
        execute_steps=5,
        knot_steps=5,
        control_cost_weight=0.0,
        seed=seed,
        iterations=iterations,
        noise_anneal=noise_anneal,
    )


def test_annealed_rounds_reach_what_one_round_of_the_same_samples_does_not():
    """The plan of one round of 16 samples ends a mean of 0.3 m from the target; that of
    four annealed rounds of 16 within a few centimetres (20 seeds; measured 0.32 m and
    0.02 m)."""
    one, four = [], []
    for seed in range(20):
        for iterations, results in ((1, one), (4, four)):
            mppi = toy(iterations, seed)
            plan = mppi.command(torch.zeros(2))
            end = integrator(torch.zeros(2), plan[None])[0, -1]
            results.append(float((end - TARGET).norm()))
            assert len(mppi.last.round_best_costs) == iterations
    mean_one, mean_four = sum(one) / len(one), sum(four) / len(four)
    assert mean_one > 0.2
    assert mean_four < 0.25 * mean_one


def test_each_round_samples_around_the_plan_the_last_one_moved():
    """A later round's samples lie nearer the moved plan (annealed noise), and its best
    sample beats the first round's."""
    mppi = toy(6, seed=3)
    mppi.command(torch.zeros(2))
    costs = mppi.last.round_best_costs
    assert costs[-1] < 0.5 * costs[0]
    spread = mppi.last.states[1:, -1].std(dim=0)  # the last round's end points, m
    first = toy(1, seed=3)
    first.command(torch.zeros(2))
    assert (spread < 0.2 * first.last.states[1:, -1].std(dim=0)).all()


def test_one_iteration_is_the_plain_mppi_to_the_bit():
    """With ``iterations=1`` the random stream and the plan are what they were before the
    option existed: the same plans from the same seed, whatever ``noise_anneal`` says."""
    plain = MPPI(integrator, final_distance, 2, 10, 16, 0.01, 1.0, -1.0, 1.0, 5, 5, seed=7)
    annealed = toy(1, seed=7, noise_anneal=0.3)
    annealed.control_cost_weight = plain.control_cost_weight
    for _ in range(3):
        assert torch.equal(plain.command(torch.zeros(2)), annealed.command(torch.zeros(2)))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [({"iterations": 0}, "iterations"), ({"noise_anneal": 0.0}, "noise_anneal")],
)
def test_the_generic_mppi_refuses_bad_iteration_settings(arguments, message):
    values = {"iterations": 2, "noise_anneal": 0.5, **arguments}
    with pytest.raises(ValueError, match=message):
        toy(values["iterations"], seed=0, noise_anneal=values["noise_anneal"])


def test_navigate_runs_and_records_the_iterations(tmp_path: Path):
    out = tmp_path / "run"
    result = run_cli(
        "navigate",
        "--course",
        "flat",
        "--controller",
        "hybrid",
        "--out",
        str(out),
        "--time-limit",
        "1",
        "--samples",
        "8",
        "--solve-iterations",
        "2",
        "--noise-anneal",
        "0.4",
    )
    assert result.returncode == 0, result.stderr
    settings = json.loads((out / "result.json").read_text())["mppi_settings"]
    assert settings["solve_iterations"] == 2
    assert settings["noise_anneal"] == 0.4
