"""Drawing a cost map (metres to the goal) under a course seen from above."""

from __future__ import annotations

import numpy as np

from tensegrity_mpc.control.costmap import CostMap


def draw_cost_map(cost_map: CostMap, axes, figure, alpha: float = 0.6) -> None:
    """The wavefront values as an image on matplotlib ``axes``, with a colour bar."""
    ny, nx = cost_map.shape
    extent = (
        cost_map.origin[0] - cost_map.resolution / 2,
        cost_map.origin[0] + (nx - 0.5) * cost_map.resolution,
        cost_map.origin[1] - cost_map.resolution / 2,
        cost_map.origin[1] + (ny - 0.5) * cost_map.resolution,
    )
    shown = np.ma.masked_invalid(cost_map.values)
    image = axes.imshow(shown, origin="lower", extent=extent, cmap="viridis", alpha=alpha)
    figure.colorbar(image, ax=axes, label="wavefront cost to go (m)")
