"""Environment steps per second of ``tensegrity_mpc/Navigate-v0``, in one process and in a
vector of several processes (``gymnasium.vector.AsyncVectorEnv``), side by side.

Random actions, ``--control-periods`` 10 ms periods per step (default 10: 0.1 s), episodes
reset as they end. Each process runs one thread.

    .venv/bin/python benchmarks/env_speed.py --seconds 20 --processes 1 2
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import time

import gymnasium
import numpy as np

import tensegrity_mpc  # noqa: F401  (registers the environment)
from tensegrity_mpc.envs import ENV_ID
from tensegrity_mpc.robot import RobotParameters

PERIOD = RobotParameters().control_period  # s


def make(course: str, control_periods: int):
    return lambda: gymnasium.make(ENV_ID, course=course, control_periods=control_periods)


def single(course: str, control_periods: int, seconds: float) -> float:
    env = make(course, control_periods)()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, begin = 0, time.perf_counter()
    while time.perf_counter() - begin < seconds:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        steps += 1
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - begin
    env.close()
    return steps / elapsed


def vector(course: str, control_periods: int, seconds: float, processes: int) -> float:
    envs = gymnasium.vector.AsyncVectorEnv([make(course, control_periods)] * processes)
    envs.reset(seed=list(range(processes)))
    rng = np.random.default_rng(0)
    steps, begin = 0, time.perf_counter()
    while time.perf_counter() - begin < seconds:
        envs.step(rng.uniform(-1, 1, (processes, 6)).astype(np.float32))  # autoreset
        steps += processes
    elapsed = time.perf_counter() - begin
    envs.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--course", default="flat_obstacles")
    parser.add_argument("--control-periods", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=20.0, help="wall s per measurement")
    parser.add_argument("--processes", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    print(
        f"{args.course}, {args.control_periods} x 10 ms per step, random actions, "
        f"{os.cpu_count()} cores"
    )
    print(f"{'processes':>10s} {'steps/s':>10s} {'simulated s/s':>14s} {'vs 1 process':>13s}")
    base = single(args.course, args.control_periods, args.seconds)
    print(
        f"{'1 (plain)':>10s} {base:10.0f} {base * args.control_periods * PERIOD:14.1f} {1.0:12.2f}x"
    )
    for processes in args.processes:
        rate = vector(args.course, args.control_periods, args.seconds, processes)
        print(
            f"{processes:10d} {rate:10.0f} {rate * args.control_periods * PERIOD:14.1f} "
            f"{rate / base:12.2f}x"
        )


if __name__ == "__main__":
    main()
