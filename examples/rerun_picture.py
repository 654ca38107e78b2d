"""Draw a picture from a ``navigate --rerun`` recording without the Rerun viewer.

Reads the ``.rrd`` back with Rerun's Python API (``rerun.chunk.RrdReader``) and draws, at
the solve nearest ``--time`` s (default: the middle of the episode), the course from
above with the CoM path, the robot's rods and the planner's candidates coloured by weight
(the best green), beside the cable tensions and commands over the whole episode. For a
machine where the viewer cannot run (no display here).

    .venv/bin/python examples/rerun_picture.py runs/nav/episode.rrd --out picture.png
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from rerun.chunk import RrdReader

from tensegrity_mpc.io import atomic_output_path


def read(path: Path) -> dict[str, list[tuple[float, dict]]]:
    """Every logged row by entity: ``(sim_time s or nan when static, {column: value})``."""
    rows: dict[str, list[tuple[float, dict]]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "sim_time" in names:  # a duration: nanoseconds as integers
            times = [None if t is None else t / 1e9 for t in _nanoseconds(batch)]
        else:
            times = [None] * chunk.num_rows
        columns = {name: batch.column(name).to_pylist() for name in names if ":" in name}
        for index in range(chunk.num_rows):
            seconds = np.nan if times[index] is None else times[index]
            values = {name: column[index] for name, column in columns.items()}
            rows[chunk.entity_path].append((seconds, values))
    for entries in rows.values():
        entries.sort(key=lambda entry: -1.0 if np.isnan(entry[0]) else entry[0])
    return rows


def _nanoseconds(batch) -> list[int | None]:
    import pyarrow

    return batch.column("sim_time").cast(pyarrow.int64()).to_pylist()


def latest(
    entries: list[tuple[float, dict]], time: float, key: str = "LineStrips3D:strips"
) -> dict | None:
    """The last row at or before ``time`` that has ``key`` (a ``Clear`` has none)."""
    before = [
        values
        for t, values in entries
        if (np.isnan(t) or t <= time + 1e-9) and values.get(key) is not None
    ]
    return before[-1] if before else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--time", type=float, default=None, help="s (default: the middle)")
    args = parser.parse_args()
    rows = read(args.recording)
    solves = [
        t
        for t, values in rows["/planner/candidates"]
        if not np.isnan(t) and values.get("LineStrips3D:strips") is not None
    ]
    end = max(t for t, _ in rows["/robot/rods"])
    wanted = end / 2 if args.time is None else args.time
    time = min(solves, key=lambda t: abs(t - wanted)) if solves else wanted

    figure = plt.figure(figsize=(13, 6))
    top = figure.add_subplot(1, 2, 1)
    boxes = latest(rows["/course/boxes"], time, "Boxes3D:centers") or {}
    for centre, half, label in zip(
        boxes.get("Boxes3D:centers", []),
        boxes.get("Boxes3D:half_sizes", []),
        boxes.get("Boxes3D:labels", []),
        strict=False,
    ):
        top.add_patch(
            plt.Rectangle(
                (centre[0] - half[0], centre[1] - half[1]), 2 * half[0], 2 * half[1],
                color="tab:brown", alpha=0.5, label=None,
            )
        )  # fmt: skip
        top.annotate(label, (centre[0], centre[1]), fontsize=7, ha="center")
    goal = latest(rows["/course/goal"], time)
    if goal:
        ring = np.array(goal["LineStrips3D:strips"][0])
        top.plot(ring[:, 0], ring[:, 1], color="tab:green", label="goal")
    path = latest(rows["/robot/com_path"], time)
    if path:
        points = np.array(path["LineStrips3D:strips"][0])
        top.plot(points[:, 0], points[:, 1], color="tab:red", lw=1, label="CoM path")
    rods = latest(rows["/robot/rods"], time)
    if rods:
        for rod in rods["LineStrips3D:strips"]:
            rod = np.array(rod)
            top.plot(rod[:, 0], rod[:, 1], color="black", lw=2)
    candidates = latest(rows["/planner/candidates"], time)
    if candidates and rods:
        # The candidates' 2 s paths span centimetres: drawn in a zoomed inset.
        centre = np.array(rods["LineStrips3D:strips"]).reshape(-1, 3).mean(axis=0)
        zoom = top.inset_axes([0.58, 0.04, 0.4, 0.4])
        for rod in rods["LineStrips3D:strips"]:
            rod = np.array(rod)
            zoom.plot(rod[:, 0], rod[:, 1], color="black", lw=2)
        for strip, colour in zip(
            candidates["LineStrips3D:strips"], candidates["LineStrips3D:colors"], strict=True
        ):
            strip = np.array(strip)
            rgba = [(colour >> shift & 255) / 255 for shift in (24, 16, 8, 0)]
            zoom.plot(strip[:, 0], strip[:, 1], color=rgba, lw=1.2)
        best = np.array(latest(rows["/planner/best"], time)["LineStrips3D:strips"][0])
        zoom.plot(best[:, 0], best[:, 1], color="tab:green", lw=2.5)
        zoom.plot([], [], color="tab:green", lw=2.5, label="best candidate")
        zoom.set_xlim(centre[0] - 0.25, centre[0] + 0.25)
        zoom.set_ylim(centre[1] - 0.25, centre[1] + 0.25)
        zoom.set_aspect("equal")
        zoom.set_title("candidates (by weight)", fontsize=8)
        zoom.tick_params(labelsize=6)
        top.indicate_inset_zoom(zoom, edgecolor="gray")
    mode = latest(rows["/planner/mode"], time, "TextLog:text")
    text = mode["TextLog:text"] if mode else "-"
    text = text[0] if isinstance(text, list) else text
    top.set_title(f"{args.recording.name} at {time:.1f} s (mode {text})")
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.legend(loc="best", fontsize=8)

    for position, (group, unit) in enumerate((("tensions", "N"), ("commands", "command"))):
        axes = figure.add_subplot(2, 2, 2 + 2 * position)
        for k in range(9):
            entries = rows.get(f"/plots/{group}/cable_{k}")
            if not entries:
                continue
            times = [t for t, _ in entries]
            values = [v["Scalars:scalars"][0] for _, v in entries]
            axes.plot(times, values, lw=0.8, label=f"cable {k}")
        axes.axvline(time, color="black", lw=0.8)
        axes.set_ylabel(f"{group} ({unit})")
        if position == 1:
            axes.set_xlabel("sim_time (s)")
        axes.legend(fontsize=6, ncol=3, loc="upper right")
    figure.tight_layout()
    with atomic_output_path(args.out) as temporary:
        figure.savefig(temporary, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
