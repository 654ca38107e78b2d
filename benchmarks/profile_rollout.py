"""Profile one GNN rollout (M samples x 2 s) with ``torch.profiler``: the share of each
phase (contact features, graph assembly, normalisers, encoders, message passing,
decoders, post-processing) in the CPU time, and the operators that cost the most.

Run: ``.venv/bin/python benchmarks/profile_rollout.py [--samples 128] [--threads 2]
[--reference]`` (``--reference`` profiles the reference path, ``fast=False``). The phases
are labelled here, by wrapping the model's functions in ``record_function``; the model
code itself carries no profiling hooks.
"""

from __future__ import annotations

import argparse
import functools
import inspect
from collections import defaultdict

import torch
from resting_batch import resting_batch
from torch.profiler import ProfilerActivity, profile, record_function

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model import dynamics, graph
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model

PHASES = (
    "contact features",
    "graph assembly",
    "normalisers",
    "encoders",
    "message passing",
    "decoders",
    "post-processing",
)


def labelled(function, label: str):
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with record_function(label):
            return function(*args, **kwargs)

    return wrapper


def instrument(model) -> None:
    """Wrap the model's phases in ``record_function`` labels (this process only)."""
    for name in ("_plane_or_box_sphere", "_plane_or_box_capsule", "_surface_contacts"):
        if hasattr(graph, name):
            setattr(graph, name, labelled(getattr(graph, name), "contact features"))
    graph.contact.capsule_capsule = labelled(graph.contact.capsule_capsule, "contact features")
    for normalizer in model.normalizers.values():
        normalizer.forward = labelled(normalizer.forward, "normalisers")
        normalizer.inverse = labelled(normalizer.inverse, "normalisers")
    core = model.network
    for module in (core.robot_encoder, core.environment_encoder, *core.edge_encoders.values()):
        module.forward = labelled(module.forward, "encoders")
    # The whole network is "message passing" less its encoders and decoders (nested).
    core.forward = labelled(core.forward, "message passing")
    if hasattr(core, "forward_live"):
        core.forward_live = labelled(core.forward_live, "message passing")
    for module in (core.velocity_decoder, core.rest_decoder):
        module.forward = labelled(module.forward, "decoders")
    dynamics.build_graph = labelled(dynamics.build_graph, "graph assembly")
    if hasattr(dynamics, "build_live_graph"):
        dynamics.build_live_graph = labelled(dynamics.build_live_graph, "graph assembly")
    dynamics.rigid_rods = labelled(dynamics.rigid_rods, "post-processing")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--horizon", type=float, default=2.0, help="s")
    parser.add_argument("--course", default="flat_obstacles")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--reference", action="store_true", help="profile fast=False")
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    model, _ = load_model(bundled_model_path())
    course = load_course(arguments.course)
    m = arguments.samples
    steps = round(arguments.horizon / model.dt)
    state, environment = resting_batch(model, course, m)
    controls = torch.rand(m, steps, 6, generator=torch.Generator().manual_seed(0)) * 2 - 1
    instrument(model)
    fast = not arguments.reference
    # A model without the fast path (code before it existed) is profiled as it is.
    has_fast = "fast" in inspect.signature(model.rollout).parameters
    rollout = functools.partial(model.rollout, fast=fast) if has_fast else model.rollout
    with torch.no_grad():
        rollout(state, controls, environment)  # warm-up
        with profile(activities=[ProfilerActivity.CPU]) as profiler, record_function("rollout"):
            rollout(state, controls, environment)
    events = profiler.key_averages()
    total = next(e for e in events if e.key == "rollout").cpu_time_total
    by_phase = defaultdict(float)
    for event in events:
        if event.key in PHASES:
            by_phase[event.key] += event.cpu_time_total
    # Nested labels: graph assembly contains the contact features, the network its
    # encoders and decoders; each is reported without what it contains.
    by_phase["graph assembly"] -= by_phase["contact features"]
    by_phase["message passing"] -= by_phase["encoders"] + by_phase["decoders"]
    other = total - sum(by_phase.values())
    path = ("fast" if fast else "reference") if has_fast else "the only (no fast path here)"
    print(
        f"{m} samples x {arguments.horizon:g} s on {arguments.course}, "
        f"{arguments.threads} threads, {path} path: {total / 1000:.1f} ms in the profiler"
    )
    print("| phase | ms | share |\n|---|---|---|")
    for phase in PHASES:
        print(f"| {phase} | {by_phase[phase] / 1000:.1f} | {100 * by_phase[phase] / total:.0f} % |")
    print(
        f"| other (Python, allocation, glue) | {other / 1000:.1f} | {100 * other / total:.0f} % |"
    )
    print()
    print(events.table(sort_by="self_cpu_time_total", row_limit=15))


if __name__ == "__main__":
    main()
