"""The MPPI controllers' settings, the part of them that users set, and the presets.

``MPPISettings`` is every number the navigation MPPI runs with. ``MPPIOptions`` is the
part users choose (samples, horizon, clearance penalty, stall recovery, body and heading
weights, footprint radius, noise correlation, temperature, iterations and their noise
anneal, primitive proposals, the hybrid's orientation tolerance and corridor width),
declared here once as a pydantic model: the command line, experiment files (its field
names), loop files and dataset manifests (the same fields with an ``mppi_`` prefix, see
``prefixed_mppi_options``) all validate them through it. Options left out take their
value from a **preset** (``PRESETS``): ``tuned``, the best settings measured (the
default), ``paper``, the paper's (and this project's settings before the tight-spaces
work), so that ``preset = "paper"`` reproduces Table I's paper rows, ``turning``, tuned
with what makes MPPI alone turn, ``gentle``, turning with a heading-aware cost-to-go (MPPI
alone's default), or ``hill``, tuned with what climbs rough hills. A leaf module: it
imports nothing of the project, so that a dataset manifest can use it without loading a
controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model, model_validator

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.primitives.gaits import load_gait_library

KNOT = 0.5  # s, controls are piecewise constant over knots (the prior work's timing)
HORIZON_MAX = 30.0  # s: far beyond any horizon that plans well (2-6 s), still a bound
ITERATIONS_MAX = 16  # MPPI rounds per solve: each costs a full rollout of every sample
SAMPLES_MAX = 65536  # MPPI samples: 512 x 2 s already takes seconds per solve here
#: Algorithm 1's orientation tolerance alpha (degrees, as users write it): the paper leaves
#: it to the user; 45 is this project's.
ORIENTATION_TOLERANCE_DEGREES = 45.0
#: In a corridor the hybrid's roll primitive rolls only while the heading is within this
#: (degrees) of the descent (either way): the rolls turn the robot counter-clockwise (20-34
#: degrees in 30 s up the narrow passage, benchmarks/roll_in_passage.py), so past it MPPI
#: and the turns (beyond ``alpha``) realign it.
CORRIDOR_ROLL_TOLERANCE_DEGREES = 25.0
#: Hill rolling's roll tolerance by default (degrees, as users write it): the corridor's,
#: where hill rolling came from (``hill_roll_tolerance``; the hill preset's is 70).
HILL_ROLL_TOLERANCE_DEGREES = CORRIDOR_ROLL_TOLERANCE_DEGREES
#: MPPI's temperature (m of cost; the paper's beta): the importance weights are
#: ``exp(-(S - min S) / temperature)``; the value of the earlier work's controller.
TEMPERATURE = 0.005
#: Footprint radius (m) by which walls are inflated on the wavefront cost map: half the
#: robot's resting width along its axis (0.325 m, see ``sim.rest_poses.resting_dimensions``),
#: so that a robot whose CoM is on a free cell does not overlap a wall when its axis is
#: across it. The paper's map; with the body term on, a smaller radius leaves the CoM a
#: wider strip and the end caps' own distances keep the body off the walls.
FOOTPRINT_RADIUS = 0.16
#: Candidates the primitive proposals take per solve with the bundled gaits (four
#: primitives from each of their two phases; ``control.proposals``, a test checks it):
#: MPPI needs more samples than this to keep its nominal and any noise at all.
PRIMITIVE_PROPOSAL_COUNT = 8
#: How the heading terms measure the misalignment with the descent
#: (``control.body.misalignment``): ``cosine`` (``1 - |cos|``, flat near 0: a 24 degree
#: error costs 0.09) or ``angle`` (the angle itself over 90 degrees, as a turn's time
#: grows with it: 24 degrees cost 0.27).
HeadingMeasure = Literal["cosine", "angle"]
#: What the heading terms do where the ground slopes (``MPPISettings.heading_on_slopes``):
#: the ``same`` as elsewhere, the ``cosine`` measure on every slope, the cosine only where
#: the cost map's descent climbs the slope (``cosine-uphill``), or ``off``.
HeadingOnSlopes = Literal["same", "cosine", "cosine-uphill", "off"]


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
    temperature: float = TEMPERATURE  # m, the paper's beta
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
    # The tight-spaces terms (not in the paper; 0 = off), see ``control.cost``.
    body_weight: float = 0.0  # m of cost per m of end-cap penetration into walls and ceilings
    heading_weight: float = 0.0  # m of cost for rolling across the wavefront's descent
    # How the heading term measures the misalignment: "cosine" (1 - |cos|) or "angle"
    # (the angle over 90 degrees), control.body.misalignment.
    heading_measure: HeadingMeasure = "cosine"
    # m of cost per unit of that misalignment at the plan's last step (0 = off).
    heading_terminal_weight: float = 0.0
    # Both heading terms are 0 at the steps whose CoM lies within footprint_radius of a
    # ceiling's footprint: squeezing under one flattens the body, whose rod axes then
    # swing without the robot turning (control.cost.NavigationCost.heading_terms).
    heading_off_under_ceilings: bool = False
    # At those steps the misalignment is 1 - |cos| whatever heading_measure (flat near 0:
    # the swings of a squeezed body cost little, a robot across the descent still pays);
    # heading_off_under_ceilings wins where both are set.
    heading_cosine_under_ceilings: bool = False
    # At the steps whose CoM lies where the ground slopes more than costmap.HILL_ROLL_GRADE
    # (CostMap.sloping_mask): "same" as elsewhere, "cosine" (the misalignment is 1 - |cos|
    # there, flat near 0, whatever heading_measure), "cosine-uphill" (the same, only where
    # the cost map's descent leads up the slope: CostMap.climbing_mask) or "off" (both
    # terms 0 there, more than footprint_radius from the slope's edge). A roll up a slope
    # gains a few centimetres per plan, less than the angle measure charges for its wobble;
    # down a slope a turn is what the angle measure is for (the 3D course's final wall).
    heading_on_slopes: HeadingOnSlopes = "same"
    # m: with heading_on_slopes "cosine" or "cosine-uphill", the cosine also measures the
    # misalignment on the level ground within this distance past the top of a climb
    # (CostMap.beyond_climbs_mask), so the measure does not change at a ramp's lip (0 = off).
    heading_cosine_past_climbs: float = 0.0
    footprint_radius: float = FOOTPRINT_RADIUS  # m, walls' inflation on the cost map
    noise_correlation: float = 0.0  # correlation of successive knots' exploration noise
    # Annealed refinement (control.mppi; not in the paper): rounds of sample-roll-out-update
    # per solve, each further round's noise std the previous one's times noise_anneal.
    solve_iterations: int = 1
    noise_anneal: float = 0.5
    # The primitives' cable patterns among the candidates (control.proposals; not in the
    # paper): MPPI that can turn by itself.
    primitive_proposals: bool = False
    # Hybrid only: Algorithm 1's orientation tolerance alpha (rad): MPPI decides while the
    # rolling direction (either way) is within it of the cost map's descent, a turning
    # primitive beyond it. The paper leaves it to the user; 45 degrees is this project's.
    orientation_tolerance: float = math.radians(ORIENTATION_TOLERANCE_DEGREES)
    # Hybrid only (not in the paper; 0 = off): below this free width (m) across the cost
    # map's descent, the roll primitive rolls along the descent instead of MPPI.
    corridor_width: float = 0.0
    # Hybrid only (not in the paper; 0 = off): near the goal MPPI decides only while the
    # distance to the goal falls (5 cm within this many s); then Algorithm 1's turns too.
    near_goal_patience: float = 0.0  # s
    # Hybrid only (not in the paper; 0 = off): after a stall release, the next decision
    # takes Algorithm 1's switch with this tolerance (rad) instead of orientation_tolerance.
    realign_tolerance: float = 0.0
    # Hybrid only (not in the paper): climb hills too steep head-on slanting
    # (control.costmap.CostMap.switchback_direction); no effect on level ground.
    switchbacks: bool = False
    # Hybrid only (not in the paper): MPPI decides within the hybrid's radius of a ceiling's
    # footprint, where no turn primitive is started (docs/results/contact_weighting).
    mppi_near_ceilings: bool = False
    # Hybrid only (not in the paper): up ground steeper than costmap.HILL_ROLL_GRADE the
    # roll primitive rolls instead of MPPI, as in a corridor (with the hill gaits).
    hill_rolling: bool = False
    # Hybrid only, with hill_rolling: up a hill the roll primitive rolls while the heading
    # (either way) is within this (rad) of the cost map's descent; MPPI decides between it
    # and orientation_tolerance.
    hill_roll_tolerance: float = math.radians(HILL_ROLL_TOLERANCE_DEGREES)
    # Not in the paper: the course bounds count as walls on the cost map (blocked within
    # footprint_radius, the clearance penalty beside them), so its descent turns back
    # from the edge of the course instead of running along it (control.costmap).
    bounds_as_walls: bool = False
    # The gaits the primitives play (hybrid turns and corridor rolls, MPPI's primitive
    # proposals): a bundled library's name (``primitives.gaits.BUNDLED_GAITS``) or a gait
    # TOML file's path.
    gaits: str = "bundled"
    preset: str = "paper"  # the preset the user options started from (a record only)

    def __post_init__(self) -> None:
        whole_knots(self.horizon, self.knot)


#: The option values of each preset. ``paper``: the paper's MPPI (2 s horizon, 128
#: samples, plain wavefront); every setting this project ran before the tight-spaces
#: work. ``tuned``: the best measured (docs/results/tight_spaces/README.md).
PRESETS: dict[str, dict[str, float | bool | str]] = {
    "paper": {
        "samples": 128,
        "horizon": 2.0,
        "clearance_penalty": 0.0,
        "stall_recovery": 0.0,
        "body_weight": 0.0,
        "heading_weight": 0.0,
        "heading_measure": "cosine",
        "heading_terminal_weight": 0.0,
        "heading_off_under_ceilings": False,
        "heading_cosine_under_ceilings": False,
        "heading_on_slopes": "same",
        "heading_cosine_past_climbs": 0.0,
        "footprint_radius": FOOTPRINT_RADIUS,
        "noise_correlation": 0.0,
        "temperature": TEMPERATURE,
        "solve_iterations": 1,
        "noise_anneal": 0.5,  # no effect with one iteration
        "primitive_proposals": False,
        "orientation_tolerance": ORIENTATION_TOLERANCE_DEGREES,
        "corridor_width": 0.0,
        "near_goal_patience": 0.0,
        "realign_tolerance": 0.0,
        "switchbacks": False,
        "mppi_near_ceilings": False,
        "hill_rolling": False,
        "hill_roll_tolerance": HILL_ROLL_TOLERANCE_DEGREES,
        "bounds_as_walls": False,
        "gaits": "bundled",
    },
}
# The tuned preset differs from the paper's only where a measurement says it should:
# clearance penalty and stall recovery (docs/results/full_limits, tight_spaces), corridor
# rolling below 0.45 m (narrow_passage at 400 s, seeds 0-19: 20 of 20, 10 of 20 without
# it; no other bundled course has a corridor that narrow, so nothing else changes there:
# docs/results/tight_spaces/README.md, section 7), near-goal patience of 20 s (of
# the 55 recorded episodes of the tuned cells it changes the 3 that waited near the goal
# longer: incline, seed 4, from 0.56 m short to the goal in 452 s; flat_obstacles, seed
# 4, 1038 -> 291 s: section 9).
PRESETS["tuned"] = {
    **PRESETS["paper"],
    "clearance_penalty": 2.0,
    "stall_recovery": 20.0,
    "corridor_width": 0.45,
    "near_goal_patience": 20.0,
}
#: ``turning``: tuned, plus what made MPPI alone turn (docs/results/turning/README.md): the
#: primitives' patterns among the candidates, the heading term, a 4 s horizon (a turn
#: takes 5-6 s; at 2 s MPPI sees only its first half, whose heading it partly undoes);
#: and no stall recovery, whose cable release is a command MPPI did not choose: with this
#: preset every executed command comes out of MPPI's weighted update.
PRESETS["turning"] = {
    **PRESETS["tuned"],
    "primitive_proposals": True,
    "heading_weight": 1.0,
    "horizon": 4.0,
    "stall_recovery": 0.0,
}
#: ``gentle``: turning, plus a heading-aware cost-to-go (the misalignment measured by the
#: angle, 0.5 of it at the plan's last step), measured by the gentler cosine where the body
#: climbs or squeezes (up slopes and 0.3 m past their tops, under ceilings). MPPI alone
#: with session 9's bundled model, on the same machine: the incline 10 of 10 (turning 9
#: of 10, without the cosine past the top 7 of 10); the held-out 3D course 9 of 10 at
#: seeds 0-9 (without it 8 of 8 at seeds 0-7, turning 2 of 6); flat_obstacles 10 of 10
#: at 1.06 x the hybrid's time
#: (docs/results/turning/README.md); with session 23's, 10 of 10 on flat_obstacles, the
#: incline, narrow_passage and the 3D course, 18 of 20 under the low clearance
#: (docs/results/oracle_data/README.md). The default of MPPI alone.
PRESETS["gentle"] = {
    **PRESETS["turning"],
    "heading_measure": "angle",
    "heading_terminal_weight": 0.5,
    "heading_on_slopes": "cosine-uphill",
    "heading_cosine_under_ceilings": True,
    "heading_cosine_past_climbs": 0.3,
}
#: ``hill``: tuned, plus what climbs rough hills (docs/results/rough_terrain/README.md):
#: up ground steeper than 3 degrees the roll primitive climbs, with gaits searched on a
#: bumpy 9 degree hill whose rolls keep their heading, at up to 70 degrees off the cost
#: map's descent, where Algorithm 1 turns only beyond 70 too (every turn slides down a
#: hill; near the goal, once the patience has run out, beyond 45: hybrid.NEAR_GOAL_TOLERANCE);
#: the bounds count as walls (the slope-weighted wavefront otherwise leads out at
#: the side). Not the default on level ground (not measured better than tuned there);
#: ``navigate``'s default for a hybrid on a course that climbs a hill (``HILL_PRESET``).
PRESETS["hill"] = {
    **PRESETS["tuned"],
    "gaits": "steep_hill",
    "hill_rolling": True,
    "bounds_as_walls": True,
    "orientation_tolerance": 70.0,
    "hill_roll_tolerance": 70.0,
}
DEFAULT_PRESET = "tuned"
#: The preset ``navigate`` runs a hybrid with, where none is named, on a course whose way
#: from start to goal climbs its terrain (``costmap.climbs_hill``): rough_hill 18 of 20
#: with it and the bundled model (seeds 0-19, session 32), where ``tuned`` reached the
#: goal 0 of 5 (docs/results/rough_terrain/README.md).
HILL_PRESET = "hill"
#: The preset a controller runs with where none is named (``DEFAULT_PRESET`` for any
#: other): MPPI alone with ``gentle``, measured better than ``turning`` (and that better
#: than ``tuned``) for it (docs/results/turning/README.md); the oracle runs the same
#: controller.
CONTROLLER_PRESETS: dict[str, str] = {"mppi": "gentle", "oracle-mppi": "gentle"}
#: The controllers that plan with MuJoCo itself as the model (``sim.oracle``), not a GNN:
#: their trials have no model (the report's ``oracle`` column). ``oracle-hybrid`` (not in
#: the paper) is hybrid MPPI with the oracle: the hybrid's upper bound.
ORACLE_CONTROLLERS = ("oracle-mppi", "oracle-hybrid")
#: The controllers that run Algorithm 1, over the GNN or the oracle.
HYBRID_CONTROLLERS = ("hybrid", "oracle-hybrid")
#: The ``MPPISettings`` fields that only the hybrid reads (MPPI alone ignores them).
HYBRID_ONLY_SETTINGS = (
    "orientation_tolerance",
    "corridor_width",
    "near_goal_patience",
    "realign_tolerance",
    "switchbacks",
    "mppi_near_ceilings",
    "hill_rolling",
    "hill_roll_tolerance",
)


def default_preset(controller: str | None = None) -> str:
    """The preset ``controller`` runs with when none is named."""
    return CONTROLLER_PRESETS.get(controller or "", DEFAULT_PRESET)


def fill_from_preset(data: object, prefix: str = "", default_preset: str = DEFAULT_PRESET):
    """``data`` (a mapping of ``PREFIX + option`` names) with every option it leaves out
    taken from its preset (``PREFIX + "preset"``, else ``default_preset``); anything
    else is returned as it is, for pydantic to judge."""
    if not isinstance(data, dict):
        return data
    preset = data.get(prefix + "preset", default_preset)
    if preset not in PRESETS:
        return data  # the field's own validation names the known presets
    filled = dict(data)
    filled.setdefault(prefix + "preset", preset)
    for name, value in PRESETS[preset].items():
        filled.setdefault(prefix + name, value)
    return filled


PresetName = Literal["paper", "tuned", "turning", "gentle", "hill"]


class MPPIOptions(BaseModel):
    """The MPPI settings users choose; those left out come from ``preset`` (``PRESETS``:
    ``tuned`` unless another is named). The field defaults below are the paper's; they
    are never used, the preset fills every option first."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    preset: PresetName = Field(
        DEFAULT_PRESET,
        description="tuned (the best measured), paper (the paper's settings), turning "
        "(tuned with what makes MPPI alone turn), gentle (turning with a heading-aware "
        "cost-to-go) or hill (tuned with what climbs rough hills)",
    )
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
    body_weight: float = Field(
        0.0,
        ge=0.0,
        le=10000.0,
        description="m of cost per m that predicted end caps push into walls and ceilings (0: off)",
    )
    heading_weight: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="m of cost for rolling across the cost map's descent direction (0: off)",
    )
    heading_measure: HeadingMeasure = Field(
        "cosine",
        description="how the heading term measures the misalignment with the descent: "
        "cosine (1 - |cos|, flat near 0) or angle (the angle over 90 degrees)",
    )
    heading_terminal_weight: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        description="m of cost for the misalignment with the descent at the plan's last "
        "step: a heading-aware cost-to-go (0: off)",
    )
    heading_off_under_ceilings: bool = Field(
        False,
        description="the heading terms are 0 where the CoM is within the footprint radius "
        "of a ceiling's footprint (false: everywhere)",
    )
    heading_cosine_under_ceilings: bool = Field(
        False,
        description="the heading terms measure the misalignment by the cosine (1 - |cos|) "
        "where the CoM is within the footprint radius of a ceiling's footprint, whatever "
        "heading_measure (false: as elsewhere)",
    )
    heading_on_slopes: HeadingOnSlopes = Field(
        "same",
        description="where the ground under the CoM slopes more than 3 degrees the heading "
        "terms are the same as elsewhere, measure the misalignment by the cosine "
        "(1 - |cos|; cosine-uphill: only where the descent leads up the slope), or are "
        "off (more than the footprint radius from the slope's edge)",
    )
    heading_cosine_past_climbs: float = Field(
        0.0,
        ge=0.0,
        le=10.0,
        description="m: with heading_on_slopes cosine or cosine-uphill, the cosine also "
        "measures the misalignment on the level ground within this distance past the top "
        "of a climb, so the measure does not change at a ramp's lip (0: off)",
    )
    footprint_radius: float = Field(
        FOOTPRINT_RADIUS,
        ge=0.0,
        le=1.0,
        description="m by which walls are inflated on the cost map (the paper's: 0.16)",
    )
    noise_correlation: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description="correlation of successive knots' exploration noise, in [0, 1) (0: white)",
    )
    temperature: float = Field(
        TEMPERATURE,
        gt=0.0,
        le=1000.0,
        description="m of cost, MPPI's temperature (the paper's beta): higher averages more "
        "samples into the plan",
    )
    solve_iterations: int = Field(
        1,
        ge=1,
        le=ITERATIONS_MAX,
        description="rounds of MPPI per solve around the moved plan (1: the paper's)",
    )
    noise_anneal: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description="each further round's noise std as a fraction of the previous one's, in (0, 1]",
    )
    primitive_proposals: bool = Field(
        False,
        description="the primitives' cable patterns among MPPI's candidates (false: the paper's)",
    )
    orientation_tolerance: float = Field(
        ORIENTATION_TOLERANCE_DEGREES,
        gt=0.0,
        le=90.0,
        description="degrees, hybrid: heading error beyond which a turning primitive takes "
        "over from MPPI (Algorithm 1's alpha)",
    )
    corridor_width: float = Field(
        0.0,
        ge=0.0,
        le=5.0,
        description="m, hybrid: below this free width across the cost map's descent the roll "
        "primitive rolls instead of MPPI (0: off, the paper's)",
    )
    near_goal_patience: float = Field(
        0.0,
        ge=0.0,
        le=86400.0,
        description="s, hybrid: near the goal MPPI decides only while the distance to the goal "
        "fell 5 cm within this time, then turning primitives may take over, beyond "
        f"{ORIENTATION_TOLERANCE_DEGREES:g} degrees at most (0: MPPI always)",
    )
    realign_tolerance: float = Field(
        0.0,
        ge=0.0,
        le=90.0,
        description="degrees, hybrid: after a stall release the next decision turns unless the "
        "heading is within this of the cost map's descent (0: off, orientation_tolerance)",
    )
    switchbacks: bool = Field(
        False,
        description="hybrid: climb hills too steep head-on slanting (false: the paper's)",
    )
    mppi_near_ceilings: bool = Field(
        False,
        description="hybrid: MPPI decides near ceilings, no turn primitive there "
        "(false: the paper's)",
    )
    hill_rolling: bool = Field(
        False,
        description="hybrid: up hills steeper than 3 degrees the roll primitive climbs "
        "instead of MPPI (false: the paper's)",
    )
    hill_roll_tolerance: float = Field(
        HILL_ROLL_TOLERANCE_DEGREES,
        gt=0.0,
        le=90.0,
        description="degrees, hybrid with hill_rolling: up a hill the roll primitive rolls "
        "while the heading is within this of the cost map's descent, MPPI decides beyond it",
    )
    bounds_as_walls: bool = Field(
        False,
        description="the course bounds count as walls on the cost map, so that its descent "
        "turns back from the edge of the course (false: the paper's)",
    )
    gaits: str = Field(
        "bundled",
        min_length=1,
        description="the gaits the primitives play: bundled (level ground, the paper's), "
        "hill (searched on a 7 degree hill), bumpy_hill (the same with 5 cm bumps), "
        "steep_hill (on 9 degrees with bumps, rolls that keep their heading) or a gait "
        "TOML file's path",
    )

    @model_validator(mode="before")
    @classmethod
    def _from_preset(cls, data: object) -> object:
        return fill_from_preset(data)

    @model_validator(mode="after")
    def _room_for_the_proposals(self) -> MPPIOptions:
        if self.primitive_proposals and self.samples <= PRIMITIVE_PROPOSAL_COUNT:
            raise ValueError(
                f"samples: primitive proposals take {PRIMITIVE_PROPOSAL_COUNT} of the samples; "
                f"give more than {PRIMITIVE_PROPOSAL_COUNT} (got {self.samples}) or turn "
                "primitive_proposals off"
            )
        return self

    @model_validator(mode="after")
    def _gaits_load(self) -> MPPIOptions:
        try:
            load_gait_library(self.gaits)
        except UserError as error:  # pydantic reports a ValueError as the field's error
            raise ValueError(f"gaits: {error}") from None
        return self

    def settings(self) -> MPPISettings:
        """The full settings: these options, the rest at ``MPPISettings``' defaults."""
        return MPPISettings(
            samples=self.samples,
            horizon=self.horizon,
            clearance_penalty=self.clearance_penalty,
            stall_time=self.stall_recovery,
            body_weight=self.body_weight,
            heading_weight=self.heading_weight,
            heading_measure=self.heading_measure,
            heading_terminal_weight=self.heading_terminal_weight,
            heading_off_under_ceilings=self.heading_off_under_ceilings,
            heading_cosine_under_ceilings=self.heading_cosine_under_ceilings,
            heading_on_slopes=self.heading_on_slopes,
            heading_cosine_past_climbs=self.heading_cosine_past_climbs,
            footprint_radius=self.footprint_radius,
            noise_correlation=self.noise_correlation,
            temperature=self.temperature,
            solve_iterations=self.solve_iterations,
            noise_anneal=self.noise_anneal,
            primitive_proposals=self.primitive_proposals,
            orientation_tolerance=math.radians(self.orientation_tolerance),
            corridor_width=self.corridor_width,
            near_goal_patience=self.near_goal_patience,
            realign_tolerance=math.radians(self.realign_tolerance),
            switchbacks=self.switchbacks,
            mppi_near_ceilings=self.mppi_near_ceilings,
            hill_rolling=self.hill_rolling,
            hill_roll_tolerance=math.radians(self.hill_roll_tolerance),
            bounds_as_walls=self.bounds_as_walls,
            gaits=self.gaits,
            preset=self.preset,
        )


MPPI_OPTION_NAMES = tuple(MPPIOptions.model_fields)


def prefixed_mppi_options(prefix: str, default_preset: str = DEFAULT_PRESET) -> type[BaseModel]:
    """A pydantic base model with ``MPPIOptions``' fields renamed ``PREFIX + name`` (same
    types, bounds, validators), options left out taken from ``PREFIX + "preset"`` (else
    ``default_preset``), and a method ``mppi_options()`` that returns them as
    ``MPPIOptions``: for files that keep the options among other keys."""

    def mppi_options(self) -> MPPIOptions:
        return MPPIOptions(**{name: getattr(self, prefix + name) for name in MPPI_OPTION_NAMES})

    def from_preset(cls, data: object) -> object:
        return fill_from_preset(data, prefix, default_preset)

    fields = {
        prefix + name: (field.annotation, field) for name, field in MPPIOptions.model_fields.items()
    }
    fields[prefix + "preset"] = (PresetName, Field(default_preset))
    base = create_model(
        f"Prefixed{prefix.title()}MPPIOptions",
        __config__=ConfigDict(allow_inf_nan=False),
        __validators__={"_from_preset": model_validator(mode="before")(classmethod(from_preset))},
        **fields,
    )
    base.mppi_options = mppi_options
    return base
