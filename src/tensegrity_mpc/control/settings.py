"""The MPPI controllers' settings, and the four of them that users set.

``MPPISettings`` is every number the navigation MPPI runs with. ``MPPIOptions`` is the
part users choose (samples, horizon, clearance penalty, stall recovery), declared here
once as a pydantic model: the command line, experiment files (its field names), loop
files and dataset manifests (the same fields with an ``mppi_`` prefix, see
``prefixed_mppi_options``) all validate them through it. A leaf module: it imports
nothing of the project, so that a dataset manifest can use it without loading a
controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model

KNOT = 0.5  # s, controls are piecewise constant over knots (the prior work's timing)
HORIZON_MAX = 30.0  # s: far beyond any horizon that plans well (2-6 s), still a bound
SAMPLES_MAX = 65536  # MPPI samples: 512 x 2 s already takes seconds per solve here


def whole_knots(horizon: float, knot: float = KNOT) -> float:
    """``horizon`` (s) if it is a positive whole number of ``knot`` s, else ``ValueError``."""
    if not math.isfinite(horizon) or not math.isfinite(knot) or knot <= 0:
        raise ValueError(f"horizon {horizon:g} s is not a whole number of {knot:g} s knots")
    knots = round(horizon / knot)
    if knots < 1 or abs(knots * knot - horizon) > 1e-9:
        raise ValueError(f"horizon {horizon:g} s is not a whole number of {knot:g} s knots")
    return horizon


@dataclass(frozen=True)
class MPPISettings:
    """The MPPI settings used for navigation (defaults follow the earlier work's timing)."""

    horizon: float = 2.0  # s
    knot: float = KNOT  # s, controls are piecewise constant over knots
    execute: float = 0.5  # s executed before re-planning
    samples: int = 128
    temperature: float = 0.005  # m, the paper's beta
    noise_sigma: float = 1.0  # exploration saturates the motors: found in simulation
    control_cost_weight: float = 0.0
    terminal_weight: float = 1.0
    goal_bonus: float = 1.0  # m
    cost_map_resolution: float = 0.02  # m
    clearance_penalty: float = 0.0  # wavefront step weight near walls (see control.costmap)
    # Stall recovery (not in the paper; 0 = off): after ``stall_time`` s of MPPI control in
    # which the CoM stays within ``stall_distance`` of where it is now, every cable is reeled
    # out for ``release_time`` s and the warm start is forgotten. Measured: greedy plans can
    # squash the robot flat (CoM 2-3 cm up instead of 8), a pose from which no 2 s plan
    # looks better than any other; reeling out stands it up again in about 1 s.
    stall_time: float = 0.0  # s
    stall_distance: float = 0.05  # m
    release_time: float = 2.0  # s

    def __post_init__(self) -> None:
        whole_knots(self.horizon, self.knot)

    @classmethod
    def from_options(
        cls, samples: int, horizon: float, clearance_penalty: float, stall_recovery: float
    ) -> MPPISettings:
        """The settings from the four that users set (command line, experiment and loop
        files, dataset manifests), the rest at their defaults; ``ValueError`` on a horizon
        that is not whole knots. ``stall_recovery`` (s) is ``stall_time``; 0 turns it off."""
        return cls(
            samples=samples,
            horizon=horizon,
            clearance_penalty=clearance_penalty,
            stall_time=stall_recovery,
        )


class MPPIOptions(BaseModel):
    """The MPPI settings users choose; the defaults are the paper's."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    samples: int = Field(128, ge=1, le=SAMPLES_MAX, description="MPPI samples")
    horizon: Annotated[float, AfterValidator(whole_knots)] = Field(
        2.0,
        gt=0.0,
        le=HORIZON_MAX,
        description="s, MPPI planning horizon, whole 0.5 s knots (the paper: 2 s)",
    )
    clearance_penalty: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="cost-map weight keeping MPPI paths off walls (0: the paper's)",
    )
    stall_recovery: float = Field(
        0.0,
        ge=0.0,
        le=86400.0,
        description="s of MPPI without progress before cables are released (0: off)",
    )

    def settings(self) -> MPPISettings:
        """The full settings: these four, the rest at their defaults."""
        return MPPISettings.from_options(
            self.samples, self.horizon, self.clearance_penalty, self.stall_recovery
        )


MPPI_OPTION_NAMES = tuple(MPPIOptions.model_fields)


def prefixed_mppi_options(prefix: str) -> type[BaseModel]:
    """A pydantic base model with ``MPPIOptions``' fields renamed ``PREFIX + name`` (same
    types, bounds, validators and defaults) and a method ``mppi_options()`` that returns
    them as ``MPPIOptions``: for files that keep the options among other keys."""

    def mppi_options(self) -> MPPIOptions:
        return MPPIOptions(**{name: getattr(self, prefix + name) for name in MPPI_OPTION_NAMES})

    fields = {
        prefix + name: (field.annotation, field) for name, field in MPPIOptions.model_fields.items()
    }
    base = create_model(
        f"Prefixed{prefix.title()}MPPIOptions",
        __config__=ConfigDict(allow_inf_nan=False),
        **fields,
    )
    base.mppi_options = mppi_options
    return base
