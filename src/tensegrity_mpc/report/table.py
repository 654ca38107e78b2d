"""Table I: success rate and mean completion time per course and controller, with 95 %
confidence intervals (Wilson for rates, percentile bootstrap for mean times).

As in the paper, a failed trial counts with the course's time limit in the mean time.
"""

from __future__ import annotations

import math
from pathlib import Path, PurePath

import numpy as np
from scipy.stats import binomtest, bootstrap

from tensegrity_mpc.control.settings import (
    FOOTPRINT_RADIUS,
    HILL_ROLL_TOLERANCE_DEGREES,
    HYBRID_CONTROLLERS,
    ORACLE_CONTROLLERS,
    ORIENTATION_TOLERANCE_DEGREES,
    TEMPERATURE,
)

CONFIDENCE = 0.95
BOOTSTRAP_SAMPLES = 2000


def wilson_interval(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (``scipy.stats.binomtest``)."""
    if trials == 0:
        return (0.0, 1.0)
    interval = binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return (max(0.0, float(interval.low)), min(1.0, float(interval.high)))


def bootstrap_mean_interval(values: list[float], seed: int = 0) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean (``scipy.stats.bootstrap``,
    ``BOOTSTRAP_SAMPLES`` resamples drawn from ``seed``)."""
    data = np.asarray(values, dtype=float)
    if len(data) == 0:
        return (math.nan, math.nan)
    if len(data) == 1 or np.all(data == data[0]):
        return (float(data[0]), float(data[0]))  # every resample has the same mean
    interval = bootstrap(
        (data,),
        np.mean,
        n_resamples=BOOTSTRAP_SAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        rng=np.random.default_rng(seed),
    ).confidence_interval
    return (float(interval.low), float(interval.high))


ITERATION_ORDER_LAST = ("model", "bundled", "oracle")


#: The planning-relevant metrics (``experiments.planning``) as table columns: their keys in
#: a metrics record, in the order of ``PLANNING_HEADER``'s columns.
PLANNING_METRICS = ("spearman", "regret", "top10", "cost_bias", "cost_error", "spread")
PLANNING_HEADER = (
    "Spearman | top-1 regret (m) | choice in the true best 10 % | cost bias (m) | "
    "cost error about it (m) | true cost spread (m)"
)


def planning_cells(metrics: dict) -> str:
    """``PLANNING_HEADER``'s cells for one metrics record (``"-"`` for a metric the record
    lacks: planning results written before it existed)."""
    formats = {
        "spearman": "{:.2f}".format,
        "top10": lambda share: f"{100 * share:.0f} %",
        "cost_bias": "{:+.3f}".format,
    }
    return " | ".join(
        formats.get(name, "{:.3f}".format)(metrics[name]) if name in metrics else "-"
        for name in PLANNING_METRICS
    )


def iteration_key(label: str) -> tuple[int, int | str]:
    """Order model labels: ``iteration-0`` .. ``iteration-K``, then checkpoints named by
    their files (in the order met), then ``model``, ``bundled``, ``oracle``."""
    if label.startswith("iteration-") and label[len("iteration-") :].isdigit():
        return (0, int(label[len("iteration-") :]))
    return (1, ITERATION_ORDER_LAST.index(label) if label in ITERATION_ORDER_LAST else -1)


#: Checkpoint file names that say nothing of the model: such a checkpoint is named by its
#: folder (``runs/finetune/best.pt`` is ``finetune``).
GENERIC_CHECKPOINT_NAMES = ("best", "latest", "model", "checkpoint")


def checkpoint_label(path: str) -> str:
    """A short name for checkpoint ``path``: its file's stem, or its folder's name where
    the stem is generic (``GENERIC_CHECKPOINT_NAMES``)."""
    checkpoint = Path(path)
    if checkpoint.stem in GENERIC_CHECKPOINT_NAMES and checkpoint.parent.name:
        return checkpoint.parent.name
    return checkpoint.stem


def result_iteration(result: dict) -> str:
    """The model label of a trial: its loop iteration, the name of the one checkpoint an
    experiment gave (so that runs of different checkpoints are rows of their own, not one
    ``model`` row), ``bundled`` or ``oracle``."""
    label = result.get("model_iteration")
    if label == "model" and result.get("model"):
        return checkpoint_label(result["model"])
    if label:
        return label
    return "oracle" if result["controller"] in ORACLE_CONTROLLERS else "bundled"


def table_rows(results: list[dict]) -> list[dict]:
    """One row per (course, controller, model iteration, MPPI settings) with counts,
    rates, times and intervals: runs of one controller with other settings (an ablation)
    are rows of their own."""
    cells: dict[tuple[str, str, str, str], list[dict]] = {}
    for result in results:
        key = (
            result["course"],
            result["controller"],
            result_iteration(result),
            settings_label(result),
        )
        cells.setdefault(key, []).append(result)
    rows = []
    for (course, controller, iteration, _), trials in sorted(
        cells.items(), key=lambda kv: cell_order(kv[1][0])
    ):
        successes = sum(bool(t["success"]) for t in trials)
        times = [completion_time(t) for t in trials]
        low, high = wilson_interval(successes, len(trials))
        time_low, time_high = bootstrap_mean_interval(times)
        solves = [t["median_solve_ms"] for t in trials if t.get("median_solve_ms")]
        unstable = sum(t.get("end_reason") == "simulation unstable" for t in trials)
        rows.append(
            {
                "course": course,
                "controller": controller,
                "model_iteration": iteration,
                "trials": len(trials),
                "successes": successes,
                "success_rate": successes / len(trials),
                "success_low": low,
                "success_high": high,
                "mean_time": float(np.mean(times)),
                "time_low": time_low,
                "time_high": time_high,
                "time_limit": float(max(t["time_limit"] for t in trials)),
                "mean_final_distance": float(
                    np.mean([t.get("final_distance_to_goal", math.nan) for t in trials])
                ),
                "median_solve_ms": float(np.median(solves)) if solves else None,
                "mean_wall_time": float(np.mean([t.get("wall_time", math.nan) for t in trials])),
                "settings": settings_label(trials[0]),
                "unstable": unstable,
            }
        )
    return rows


def cell_order(result: dict) -> tuple:
    """The sort key of ``result``'s Table I cell: course, controller, model iteration (in
    ``iteration_key`` order), MPPI settings."""
    return (
        result["course"],
        result["controller"],
        iteration_key(result_iteration(result)),
        settings_label(result),
    )


def completion_time(result: dict) -> float:
    """A trial's completion time (s) as Table I counts it: the limit for a failure."""
    return result["time"] if result["success"] else result["time_limit"]


def trial_rows(results: list[dict]) -> list[dict]:
    """One row per trial (``trials.csv``), in the order of ``table_rows`` then by seed: what
    a paired comparison of two rows on the same seeds needs, and what Table I's means hide.
    ``time`` is ``completion_time``, ``mode_counts`` the control periods per mode
    (``mode:count`` joined by ``;``)."""
    ordered = sorted(results, key=lambda r: (*cell_order(r), r["seed"]))
    return [
        {
            "course": r["course"],
            "controller": r["controller"],
            "model_iteration": result_iteration(r),
            "seed": r["seed"],
            "success": bool(r["success"]),
            "time": completion_time(r),
            "time_limit": r["time_limit"],
            "final_distance": r.get("final_distance_to_goal", math.nan),
            "end_reason": r.get("end_reason", ""),
            "median_solve_ms": r.get("median_solve_ms"),
            "wall_time": r.get("wall_time", math.nan),
            "stall_releases": r.get("stall_releases", 0),
            "mode_counts": ";".join(f"{k}:{v}" for k, v in sorted(r["mode_counts"].items())),
            "settings": settings_label(r),
        }
        for r in ordered
    ]


def settings_label(result: dict) -> str:
    """The MPPI settings a trial differs in from run to run (``-`` for A*, which has none)."""
    settings = result.get("mppi_settings")
    if not settings or result["controller"].startswith("astar"):
        return "-"
    recovery = settings.get("stall_time", 0.0)
    label = (
        f"{settings['samples']} samples, horizon {settings['horizon']:g} s, "
        f"clearance penalty {settings.get('clearance_penalty', 0.0):g}, "
        + (f"stall recovery {recovery:g} s" if recovery > 0 else "no stall recovery")
    )
    # The tight-spaces options, named only where they are on (results from before them
    # have none of these keys).
    extras = [
        f"{name} {settings[key]:g}{unit}"
        for key, name, unit, off in TIGHT_SPACES_LABELS
        if settings.get(key, off) != off
    ]
    heading_on = settings.get("heading_weight", 0.0) + settings.get("heading_terminal_weight", 0.0)
    if heading_on > 0 and settings.get("heading_measure", "cosine") != "cosine":
        extras.append(f"heading measured by the {settings['heading_measure']}")
    if heading_on > 0 and settings.get("heading_off_under_ceilings", False):
        extras.append("no heading terms under ceilings")
    elif (
        heading_on > 0
        and settings.get("heading_cosine_under_ceilings", False)
        and settings.get("heading_measure", "cosine") != "cosine"
    ):
        extras.append("heading measured by the cosine under ceilings")
    on_slopes = settings.get("heading_on_slopes", "same")
    if heading_on > 0 and on_slopes == "off":
        extras.append("no heading terms on slopes")
    if heading_on > 0 and settings.get("heading_measure", "cosine") != "cosine":
        if on_slopes == "cosine":
            extras.append("heading measured by the cosine on slopes")
        elif on_slopes == "cosine-uphill":
            extras.append("heading measured by the cosine up slopes")
        past = settings.get("heading_cosine_past_climbs", 0.0)
        if on_slopes in ("cosine", "cosine-uphill") and past > 0:
            extras.append(f"and {past:g} m past their tops")
    if settings.get("solve_iterations", 1) != 1:
        extras.append(
            f"{settings['solve_iterations']} iterations (noise anneal {settings['noise_anneal']:g})"
        )
    if result["controller"] in HYBRID_CONTROLLERS:  # options only the hybrid reads
        tolerance = settings.get("orientation_tolerance", ORIENTATION_TOLERANCE)
        if abs(tolerance - ORIENTATION_TOLERANCE) > 1e-9:
            extras.append(f"orientation tolerance {math.degrees(tolerance):g} degrees")
        if settings.get("corridor_width", 0.0) > 0:
            extras.append(f"corridor rolling below {settings['corridor_width']:g} m")
        if settings.get("near_goal_patience", 0.0) > 0:
            extras.append(f"near-goal patience {settings['near_goal_patience']:g} s")
        if settings.get("realign_tolerance", 0.0) > 0:
            degrees = math.degrees(settings["realign_tolerance"])
            extras.append(f"realign within {degrees:g} degrees after a release")
    if settings.get("primitive_proposals", False):
        extras.append("primitive proposals")
    if settings.get("switchbacks", False):
        extras.append("switchbacks")
    if settings.get("mppi_near_ceilings", False):
        extras.append("MPPI near ceilings")
    if settings.get("hill_rolling", False):
        roll_tolerance = settings.get("hill_roll_tolerance", HILL_ROLL_TOLERANCE)
        if abs(roll_tolerance - HILL_ROLL_TOLERANCE) > 1e-9:
            extras.append(f"hill rolling within {math.degrees(roll_tolerance):g} degrees")
        else:
            extras.append("hill rolling")
    if settings.get("bounds_as_walls", False):
        extras.append("bounds as walls")
    if settings.get("gaits", "bundled") != "bundled":
        # A bundled library's name, or a gait file's path: its file name is enough here.
        extras.append(f"{PurePath(str(settings['gaits'])).name} gaits")
    return ", ".join([label, *extras])


#: (result key, label, unit, value when off) of the options the label names only when on.
TIGHT_SPACES_LABELS = (
    ("body_weight", "body weight", "", 0.0),
    ("heading_weight", "heading weight", "", 0.0),
    ("heading_terminal_weight", "terminal heading weight", "", 0.0),
    ("footprint_radius", "footprint", " m", FOOTPRINT_RADIUS),
    ("noise_correlation", "noise correlation", "", 0.0),
    ("temperature", "temperature", " m", TEMPERATURE),
)
#: The hybrid's orientation tolerance (rad) in every run before it was an option.
ORIENTATION_TOLERANCE = math.radians(ORIENTATION_TOLERANCE_DEGREES)
#: Hill rolling's roll tolerance (rad) in every run before it was an option.
HILL_ROLL_TOLERANCE = math.radians(HILL_ROLL_TOLERANCE_DEGREES)


# The paper's row order within a course.
CONTROLLER_ORDER = (
    "astar-wavefront",
    "astar-reverse",
    "mppi",
    "hybrid",
    "oracle-mppi",
    "oracle-hybrid",
)
CONTROLLER_NAMES = {
    "astar-wavefront": "A* + grid wave-front heuristic",
    "astar-reverse": "A* + reverse motion primitive heuristic",
    "mppi": "MPPI only",
    "hybrid": "Hybrid MPPI",
    "oracle-mppi": "MuJoCo-oracle MPPI (not in the paper)",
    "oracle-hybrid": "MuJoCo-oracle hybrid MPPI (not in the paper)",
}


def controller_order_key(name: str) -> int:
    return CONTROLLER_ORDER.index(name) if name in CONTROLLER_ORDER else len(CONTROLLER_ORDER)


def markdown_table(rows: list[dict]) -> str:
    """Table I in the paper's layout: a row per course and controller, a column pair
    (success, mean time) per model iteration, each with its 95 % interval. The oracle uses
    no model: its one set of trials is shown in every column, marked *."""
    iterations = sorted(
        {r["model_iteration"] for r in rows if r["model_iteration"] != "oracle"},
        key=iteration_key,
    ) or ["oracle"]
    header = "| course / method | " + " | ".join(
        f"{label}: success % (95 % CI) | {label}: time s (95 % CI)" for label in iterations
    )
    lines = [header + " |", "|---|" + "---|---|" * len(iterations)]
    by_key = {(r["course"], r["controller"], r["settings"], r["model_iteration"]): r for r in rows}
    for course in sorted({r["course"] for r in rows}):
        lines.append(f"| **{course}** |" + " |" * (2 * len(iterations)))
        methods = sorted(
            {(r["controller"], r["settings"]) for r in rows if r["course"] == course},
            key=lambda method: (controller_order_key(method[0]), method[1]),
        )
        for controller, settings in methods:
            cells = []
            for label in iterations:
                row = by_key.get((course, controller, settings, label))
                mark = ""
                if row is None and controller in ORACLE_CONTROLLERS:
                    row, mark = by_key.get((course, controller, settings, "oracle")), "*"
                if row is None:
                    cells += ["-", "-"]
                    continue
                cells.append(
                    f"{100 * row['success_rate']:.0f}{mark} ({100 * row['success_low']:.0f}-"
                    f"{100 * row['success_high']:.0f}), n={row['trials']}"
                )
                cells.append(
                    f"{row['mean_time']:.0f}{mark} ({row['time_low']:.0f}-{row['time_high']:.0f})"
                )
            name = CONTROLLER_NAMES.get(controller, controller)
            if sum(method[0] == controller for method in methods) > 1:
                name += f" ({settings})"  # one controller under several settings
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def details_table(rows: list[dict]) -> str:
    """Every cell with what the paper's table leaves out: final distance, solve time, wall time."""
    lines = [
        "| course | controller | model | trials | success | mean time, s | time limit, s "
        "| mean final distance to goal, m | median ms per solve | wall time per trial, s "
        "| MPPI settings | simulation unstable |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        solve = f"{row['median_solve_ms']:.0f}" if row["median_solve_ms"] else "-"
        lines.append(
            f"| {row['course']} | {row['controller']} | {row['model_iteration']} | "
            f"{row['trials']} | {row['successes']} | {row['mean_time']:.0f} | "
            f"{row['time_limit']:.0f} | {row['mean_final_distance']:.2f} | {solve} | "
            f"{row['mean_wall_time']:.0f} | {row['settings']} | {row.get('unstable', 0)} |"
        )
    return "\n".join(lines) + "\n"


def collect_results(run: Path, damaged: list[Path] | None = None) -> list[dict]:
    """Every readable trial result of an experiment run folder; the paths of damaged ones
    (truncated by a crash) are added to ``damaged`` when given, and left out."""
    from tensegrity_mpc.io import read_json_record

    results = []
    for path in sorted(run.glob("trials/*/*/*/trial-*/result.json")):
        result = read_json_record(path)
        if result is None:
            if damaged is not None:
                damaged.append(path)
            continue
        results.append(result)
    return results
