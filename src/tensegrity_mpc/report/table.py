"""Table I: success rate and mean completion time per course and controller, with 95 %
confidence intervals (Wilson for rates, percentile bootstrap for mean times).

As in the paper, a failed trial counts with the course's time limit in the mean time.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

Z95 = 1.959963984540054
BOOTSTRAP_SAMPLES = 2000


def wilson_interval(successes: int, trials: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_mean_interval(values: list[float], seed: int = 0) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the mean."""
    data = np.asarray(values, dtype=float)
    if len(data) == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = rng.choice(data, size=(BOOTSTRAP_SAMPLES, len(data)), replace=True).mean(axis=1)
    return (float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5)))


def table_rows(results: list[dict]) -> list[dict]:
    """One row per (course, controller) with counts, rates, times and intervals."""
    cells: dict[tuple[str, str], list[dict]] = {}
    for result in results:
        cells.setdefault((result["course"], result["controller"]), []).append(result)
    rows = []
    for (course, controller), trials in sorted(cells.items()):
        successes = sum(bool(t["success"]) for t in trials)
        times = [t["time"] if t["success"] else t["time_limit"] for t in trials]
        low, high = wilson_interval(successes, len(trials))
        time_low, time_high = bootstrap_mean_interval(times)
        rows.append(
            {
                "course": course,
                "controller": controller,
                "trials": len(trials),
                "successes": successes,
                "success_rate": successes / len(trials),
                "success_low": low,
                "success_high": high,
                "mean_final_distance": float(
                    np.mean([t.get("final_distance_to_goal", math.nan) for t in trials])
                ),
                "mean_time": float(np.mean(times)),
                "time_low": time_low,
                "time_high": time_high,
                "median_solve_ms": float(
                    np.median([t["median_solve_ms"] for t in trials if t.get("median_solve_ms")])
                )
                if any(t.get("median_solve_ms") for t in trials)
                else None,
            }
        )
    return rows


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| course | controller | trials | success (95 % CI) | mean time, s (95 % CI) "
        "| mean final distance to goal, m |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['course']} | {row['controller']} | {row['trials']} | "
            f"{100 * row['success_rate']:.0f} % ({100 * row['success_low']:.0f}-"
            f"{100 * row['success_high']:.0f}) | {row['mean_time']:.0f} "
            f"({row['time_low']:.0f}-{row['time_high']:.0f}) | {row['mean_final_distance']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def collect_results(run: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(run.glob("trials/*/*/trial-*/result.json"))]
