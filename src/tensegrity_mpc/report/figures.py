"""The report's figures (PNG): paths over cost maps, success per iteration, model error
per loop iteration against a baseline, and the ablation bars."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tensegrity_mpc.control.settings import ORACLE_CONTROLLERS
from tensegrity_mpc.io import atomic_output_path
from tensegrity_mpc.report.table import CONTROLLER_NAMES, controller_order_key, iteration_key

if TYPE_CHECKING:
    from tensegrity_mpc.courses import Course

CONTROLLER_COLOURS = {
    "hybrid": "tab:red",
    "mppi": "tab:orange",
    "astar-wavefront": "tab:blue",
    "astar-reverse": "tab:purple",
    "oracle-mppi": "tab:green",
    "oracle-hybrid": "tab:olive",
}
VARIANT_NAMES = {
    "flat_ground": "(a) flat ground",
    "edges_only": "(b) contact edges only",
    "distances_only": "(c) distance features only",
    "full": "(d) edges and distances",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(figure, out: Path) -> Path:
    plt = _pyplot()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.tight_layout()
    with atomic_output_path(out) as temporary:
        # "tight": a legend beside the axes (the paths picture's) is kept whole, not cut.
        figure.savefig(temporary, format="png", bbox_inches="tight")
    plt.close(figure)
    return out


def course_of_results(
    course_name: str, results: list[dict], candidates: Sequence[Path] = ()
) -> Course | None:
    """The course the trials ran on: the bundled course ``course_name``, else the first
    readable course file named ``course_name`` among the trials' ``course_file`` entries
    and ``candidates`` (e.g. the course files an experiment config lists); ``None`` if
    none is found (the trials keep their table rows, only the picture is missing)."""
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.courses.loader import known_course_names
    from tensegrity_mpc.errors import UserError

    if course_name in known_course_names():
        return load_course(course_name)
    files = [Path(r["course_file"]) for r in results if r.get("course_file")]
    for path in [*files, *candidates]:
        try:
            course = load_course(path)
        except UserError:
            continue
        if course.name == course_name:
            return course
    return None


def paths_over_cost_map(course: Course, results: list[dict], out: Path) -> Path:
    """Every trial's CoM path on ``course`` over its cost map, coloured by controller."""
    from tensegrity_mpc.control.costmap import CostMap
    from tensegrity_mpc.control.picture import draw_cost_map
    from tensegrity_mpc.control.settings import MPPISettings
    from tensegrity_mpc.courses.picture import draw_course

    plt = _pyplot()
    course_name = course.name
    cost_map = CostMap.from_course(course, MPPISettings().cost_map_resolution)
    figure, axes = plt.subplots(figsize=(9, 6), dpi=110)
    draw_cost_map(cost_map, axes, figure, alpha=0.45)
    draw_course(course, axes, over_cost_map=True)
    labelled: set[str] = set()
    for result in sorted(results, key=lambda r: controller_order_key(r["controller"])):
        path = np.asarray(result.get("path", []), dtype=float)
        if path.ndim != 2 or len(path) < 2:
            continue
        controller = result["controller"]
        label = None if controller in labelled else CONTROLLER_NAMES.get(controller, controller)
        labelled.add(controller)
        axes.plot(
            path[:, 0],
            path[:, 1],
            color=CONTROLLER_COLOURS.get(controller, "black"),
            lw=1.0,
            alpha=0.7,
            label=label,
        )
        axes.plot(*path[-1], marker="o" if result["success"] else "x", ms=4, color="black")
    axes.set_title(f"{course_name}: {len(results)} trials (o reached the goal, x did not)")
    axes.legend(loc="upper left", bbox_to_anchor=(1.25, 1.0), fontsize="small")
    return _save(figure, out)


def success_per_iteration(rows: list[dict], out: Path) -> Path:
    """Success rate with its 95 % Wilson interval per model iteration, a panel per course."""
    plt = _pyplot()
    courses = sorted({r["course"] for r in rows})
    labels = sorted({r["model_iteration"] for r in rows}, key=iteration_key)
    columns = min(3, len(courses))
    lines = math.ceil(len(courses) / columns)
    figure, axes = plt.subplots(
        lines, columns, figsize=(4.2 * columns, 3.4 * lines), dpi=110, squeeze=False
    )
    for index, course in enumerate(courses):
        ax = axes[index // columns][index % columns]
        course_rows = [r for r in rows if r["course"] == course]
        for controller in sorted({r["controller"] for r in course_rows}, key=controller_order_key):
            mine = sorted(
                (r for r in course_rows if r["controller"] == controller),
                key=lambda r: iteration_key(r["model_iteration"]),
            )
            if controller in ORACLE_CONTROLLERS and len(mine) == 1:
                # no model: one horizontal band across the iterations
                row = mine[0]
                ax.axhspan(
                    100 * row["success_low"],
                    100 * row["success_high"],
                    alpha=0.1,
                    color=CONTROLLER_COLOURS[controller],
                )
                ax.axhline(
                    100 * row["success_rate"],
                    color=CONTROLLER_COLOURS[controller],
                    ls="--",
                    label=CONTROLLER_NAMES[controller],
                )
                continue
            x = [labels.index(r["model_iteration"]) for r in mine]
            rate = np.array([100 * r["success_rate"] for r in mine])
            low = rate - np.array([100 * r["success_low"] for r in mine])
            high = np.array([100 * r["success_high"] for r in mine]) - rate
            ax.errorbar(
                x,
                rate,
                yerr=[low, high],
                marker="o",
                capsize=3,
                color=CONTROLLER_COLOURS.get(controller, "black"),
                label=CONTROLLER_NAMES.get(controller, controller),
            )
        ax.set_title(course)
        shown = [label for label in labels if label != "oracle"] or labels
        ax.set_xticks(range(len(shown)), shown, rotation=20, fontsize="small")
        ax.set_ylim(-5, 105)
        ax.set_ylabel("success (%)")
    for index in range(len(courses), lines * columns):
        axes[index // columns][index % columns].axis("off")
    axes[0][0].legend(fontsize="x-small")
    return _save(figure, out)


def model_error_per_iteration(loop_status: dict, evaluations: dict, out: Path) -> Path:
    """Held-out e_pos and e_rot per loop iteration, the full model against the baselines.

    ``loop_status``: ``loop.json``; ``evaluations``: label -> evaluation.json contents for
    the error-against-horizon curves (``iteration-K`` and ``iteration-K-VARIANT``).
    """
    plt = _pyplot()
    iterations = sorted(int(k) for k, v in loop_status["iterations"].items() if v.get("evaluated"))
    series: dict[str, list[tuple[int, float, float]]] = {"full": []}
    for k in iterations:
        record = loop_status["iterations"][str(k)]
        series["full"].append((k, record["e_pos"], record["e_rot"]))
        for variant, baseline in record.get("baselines", {}).items():
            if baseline.get("evaluated"):
                series.setdefault(variant, []).append((k, baseline["e_pos"], baseline["e_rot"]))
    figure, axes = plt.subplots(1, 3, figsize=(14, 4), dpi=110)
    for variant, points in series.items():
        x = [p[0] for p in points]
        name = VARIANT_NAMES.get(variant, variant)
        axes[0].plot(x, [1000 * p[1] for p in points], marker="o", label=name)
        axes[1].plot(x, [math.degrees(p[2]) for p in points], marker="o", label=name)
    axes[0].set_ylabel("e_pos, mean over 2 s (mm)")
    axes[1].set_ylabel("e_rot, mean over 2 s (deg)")
    for ax in axes[:2]:
        ax.set_xlabel("loop iteration")
        ax.set_xticks(iterations)
        ax.legend(fontsize="small")
    colours = plt.cm.viridis(np.linspace(0, 0.9, max(1, len(iterations))))
    for colour, k in zip(colours, iterations, strict=True):
        for variant, style in (("full", "-"), *((v, "--") for v in series if v != "full")):
            label = f"iteration-{k}" if variant == "full" else f"iteration-{k}-{variant}"
            evaluation = evaluations.get(label)
            if evaluation is None:
                continue
            curve = evaluation["models"][label]["courses"]["all"]["e_pos_curve"]
            t = np.linspace(0, evaluation["horizon_s"], len(curve) + 1)[1:]
            axes[2].plot(
                t,
                1000 * np.asarray(curve),
                style,
                color=colour,
                label=f"{k}: {'full' if variant == 'full' else variant}",
            )
    axes[2].set_xlabel("prediction horizon (s)")
    axes[2].set_ylabel("e_pos (mm)")
    axes[2].set_title("error against horizon (solid full, dashed baseline)")
    axes[2].legend(fontsize="x-small", ncol=2)
    return _save(figure, out)


def ablation_bars(evaluation: dict, out: Path) -> Path:
    """e_pos and e_rot of the model variants on the held-out set (an evaluation.json)."""
    plt = _pyplot()
    names = [name for name in VARIANT_NAMES if name in evaluation["models"]]
    names += [n for n in evaluation["models"] if n not in names and n != "stationary"]
    overall = [evaluation["models"][name]["courses"]["all"] for name in names]
    figure, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    x = np.arange(len(names))
    labels = [VARIANT_NAMES.get(name, name) for name in names]
    axes[0].bar(x, [1000 * o["e_pos"] for o in overall], color="tab:blue")
    axes[1].bar(x, [math.degrees(o["e_rot"]) for o in overall], color="tab:orange")
    axes[0].set_ylabel("e_pos, mean over 2 s (mm)")
    axes[1].set_ylabel("e_rot, mean over 2 s (deg)")
    for ax in axes:
        ax.set_xticks(x, labels, rotation=15, fontsize="small")
    figure.suptitle("ablation on held-out data (models trained on iteration-0 data)")
    return _save(figure, out)
