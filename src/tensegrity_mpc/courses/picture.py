"""A top-down picture of a course: bounds, boxes by kind, start pose and goal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from tensegrity_mpc.courses.schema import Course
from tensegrity_mpc.io import atomic_output_path

BOX_FACE_COLORS = {"wall": "#8c735f", "ramp": "#8fb08f", "ceiling": "#9b7fb5", "floor": "#b5b5b5"}


WALKABLE_KINDS = ("floor", "ramp")


def draw_course(course: Course, axes, over_cost_map: bool = False) -> None:
    """Draw ``course`` seen from above on matplotlib ``axes`` (metres). ``over_cost_map``
    outlines floors and ramps instead of filling them, so a cost map drawn under the
    course stays visible where the robot can walk."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    xmin, xmax, ymin, ymax = course.bounds
    field = course.heightfield()
    if field is not None:
        # The terrain's heights: shaded (with a colour bar) on a plain picture, contour
        # lines over a cost map (which has its own colours).
        x0, x1, y0, y1 = field.extent
        if over_cost_map:
            x = np.linspace(x0, x1, field.shape[1])
            y = np.linspace(y0, y1, field.shape[0])
            axes.contour(x, y, field.heights, levels=8, colors="0.25", linewidths=0.5)
        else:
            image = axes.imshow(
                field.heights,
                extent=(x0, x1, y0, y1),
                origin="lower",
                cmap="terrain",
                interpolation="bilinear",
            )
            axes.figure.colorbar(
                image,
                ax=axes,
                label="terrain height (m)",
                location="bottom",
                fraction=0.05,
                pad=0.15,
            )
    axes.add_patch(
        Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, ls="--", color="0.3")
    )
    seen_kinds = set()
    # Floors and ramps first, so walls and ceilings stay visible on top of them.
    order = {"floor": 0, "ramp": 1, "wall": 2, "ceiling": 3}
    for box in sorted(course.boxes, key=lambda b: order[b.kind]):
        corners = box.footprint_corners()
        hull = corners[ConvexHull(corners).vertices]
        label = box.kind if box.kind not in seen_kinds else None
        seen_kinds.add(box.kind)
        alpha = 0.45 if box.kind == "ceiling" else 0.9
        outline = over_cost_map and box.kind in WALKABLE_KINDS
        axes.add_patch(
            Polygon(
                hull,
                closed=True,
                fill=not outline,
                lw=2.0 if outline else 1.0,
                color=BOX_FACE_COLORS[box.kind],
                alpha=alpha,
                label=label,
            )
        )
    start = course.start
    axes.arrow(
        start.x,
        start.y,
        0.3 * np.cos(start.heading),
        0.3 * np.sin(start.heading),
        width=0.03,
        color="tab:blue",
        length_includes_head=True,
        label="start, heading",
    )
    goal = course.goal
    axes.add_patch(
        Circle((goal.x, goal.y), goal.radius, color="tab:green", alpha=0.4, label="goal")
    )
    axes.set_xlim(xmin - 0.2, xmax + 0.2)
    axes.set_ylim(ymin - 0.2, ymax + 0.2)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(course.name)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")


def save_course_picture(course: Course, path: Path) -> Path:
    """Write a top-down PNG of ``course`` to ``path`` atomically and return the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xmin, xmax, ymin, ymax = course.bounds
    width = 8.5
    height = max(3.0, width * (ymax - ymin + 0.4) / (xmax - xmin + 0.4) + 0.8)
    figure, axes = plt.subplots(figsize=(width, height), dpi=120)
    try:
        draw_course(course, axes)
        figure.tight_layout()
        with atomic_output_path(path) as temporary:
            figure.savefig(temporary, format="png")
    finally:
        plt.close(figure)
    return Path(path)
