"""Print the time of one 2 s rollout of M samples: the GNN beside the MuJoCo oracle.

Run: ``.venv/bin/python benchmarks/rollout_speed.py --model runs/iteration0_full/best.pt``
(default: the bundled model). Both use the same start state, course and random controls;
the GNN runs with 2 torch threads, the oracle with MuJoCo's rollout module on 2 threads.
``--compile`` also times the GNN under ``torch.compile``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.dynamics import state_from_history
from tensegrity_mpc.model.environment import environment_tensors
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.oracle import MujocoOracle


def timed(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        function()
        times.append(time.perf_counter() - begin)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="checkpoint (default: bundled)")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--horizon", type=float, default=2.0, help="s")
    parser.add_argument("--course", default="flat_obstacles")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compile", action="store_true")
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    if arguments.model is None:
        from tensegrity_mpc.model.bundled import bundled_model_path

        arguments.model = bundled_model_path()
    model, _ = load_model(arguments.model)
    course = load_course(arguments.course)
    sim = TensegritySim(course, seed=0)
    previous = sim.reset()
    current = sim.step(np.zeros(6))
    m = arguments.samples
    steps = round(arguments.horizon / sim.params.control_period)
    caps = np.stack([previous.end_caps, current.end_caps])[None].repeat(m, 0)
    state = state_from_history(
        caps,
        np.repeat(current.rest_lengths[None], m, 0),
        np.zeros((m, 1, 6)),
        model.config.command_history,
        sim.params.control_period,
    )
    environment = environment_tensors(course, model.config.flat_ground_only).to(
        "cpu", torch.float32
    )
    environment = environment.expand(m)
    controls = torch.rand(m, steps, 6, generator=torch.Generator().manual_seed(0)) * 2 - 1

    def gnn() -> None:
        with torch.no_grad():
            model.rollout(state, controls, environment)

    gnn()
    gnn_seconds = timed(gnn, arguments.repeats)
    oracle = MujocoOracle(course, threads=arguments.threads)
    physics = sim.physics_state()
    oracle_seconds = timed(
        lambda: oracle.rollout(physics, controls.numpy()), max(1, arguments.repeats // 2)
    )
    print(
        f"model {arguments.model}: latent {model.config.latent}, "
        f"{model.config.message_passing_steps} message-passing steps, h = {model.horizon}"
    )
    print(
        f"{m} samples x {arguments.horizon:.1f} s ({steps} steps) on {arguments.course}, "
        f"{arguments.threads} threads"
    )
    print(f"GNN rollout:          {1000 * gnn_seconds:8.1f} ms")
    print(f"MuJoCo oracle:        {1000 * oracle_seconds:8.1f} ms")
    print(f"oracle / GNN:         {oracle_seconds / gnn_seconds:8.2f} x")
    if arguments.compile:
        compiled = torch.compile(model.step)
        original = model.step
        model.step = compiled
        gnn()
        compiled_seconds = timed(gnn, arguments.repeats)
        model.step = original
        print(
            f"GNN, torch.compile:   {1000 * compiled_seconds:8.1f} ms "
            f"({gnn_seconds / compiled_seconds:.2f} x eager)"
        )


if __name__ == "__main__":
    main()
