"""The composition root: every controller by name, and the one place where a controller
is paired with a dynamics model (the learned GNN, or MuJoCo as the oracle).

``CONTROLLERS`` maps a name to a factory that takes a ``ControllerContext`` (the course,
the simulator the episode runs in, the MPPI settings, the seed, the GNN checkpoint) and
returns a ``Controller``. Add a controller by registering a factory with ``register``;
``navigate``, ``experiment``, ``collect`` and ``loop`` then know it by its name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from tensegrity_mpc.control.hybrid import HybridController
from tensegrity_mpc.control.mppi_controller import MPPIController
from tensegrity_mpc.control.recovery import StallRecovery
from tensegrity_mpc.control.settings import MPPISettings
from tensegrity_mpc.courses import Course
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.interfaces import Controller
from tensegrity_mpc.primitives import load_gait_library
from tensegrity_mpc.sim import TensegritySim

PRIMITIVE_EFFECTS = ("model", "table")


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory may use. ``model_path``: a GNN checkpoint (``None``: the
    bundled model); ``primitive_effects``: where A* takes its primitive deltas from
    (``model``: measured with the GNN, as the paper; ``table``: the stored simulator
    table)."""

    course: Course
    sim: TensegritySim
    settings: MPPISettings
    seed: int
    model_path: Path | None = None
    primitive_effects: str = "model"
    device: str = "cpu"  # where the GNN runs: cpu or cuda


ControllerFactory = Callable[[ControllerContext], Controller]
CONTROLLERS: dict[str, ControllerFactory] = {}


def register(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Register a controller factory under ``name`` (a decorator)."""

    def decorate(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return decorate


def build_controller(
    name: str,
    course: Course,
    sim: TensegritySim,
    model_path: Path | None,
    seed: int,
    settings: MPPISettings,
    primitive_effects: str = "model",
    device: str = "cpu",
) -> Controller:
    """The controller ``name`` for an episode of ``sim`` on ``course``; the GNN runs on
    ``device`` (``cpu`` or ``cuda``)."""
    if name not in CONTROLLERS:
        raise UserError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    if primitive_effects not in PRIMITIVE_EFFECTS:
        raise UserError(f"--primitive-effects must be model or table, got {primitive_effects!r}")
    check_device(device)
    context = ControllerContext(course, sim, settings, seed, model_path, primitive_effects, device)
    return CONTROLLERS[name](context)


DEVICES = ("cpu", "cuda")


def check_device(device: str) -> None:
    """``UserError`` unless ``device`` is one of ``DEVICES`` and present here."""
    if device not in DEVICES:
        raise UserError(f"--device must be cpu or cuda, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: this machine has no CUDA device PyTorch can use")


def gnn_checkpoint(context: ControllerContext) -> Path:
    from tensegrity_mpc.model.bundled import bundled_model_path

    return Path(context.model_path or bundled_model_path())


def gnn_mppi(context: ControllerContext) -> MPPIController:
    """MPPI over the GNN of ``context`` (observations only)."""
    from tensegrity_mpc.model.checkpoint import load_model
    from tensegrity_mpc.model.dynamics import GNNDynamics

    model, _ = load_model(gnn_checkpoint(context))
    dynamics = GNNDynamics(model, context.course, context.settings.samples, context.device)
    return MPPIController(context.course, dynamics, context.settings, seed=context.seed)


def with_stall_recovery(controller: Controller, context: ControllerContext) -> Controller:
    """``controller`` wrapped in ``StallRecovery`` when the settings' ``stall_time`` > 0."""
    if context.settings.stall_time <= 0:
        return controller
    return StallRecovery(controller, context.settings, context.sim.params.control_period)


def hybrid_over(mppi: MPPIController, context: ControllerContext) -> Controller:
    """Hybrid MPPI (Algorithm 1) around ``mppi``, with the settings' hybrid options and
    stall recovery."""
    hybrid = HybridController(
        mppi,
        mppi.cost_map,
        context.course,
        alpha=context.settings.orientation_tolerance,
        switchbacks=context.settings.switchbacks,
        mppi_near_ceilings=context.settings.mppi_near_ceilings,
        corridor_width=context.settings.corridor_width,
        near_goal_patience=context.settings.near_goal_patience,
        realign_tolerance=context.settings.realign_tolerance,
        gaits=load_gait_library(context.settings.gaits),
        hill_rolling=context.settings.hill_rolling,
        hill_roll_tolerance=context.settings.hill_roll_tolerance,
    )
    return with_stall_recovery(hybrid, context)


@register("hybrid")
def hybrid_controller(context: ControllerContext) -> Controller:
    """Hybrid MPPI (Algorithm 1) over the GNN."""
    return hybrid_over(gnn_mppi(context), context)


@register("mppi")
def mppi_controller(context: ControllerContext) -> Controller:
    """MPPI alone over the GNN."""
    return with_stall_recovery(gnn_mppi(context), context)


@register("astar-wavefront")
def astar_wavefront_controller(context: ControllerContext) -> Controller:
    """A* re-planning over primitives, grid wavefront heuristic."""
    return astar_controller("astar-wavefront", context)


@register("astar-reverse")
def astar_reverse_controller(context: ControllerContext) -> Controller:
    """A* re-planning over primitives, reverse motion-primitive heuristic."""
    return astar_controller("astar-reverse", context)


def oracle_mppi(context: ControllerContext) -> MPPIController:
    """MPPI with MuJoCo as the model, from the simulator's full state; its decisions'
    mode is ``oracle-mppi``."""
    from tensegrity_mpc.sim.oracle import OracleDynamics

    # As many MuJoCo rollout threads as PyTorch has (one in a parallel worker).
    dynamics = OracleDynamics(context.sim, threads=torch.get_num_threads())
    return MPPIController(
        context.course, dynamics, context.settings, seed=context.seed, mode="oracle-mppi"
    )


@register("oracle-mppi")
def oracle_mppi_controller(context: ControllerContext) -> Controller:
    """The same MPPI with MuJoCo as the model, from the simulator's full state."""
    return with_stall_recovery(oracle_mppi(context), context)


@register("oracle-hybrid")
def oracle_hybrid_controller(context: ControllerContext) -> Controller:
    """Hybrid MPPI with MuJoCo as the model (not in the paper): the hybrid's upper bound,
    as ``oracle-mppi`` is MPPI's."""
    return hybrid_over(oracle_mppi(context), context)


_MODEL_EFFECTS: dict[str, list] = {}  # checkpoint path -> its measured effects table
MODEL_EFFECTS_KEPT = 8  # tables kept per process (an experiment alternates loop models)


def astar_controller(name: str, context: ControllerContext) -> Controller:
    """A* with primitive deltas measured with the GNN (flat ground, every face once), as
    the paper does, or from the stored simulator-measured table."""
    from tensegrity_mpc.control.astar import AStarController, AStarPlanner, deltas_from_effects
    from tensegrity_mpc.primitives.effect_table import load_effects_table

    if context.settings.gaits != "bundled":
        # Its primitive deltas (the GNN's or the stored table) are those of the bundled gaits.
        raise UserError(
            f"{name} plays the bundled gaits only; gaits {context.settings.gaits!r} is for "
            "hybrid and MPPI"
        )
    if context.primitive_effects == "table":
        table = load_effects_table()
    else:
        table = gnn_effects_table(gnn_checkpoint(context))
    heuristic = "wavefront" if name == "astar-wavefront" else "reverse"
    planner = AStarPlanner(context.course, deltas_from_effects(table), heuristic=heuristic)
    return AStarController(planner, name)


def gnn_effects_table(checkpoint: Path) -> list:
    """The primitives' flat-ground effects measured with the GNN of ``checkpoint``, once
    per checkpoint and process (the deltas do not depend on the trial)."""
    from tensegrity_mpc.model.checkpoint import load_model
    from tensegrity_mpc.model.stepper import gnn_factory
    from tensegrity_mpc.primitives.effects import CONDITIONS, measure_effects
    from tensegrity_mpc.sim import resting_observations

    key = str(checkpoint.resolve())
    if key not in _MODEL_EFFECTS:
        model, _ = load_model(checkpoint)
        if len(_MODEL_EFFECTS) >= MODEL_EFFECTS_KEPT:
            _MODEL_EFFECTS.pop(next(iter(_MODEL_EFFECTS)))
        _MODEL_EFFECTS[key] = measure_effects(
            factory=gnn_factory(model, resting_observations), conditions=CONDITIONS[:1], seed=0
        )
    return _MODEL_EFFECTS[key]


#: The controllers' names, in the order the command line and the tables list them.
CONTROLLER_NAMES = tuple(CONTROLLERS)
