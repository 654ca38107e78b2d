"""Does the GNN see the plans MuJoCo would reward? A diagnosis for the tight spaces.

Drives a GNN hybrid episode (or ``--controller mppi``; the given settings) to
``--until`` s, then, from the state reached, rolls the same ``--samples`` random control
sequences (0.5 s knots, N(0, 1) clamped to [-1, 1], over ``--horizon`` s) through the
GNN and through MuJoCo itself (the oracle, from the full state) and prints, side by
side, what each predicts: the progress along the cost map (cost-to-go at the start less
at the end, m) of the best and the median sample, how many samples gain more than 2 cm,
the CoM height reached, the end caps' distance between the two predictions, and the rank
correlation of the two cost orderings (Spearman). A model that is "the limit" shows as
an oracle that finds progress where the GNN predicts none.

    .venv/bin/python benchmarks/planning_agreement.py --course low_clearance --until 40

``--proposals`` adds the primitives' own patterns (``control.proposals``, from the
robot's present face) to the plans and prints each one's progress by every model: does
the model see what a roll gains where MuJoCo says it gains?
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "2")

import numpy as np
import torch

from tensegrity_mpc import geometry
from tensegrity_mpc.control.cost import NavigationCost
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.exploration import mppi_controller_of
from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.experiments.episode import drive
from tensegrity_mpc.experiments.planning import spearman
from tensegrity_mpc.interfaces import ObservationHistory, Prediction
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.dynamics import GNNDynamics
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.oracle import OracleDynamics

GAIN = 0.02  # m of progress that counts as a sample "getting somewhere"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--course", default="low_clearance")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--until", type=float, default=40.0, help="s of the episode first")
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--horizon", type=float, default=2.0, help="s")
    parser.add_argument("--preset", default="tuned")
    parser.add_argument(
        "--heading-measure",
        default=None,
        help="the heading term's measure, as navigate's option (default: the preset's)",
    )
    parser.add_argument(
        "--heading-terminal-weight",
        type=float,
        default=None,
        help="m, the heading-aware cost-to-go, as navigate's option (default: the preset's)",
    )
    parser.add_argument(
        "--controller",
        default="hybrid",
        choices=("hybrid", "mppi"),
        help="the GNN controller that drives to --until",
    )
    parser.add_argument(
        "--proposals", action="store_true", help="add the primitives' patterns to the plans"
    )
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="a GNN to compare (repeatable; default: bundled=the bundled model)",
    )
    parser.add_argument(
        "--drive-model", default=None, help="the GNN that drives to --until (default: bundled)"
    )
    args = parser.parse_args()
    models = dict(entry.split("=", 1) for entry in args.model) or {
        "bundled": str(bundled_model_path())
    }

    course = load_course(args.course)
    # The driving controller and the plans' cost take the same settings, so that a trial
    # run with options on top of its preset is replayed as it ran.
    given = {
        "heading_measure": args.heading_measure,
        "heading_terminal_weight": args.heading_terminal_weight,
    }
    options = {name: value for name, value in given.items() if value is not None}
    settings = MPPIOptions(preset=args.preset, **options).settings()
    sim = TensegritySim(course, seed=args.seed)
    observation = sim.reset()
    driver = Path(args.drive_model) if args.drive_model else bundled_model_path()
    controller = build_controller(args.controller, course, sim, driver, args.seed, settings)
    controller.reset(observation)
    begin = time.perf_counter()
    end = drive(sim, controller, observation, lambda: sim.time >= args.until)
    observation = end.observation
    com = geometry.robot_center_of_mass(observation.end_caps)
    print(
        f"{args.course}, seed {args.seed}, driven by {driver.name}: after {sim.time:.1f} s "
        f"({end.reason}, {time.perf_counter() - begin:.0f} s wall) the CoM is at "
        f"({com[0]:.2f}, {com[1]:.2f}) m, {com[2] * 100:.1f} cm up"
    )

    history = mppi_history(controller)
    oracle = OracleDynamics(sim, threads=torch.get_num_threads())
    steps = round(args.horizon / oracle.control_period)
    knot = round(settings.knot / oracle.control_period)
    generator = torch.Generator().manual_seed(args.seed)
    knots = torch.randn(args.samples, steps // knot, 6, generator=generator).clamp(-1.0, 1.0)
    labels = []
    if args.proposals:
        from tensegrity_mpc.control.proposals import PrimitiveProposals
        from tensegrity_mpc.primitives import load_gait_library

        # The gaits the preset's controllers play (the hill preset's are steep_hill).
        library = load_gait_library(settings.gaits)
        proposals = PrimitiveProposals(steps // knot, knot, settings.knot, library=library)
        patterns = torch.as_tensor(proposals.plans(observation), dtype=torch.float32)
        knots = torch.cat([knots, patterns])
        labels = [
            f"{name} from phase {phase}" for name, phase in proposal_names(proposals, observation)
        ]
    controls = knots.repeat_interleave(knot, dim=1)
    predictions = {}
    for name, path in models.items():
        model, _ = load_model(Path(path))
        gnn = GNNDynamics(model, course, len(controls))
        with torch.inference_mode():
            predictions[name] = gnn.rollout(gnn.belief(history), controls)
    predictions["MuJoCo"] = oracle.rollout(oracle.belief(None), controls)
    cost_map = CostMap.from_settings(course, settings)
    cost = NavigationCost(course, cost_map, settings)
    start = cost.cost_to_go(torch.as_tensor(com[None, None, :2], dtype=torch.float32))[0, 0]
    rows = {}
    for name, prediction in predictions.items():
        end_caps = torch.as_tensor(prediction.end_caps, dtype=torch.float32)
        final_com = end_caps[:, -1].mean(dim=-2)
        progress = (start - cost.cost_to_go(final_com[None, :, :2])[0]).numpy()
        rows[name] = {
            "progress": progress,
            "height": end_caps.mean(dim=-2)[..., 2].min(dim=1).values.numpy(),
            "cost": cost(Prediction(end_caps, None), controls).numpy(),
            "end_caps": end_caps.numpy(),
            # Degrees the rolling axis turned over the plan (counter-clockwise positive).
            "turn": np.degrees(
                geometry.axis_turn(observation.end_caps[None], end_caps[:, -1].numpy())
            ),
        }
    names = list(rows)
    truth = rows["MuJoCo"]
    best_oracle = int(np.argmax(truth["progress"]))
    print(f"{args.samples} random plans of {args.horizon:g} s from there:")
    print(f"{'':40s}" + "".join(f"{name:>12s}" for name in names))
    table = (
        ("best progress (m)", lambda r: r["progress"].max()),
        ("median progress (m)", lambda r: np.median(r["progress"])),
        (f"plans gaining > {GAIN * 100:.0f} cm", lambda r: int((r["progress"] > GAIN).sum())),
        (
            "plans turning > 20 degrees",
            lambda r: int((np.abs(r["turn"][: args.samples]) > 20).sum()),
        ),
        ("lowest CoM height reached (cm)", lambda r: 100 * r["height"].min()),
        ("progress of MuJoCo's best plan (m)", lambda r: r["progress"][best_oracle]),
        ("rank correlation with MuJoCo's costs", lambda r: spearman(r["cost"], truth["cost"])),
        (
            f"median end-cap error at {args.horizon:g} s (cm)",
            lambda r: (
                100
                * np.median(
                    np.linalg.norm(r["end_caps"][:, -1] - truth["end_caps"][:, -1], axis=-1)
                )
            ),
        ),
    )
    for label, measure in table:
        print(f"{label:40s}" + "".join(f"{measure(rows[name]):12.3f}" for name in names))
    if labels:
        # The cost is the whole MPPI cost (with the preset's heading and body terms), so a
        # turn that gains no ground but faces the descent shows as a lower cost.
        print("the primitives' patterns: progress (m) / turn (degrees) / cost (m):")
        for index, label in enumerate(labels, start=args.samples):
            print(
                f"{label:40s}"
                + "".join(
                    f"{rows[name]['progress'][index]:8.3f} {rows[name]['turn'][index]:5.0f}"
                    f" {rows[name]['cost'][index]:6.3f}"
                    for name in names
                )
            )
        for name in names:
            random_costs = rows[name]["cost"][: args.samples]
            print(
                f"{name}: the random plans' least cost {random_costs.min():.3f} m,"
                f" median {np.median(random_costs):.3f} m"
            )


def proposal_names(proposals, observation) -> list[tuple[str, int]]:
    """(primitive, start phase) of each of ``proposals.plans(observation)``, in order."""
    from tensegrity_mpc.primitives.runner import gait_phases

    names = []
    for name in proposals.names:
        _, _, phases = gait_phases(
            name, observation.end_caps, proposals.library, proposals.params, proposals._faces
        )
        names += [(name, phase) for phase in range(len(phases) - 1)]
    return names


def mppi_history(controller) -> ObservationHistory:
    """The observation history of the GNN MPPI controller, or of the one inside the
    (wrapped) hybrid controller. (Not the wrappers' own ``history``: the stall recovery's
    is a list of positions.)"""
    return mppi_controller_of(controller).history


if __name__ == "__main__":
    main()
