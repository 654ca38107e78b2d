"""Does the GNN see the plans MuJoCo would reward? A diagnosis for the tight spaces.

Drives a GNN hybrid episode (the given settings) to ``--until`` s, then, from the state
reached, rolls the same ``--samples`` random control sequences (0.5 s knots, N(0, 1)
clamped to [-1, 1], over ``--horizon`` s) through the GNN and through MuJoCo itself
(the oracle, from the full state) and prints, side by side, what each predicts: the
progress along the cost map (cost-to-go at the start less at the end, m) of the best
and the median sample, how many samples gain more than 2 cm, the CoM height reached,
the end caps' distance between the two predictions, and the rank correlation of the
two cost orderings (Spearman). A model that is "the limit" shows as an oracle that finds
progress where the GNN predicts none.

    .venv/bin/python benchmarks/planning_agreement.py --course low_clearance --until 40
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
from tensegrity_mpc.control.settings import MPPIOptions
from tensegrity_mpc.courses import load_course
from tensegrity_mpc.experiments.controllers import build_controller
from tensegrity_mpc.experiments.episode import drive
from tensegrity_mpc.interfaces import ObservationHistory
from tensegrity_mpc.model.bundled import bundled_model_path
from tensegrity_mpc.model.checkpoint import load_model
from tensegrity_mpc.model.dynamics import GNNDynamics
from tensegrity_mpc.sim import TensegritySim
from tensegrity_mpc.sim.oracle import OracleDynamics

GAIN = 0.02  # m of progress that counts as a sample "getting somewhere"


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ranks_a = np.argsort(np.argsort(a)).astype(float)
    ranks_b = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ranks_a, ranks_b)[0, 1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--course", default="low_clearance")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--until", type=float, default=40.0, help="s of the episode first")
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--horizon", type=float, default=2.0, help="s")
    parser.add_argument("--preset", default="tuned")
    parser.add_argument(
        "--model", default=None, help="GNN checkpoint (default: bundled); drives and predicts"
    )
    args = parser.parse_args()

    course = load_course(args.course)
    settings = MPPIOptions(preset=args.preset).settings()
    sim = TensegritySim(course, seed=args.seed)
    observation = sim.reset()
    model_path = Path(args.model) if args.model else bundled_model_path()
    controller = build_controller("hybrid", course, sim, model_path, args.seed, settings)
    controller.reset(observation)
    begin = time.perf_counter()
    end = drive(sim, controller, observation, lambda: sim.time >= args.until)
    observation = end.observation
    com = geometry.robot_center_of_mass(observation.end_caps)
    print(
        f"{args.course}, seed {args.seed}: after {sim.time:.1f} s ({end.reason or 'running'}, "
        f"{time.perf_counter() - begin:.0f} s wall) the CoM is at ({com[0]:.2f}, {com[1]:.2f}) m, "
        f"{com[2] * 100:.1f} cm up"
    )

    model, _ = load_model(model_path)
    gnn = GNNDynamics(model, course, args.samples)
    oracle = OracleDynamics(sim, threads=torch.get_num_threads())
    steps = round(args.horizon / gnn.control_period)
    knot = round(settings.knot / gnn.control_period)
    generator = torch.Generator().manual_seed(args.seed)
    knots = torch.randn(args.samples, steps // knot, 6, generator=generator).clamp(-1.0, 1.0)
    controls = knots.repeat_interleave(knot, dim=1)
    with torch.inference_mode():
        predicted = gnn.rollout(gnn.belief(mppi_history(controller)), controls)
    simulated = oracle.rollout(oracle.belief(None), controls)
    cost_map = CostMap.from_settings(course, settings)
    cost = NavigationCost(course, cost_map, settings)
    start = cost.cost_to_go(torch.as_tensor(com[None, None, :2], dtype=torch.float32))[0, 0]
    rows = {}
    for name, prediction in (("GNN", predicted), ("MuJoCo", simulated)):
        end_caps = torch.as_tensor(prediction.end_caps, dtype=torch.float32)
        final_com = end_caps[:, -1].mean(dim=-2)
        progress = (start - cost.cost_to_go(final_com[None, :, :2])[0]).numpy()
        rows[name] = {
            "progress": progress,
            "height": end_caps.mean(dim=-2)[..., 2].min(dim=1).values.numpy(),
            "cost": cost(prediction, controls).numpy(),
            "end_caps": end_caps.numpy(),
        }
    print(f"{args.samples} random plans of {args.horizon:g} s from there:")
    print(f"{'':34s}{'GNN':>10s}{'MuJoCo':>10s}")
    for label, key, reduce in (
        ("best progress (m)", "progress", np.max),
        ("median progress (m)", "progress", np.median),
        (f"plans gaining > {GAIN * 100:.0f} cm", "progress", lambda p: int((p > GAIN).sum())),
        ("lowest CoM height reached (cm)", "height", lambda h: 100 * h.min()),
    ):
        values = [reduce(rows[name][key]) for name in ("GNN", "MuJoCo")]
        print(f"{label:34s}" + "".join(f"{value:10.3f}" for value in values))
    error = np.linalg.norm(rows["GNN"]["end_caps"] - rows["MuJoCo"]["end_caps"], axis=-1)
    print(
        f"end-cap distance GNN vs MuJoCo at {args.horizon:g} s: median "
        f"{100 * np.median(error[:, -1]):.1f} cm, 90th percentile "
        f"{100 * np.percentile(error[:, -1], 90):.1f} cm"
    )
    print(
        f"rank correlation of the two cost orderings (Spearman): "
        f"{spearman(rows['GNN']['cost'], rows['MuJoCo']['cost']):.2f}"
    )
    best_oracle = int(np.argmax(rows["MuJoCo"]["progress"]))
    print(
        f"MuJoCo's best plan: GNN predicts {rows['GNN']['progress'][best_oracle]:.3f} m of "
        f"progress for it (MuJoCo {rows['MuJoCo']['progress'][best_oracle]:.3f} m)"
    )


def mppi_history(controller) -> ObservationHistory:
    """The observation history of the GNN MPPI inside the (wrapped) hybrid controller."""
    inner = controller
    for attribute in ("inner", "mppi"):
        inner = getattr(inner, attribute, inner)
    return inner.history


if __name__ == "__main__":
    main()
