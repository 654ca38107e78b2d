"""Print the time of one 2 s rollout of M samples: the GNN's reference path and its fast
path side by side, the MuJoCo oracle, the floating-point operations and the fraction of
this CPU's peak they reach.

Run: ``.venv/bin/python benchmarks/rollout_speed.py [--model CHECKPOINT] [--samples 128]
[--threads 2] [--repeats 10] [--course flat_obstacles] [--device cpu|cuda]`` (default:
the bundled model; on ``cuda`` the GNN runs on the GPU, the oracle stays on the CPU).
All paths use the same start state, course and random controls. The two GNN paths are
timed interleaved (reference, fast, reference, ...) so that a machine whose speed drifts
affects both alike; each figure is the median of ``--repeats``. The FLOPs are those of
the matrix products (``torch.profiler``'s counter; elementwise work is not counted), the
peak is cores x 2 FMA units x 16 float32 lanes (AVX-512) x 2 x the clock ``lscpu`` reports.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.dynamics import state_from_history
from tensegrity_mpc.model.environment import environment_tensors
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.oracle import MujocoOracle


def timed(function, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        function()
        times.append(time.perf_counter() - begin)
    return times


def peak_flops(threads: int) -> tuple[float, str]:
    """Float32 FLOP/s of ``threads`` cores at the clock ``lscpu`` reports (AVX-512 with two
    FMA units per core where the flags say avx512f, else AVX2)."""
    text = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    found = re.search(r"CPU max MHz:\s*([\d.]+)", text) or re.search(
        r"^CPU MHz:\s*([\d.]+)", text, re.MULTILINE
    )
    megahertz = float(found.group(1)) if found else 0.0
    if not megahertz:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            found = re.search(r"cpu MHz\s*:\s*([\d.]+)", handle.read())
        megahertz = float(found.group(1)) if found else 0.0
    lanes = 16 if "avx512f" in text else 8
    peak = threads * 2 * lanes * 2 * megahertz * 1e6
    formula = f"{threads} cores x 2 FMA units x {lanes} lanes x 2 FLOP x {megahertz:.0f} MHz"
    return peak, formula


def counted_flops(function) -> float:
    """Floating-point operations of the matrix products in one call of ``function``."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as profiler:
        function()
    return float(sum(event.flops for event in profiler.key_averages()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=None, help="checkpoint (default: bundled)")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--horizon", type=float, default=2.0, help="s")
    parser.add_argument("--course", default="flat_obstacles")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--oracle-repeats", type=int, default=3)
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    bundled = arguments.model is None
    if bundled:
        from tensegrity_mpc.model.bundled import bundled_model_path

        arguments.model = bundled_model_path()
    device = torch.device(arguments.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device here")
    model, _ = load_model(arguments.model)
    model = model.to(device)
    course = load_course(arguments.course)
    sim = TensegritySim(course, seed=0)
    previous = sim.reset()
    current = sim.step(np.zeros(NUM_ACTUATED_CABLES))
    m = arguments.samples
    steps = round(arguments.horizon / sim.params.control_period)
    caps = np.stack([previous.end_caps, current.end_caps])[None].repeat(m, 0)
    state = state_from_history(
        caps,
        np.repeat(current.rest_lengths[None], m, 0),
        np.zeros((m, 1, NUM_ACTUATED_CABLES)),
        model.config.command_history,
        sim.params.control_period,
        device=device,
    )
    environment = environment_tensors(course, model.config.flat_ground_only).to(
        device, torch.float32
    )
    environment = environment.expand(m)
    generator = torch.Generator().manual_seed(0)
    controls = torch.rand(m, steps, NUM_ACTUATED_CABLES, generator=generator) * 2 - 1
    gnn_controls = controls.to(device)

    def gnn(fast: bool):
        with torch.inference_mode():
            prediction = model.rollout(state, gnn_controls, environment, fast=fast)
        if device.type == "cuda":
            torch.cuda.synchronize()
        return prediction

    reference_caps, fast_caps = gnn(False).end_caps, gnn(True).end_caps
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(arguments.repeats):
        for fast in (False, True):
            times[fast] += timed(lambda fast=fast: gnn(fast), 1)
    reference_seconds = statistics.median(times[False])
    fast_seconds = statistics.median(times[True])
    flops = {fast: counted_flops(lambda fast=fast: gnn(fast)) for fast in (False, True)}
    peak, formula = peak_flops(arguments.threads)  # of the CPU (meaningless for cuda)

    oracle = MujocoOracle(course, threads=arguments.threads)
    physics = sim.physics_state()
    numpy_controls = controls.numpy()
    oracle.rollout(physics, numpy_controls)
    oracle_seconds = statistics.median(
        timed(lambda: oracle.rollout(physics, numpy_controls), arguments.oracle_repeats)
    )
    physics_steps = m * steps * sim.params.substeps

    label = "the bundled model" if bundled else arguments.model
    print(
        f"{label}: latent {model.config.latent}, "
        f"{model.config.message_passing_steps} message-passing steps, h = {model.horizon}"
    )
    print(
        f"{m} samples x {arguments.horizon:g} s ({steps} steps) on {arguments.course}, "
        f"{arguments.threads} threads, median of {arguments.repeats} ({os.cpu_count()} cores), "
        f"GNN on {device}"
    )
    difference = float((reference_caps - fast_caps).abs().max())
    print(f"GNN reference path:   {1000 * reference_seconds:8.1f} ms")
    print(
        f"GNN fast path:        {1000 * fast_seconds:8.1f} ms "
        f"({reference_seconds / fast_seconds:.2f} x; end caps differ by {difference:.2g} m)"
    )
    print(f"peak: {peak / 1e9:.0f} GFLOP/s ({formula})")
    for fast, seconds in ((False, reference_seconds), (True, fast_seconds)):
        rate = flops[fast] / seconds
        print(
            f"  {'fast' if fast else 'reference':9s} {flops[fast] / 1e9:6.2f} GFLOP of matrix "
            f"products, {rate / 1e9:6.1f} GFLOP/s = {100 * rate / peak:4.1f} % of peak"
        )
    print(
        f"MuJoCo oracle:        {1000 * oracle_seconds:8.1f} ms "
        f"({physics_steps / oracle_seconds / 1e6:.2f} M physics steps/s; "
        f"{oracle_seconds / fast_seconds:.2f} x the fast GNN)"
    )


if __name__ == "__main__":
    main()
