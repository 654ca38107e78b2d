"""Print the time of one fast-path graph build (``build_live_graph``) and of its parts, per
model call: contact features against the surfaces, self-collision, robot nodes, body and
cable edges.

Run: ``.venv/bin/python benchmarks/graph_speed.py [--course flat_obstacles] [--samples 128]
[--threads 2] [--repeats 300]``. The state is the robot at rest at the course's start
(as in ``rollout_speed.py``); each figure is the median of ``--repeats`` calls after a
warm-up. To compare two versions of the code, run this script from each (e.g. a
``git worktree`` of the older commit on ``PYTHONPATH``), alternately: this machine's
speed drifts too much for figures taken minutes apart to be compared one by one.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from resting_batch import resting_batch

from tensegrity_mpc.courses import load_course
from tensegrity_mpc.model import graph
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model


def median_microseconds(function, repeats: int) -> float:
    for _ in range(20):
        function()
    times = []
    for _ in range(repeats):
        begin = time.perf_counter()
        function()
        times.append(time.perf_counter() - begin)
    return 1e6 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--course", default="flat_obstacles")
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=300)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    model, _ = load_model(bundled_model_path())
    course = load_course(arguments.course)
    m = arguments.samples
    state, environment = resting_batch(model, course, m)
    commands = torch.zeros(m, model.horizon, 6)
    constants = model.graph_constants()
    rod, cap = constants["rod_radius"], constants["end_cap_radius"]
    settings = model.settings
    with torch.inference_mode():
        surfaces = model.prepare_live(environment).surfaces
        velocities = graph.node_velocities(state.velocities)
        distance, _ = graph._surface_contacts(state, surfaces, settings, rod, cap, velocities)
        _, _, pair_distance = graph._self_contacts(state, velocities, settings, rod)
        parts = {
            "whole graph (build_live_graph)": lambda: graph.build_live_graph(
                state, commands, surfaces, **constants
            ),
            "contact features vs surfaces": lambda: graph._surface_contacts(
                state, surfaces, settings, rod, cap, velocities
            ),
            "self-collision": lambda: graph._self_contacts(state, velocities, settings, rod),
            "robot nodes": lambda: graph._robot_nodes(
                velocities, distance, pair_distance, settings
            ),
            "body edges": lambda: graph._body_edges(state.end_caps),
            "cable edges": lambda: graph._cable_edges(
                state,
                velocities,
                commands,
                constants["passive_rest_lengths"],
                constants["stiffness"],
            ),
        }
        print(
            f"{m} samples on {arguments.course}, {arguments.threads} threads, "
            f"median of {arguments.repeats} per model call:"
        )
        for name, function in parts.items():
            print(f"  {name:32s} {median_microseconds(function, arguments.repeats):8.0f} us")


if __name__ == "__main__":
    main()
