"""One episode over time: ``diagnostics.png`` beside a ``navigate`` run's ``result.json``.

Four panels against simulated time, with the control mode shaded behind them: the
distance to the goal, the heading, the CoM's height, and, at every planned decision, how
far the CoM ended up from where the chosen plan's best candidate predicted it, beside that
candidate's cost by term.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tensegrity_mpc.io import atomic_output_path

MODE_COLOURS = {
    "mppi": "#dfe9f7",
    "oracle-mppi": "#dfe9f7",
    "cw": "#f7e3d0",
    "ccw": "#f7ecd0",
    "release": "#f4d4d4",
    "roll_forward": "#dcefdc",
    "roll_backward": "#dcefdc",
}


def mode_spans(modes: list[str], period: float) -> list[tuple[float, float, str]]:
    """``(start s, end s, mode)`` of every run of one mode in the per-step ``modes``."""
    spans, start = [], 0
    for index in range(1, len(modes) + 1):
        if index == len(modes) or modes[index] != modes[start]:
            spans.append((start * period, index * period, modes[start]))
            start = index
    return spans


def plot_diagnostics(
    result: dict, modes: list[str], period: float, goal: np.ndarray, out: Path
) -> None:
    """Write the episode's diagnostics picture (PNG, atomically): ``result`` as
    ``navigate`` writes it, ``modes`` per control period of ``period`` s, ``goal`` (x, y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = np.asarray(result["path"])
    decisions = result.get("decisions", [])
    goal_time = np.arange(len(path)) * result["time"] / max(1, len(path) - 1)
    figure, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True, dpi=100)
    for axis in axes:
        for start, end, mode in mode_spans(modes, period):
            axis.axvspan(start, end, color=MODE_COLOURS.get(mode, "#eeeeee"), lw=0)
    axes[0].plot(goal_time, np.linalg.norm(path - np.asarray(goal), axis=1), color="tab:red")
    axes[0].set_ylabel("to goal (m)")
    from matplotlib.patches import Patch

    shown = sorted({mode for mode in modes if mode in MODE_COLOURS})
    axes[0].legend(
        handles=[Patch(color=MODE_COLOURS[mode], label=mode) for mode in shown],
        loc="upper right",
        fontsize="small",
        title="mode",
    )
    times = [entry["time"] for entry in decisions]
    axes[1].plot(times, np.degrees([entry["heading"] for entry in decisions]), ".", ms=3)
    axes[1].set_ylabel("heading (deg)")
    axes[2].plot(times, [entry["com"][2] for entry in decisions], ".", ms=3, color="tab:green")
    axes[2].set_ylabel("CoM height (m)")
    errors = [(e["time"], e["prediction_error"]) for e in decisions if e.get("prediction_error")]
    if errors:
        axes[3].plot(*zip(*errors, strict=True), ".", ms=4, color="tab:purple", label="error")
    axes[3].set_ylabel("predicted vs\nreached (m)")
    costs = [(e["time"], e["costs"]) for e in decisions if e.get("costs")]
    if costs:
        twin = axes[3].twinx()
        for name in ("running", "terminal"):
            twin.plot([t for t, _ in costs], [c[name] for _, c in costs], lw=1, label=name)
        twin.set_ylabel("best plan cost (m)")
        twin.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    outcome = "success" if result["success"] else result["end_reason"]
    axes[0].set_title(
        f"{result['course']}, {result['controller']}, seed {result['seed']}: {outcome}"
    )
    figure.tight_layout()
    with atomic_output_path(out) as temporary:
        figure.savefig(temporary, format="png")
    plt.close(figure)
