"""Find the gaits by CMA-ES in simulation, reproducibly.

Each gait has two phases (6 normalised targets and a hold time each: 14 numbers). The
objective, to minimise, averages over starts on several resting faces (the canonical one,
one reached by a half-turn symmetry, and one after a random disturbance):

- ``roll_forward``: ``-dx + 0.5 |dy| + w |dtheta| + 0.005 m/s * duration`` (distance
  along the heading, little drift or turning, short), ``w`` = 0.05 m/rad
  (``ROLL_HEADING_WEIGHT``) unless ``heading_weight`` is given;
- ``roll_backward``: the same with ``+dx``;
- ``cw``: ``dtheta + v sqrt(dx^2 + dy^2) + 0.01 rad/s * duration`` (turn clockwise,
  seen from above, on the spot, quickly), ``v`` = 2 rad/m (``TURN_SLIDE_WEIGHT``) unless
  ``slide_weight`` is given; ``ccw``: with ``-dtheta``.

With ``slope`` (rad, ``primitives search --slope DEG``), every start is instead on a
plane rising at that slope (``courses.hill_course``): the rolls face up it (a
backward roll faces down it, so that it too climbs), the turns face up it and across it,
so that the same objectives reward a roll that climbs head-on and a turn that does not
slide downhill; ``bumps`` (m, ``--bumps``) adds bumps to that plane. Gaits for hills,
where the level-ground gaits slide back (``docs/results/rough_terrain``). A roll that
turns the robot costs a turn back, and on a hill every turn slides downhill, so there a
heavier ``heading_weight`` (``--heading-weight``) is worth its price in progress, and a
heavier ``slide_weight`` (``--slide-weight``) for turns that hold their ground.

The same seed, settings and package version give the same file.
"""

from __future__ import annotations

from collections.abc import Callable

import cma
import numpy as np

from tensegrity_mpc import __version__
from tensegrity_mpc.courses import Course, hill_course, load_course
from tensegrity_mpc.primitives.gaits import NAMES, Gait, GaitLibrary, GaitPhase, Tracking
from tensegrity_mpc.primitives.runner import execute
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES
from tensegrity_mpc.sim import TensegritySim

TRACKING = Tracking(
    proportional=100.0,  # full command beyond 1 cm of error: time constant 0.16 s
    integral=0.0,
    derivative=0.0,
    tolerance=0.002,
    phase_timeout=3.0,
    settle_speed=0.01,
    settle_time=0.2,
    settle_timeout=3.0,
)
MAX_HOLD = 1.0  # s
#: Starting points: single-phase target sets found by a grid over {0, 0.5, 1}^6 on the
#: canonical face (the best of 729 for each primitive), then a return towards rest.
INITIAL_TARGETS = {
    "roll_forward": (0.0, 0.5, 1.0, 0.0, 1.0, 0.0),
    "roll_backward": (0.0, 0.5, 0.0, 0.0, 1.0, 0.0),
    "cw": (0.0, 0.5, 0.0, 1.0, 0.0, 0.0),
    "ccw": (0.5, 0.0, 0.0, 1.0, 1.0, 0.0),
}
SEARCH_FACES = (0, 3)  # canonical (0, 2, 5) and a face reached by a half-turn
#: m of the rolls' objective per rad the roll turns the robot: the bundled gaits' weight.
ROLL_HEADING_WEIGHT = 0.05
#: rad of the turns' objective per m a turn moves the robot: the bundled gaits' weight.
TURN_SLIDE_WEIGHT = 2.0


def objective_of(
    name: str,
    heading_weight: float = ROLL_HEADING_WEIGHT,
    slide_weight: float = TURN_SLIDE_WEIGHT,
) -> Callable[[np.ndarray, float], float]:
    """The cost of a primitive's SE(2) effect ``(dx, dy, dtheta)`` and duration (s);
    ``heading_weight`` (m/rad) prices a roll's turn, ``slide_weight`` (rad/m) a turn's
    displacement."""

    def roll(sign: float) -> Callable[[np.ndarray, float], float]:
        return lambda d, t: -sign * d[0] + 0.5 * abs(d[1]) + heading_weight * abs(d[2]) + 0.005 * t

    def turn(sign: float) -> Callable[[np.ndarray, float], float]:
        return lambda d, t: -sign * d[2] + slide_weight * float(np.hypot(d[0], d[1])) + 0.01 * t

    return {
        "roll_forward": roll(1.0),
        "roll_backward": roll(-1.0),
        "cw": turn(-1.0),
        "ccw": turn(1.0),
    }[name]


def decode(vector: np.ndarray) -> Gait:
    """14 numbers -> a two-phase gait (targets clipped to [0, 1], holds to [0, MAX_HOLD])."""
    vector = np.asarray(vector, dtype=float)
    phases = []
    for index in range(2):
        targets = np.clip(vector[6 * index : 6 * index + 6], 0.0, 1.0)
        hold = float(np.clip(vector[12 + index], 0.0, 1.0)) * MAX_HOLD
        phases.append(GaitPhase(targets=tuple(float(t) for t in targets), hold=hold))
    return Gait(phases=tuple(phases))


def _library_with(name: str, gait: Gait, base: dict[str, Gait]) -> GaitLibrary:
    gaits = dict(base)
    gaits[name] = gait
    return GaitLibrary(tracking=TRACKING, gaits=gaits)


def _uphill_course() -> Course:
    course = load_course("incline")
    # Mid-ramp; heading up the slope for a forward roll (down it for a backward one).
    return course.model_copy(update={"start": course.start.model_copy(update={"x": 2.0, "y": 0.0})})


def evaluate(
    name: str,
    gait: Gait,
    base: dict[str, Gait],
    seed: int,
    slope: float = 0.0,
    bumps: float = 0.0,
    heading_weight: float = ROLL_HEADING_WEIGHT,
    slide_weight: float = TURN_SLIDE_WEIGHT,
) -> float:
    """Mean objective of ``gait`` for primitive ``name`` over the search runs; on level
    ground (and the incline's ramp for the rolls), or on a plane rising at ``slope``
    (rad) with ``bumps`` (m) when either is not 0; ``heading_weight`` (m/rad) and
    ``slide_weight`` (rad/m) as in ``objective_of``."""
    library = _library_with(name, gait, base)
    objective = objective_of(name, heading_weight, slide_weight)
    if slope != 0.0 or bumps != 0.0:
        return _evaluate_on_hill(name, library, objective, seed, slope, bumps)
    sim = TensegritySim(load_course("flat"), seed=seed)
    costs = []
    for face in SEARCH_FACES:
        sim.reset(face=face)
        costs.extend(_run_twice(sim, name, library, objective))
    if name in ("roll_forward", "roll_backward"):
        course = _uphill_course()
        if name == "roll_backward":
            course = course.model_copy(
                update={"start": course.start.model_copy(update={"heading": np.pi})}
            )
        incline = TensegritySim(course, seed=seed, face=SEARCH_FACES[0])
        incline.reset()
        result = execute(incline, name, library=library, max_duration=15.0)
        costs.append(objective(result.delta, result.duration))
    costs.append(_disturbed_cost(sim, name, library, objective, seed))
    return float(np.mean(costs))


def _run_twice(sim: TensegritySim, name: str, library: GaitLibrary, objective) -> list[float]:
    """The objective of two consecutive runs of primitive ``name`` from the sim's state."""
    costs = []
    for _ in range(2):
        result = execute(sim, name, library=library, max_duration=15.0)
        costs.append(objective(result.delta, result.duration))
    return costs


def _disturbed_cost(
    sim: TensegritySim, name: str, library: GaitLibrary, objective, seed: int
) -> float:
    """Half a second of random commands from the canonical face, then the primitive."""
    sim.reset(face=SEARCH_FACES[0])
    rng = np.random.default_rng(seed)
    for _ in range(50):
        sim.step(rng.uniform(-1.0, 1.0, NUM_ACTUATED_CABLES))
    result = execute(sim, name, library=library, max_duration=15.0)
    return objective(result.delta, result.duration)


def _evaluate_on_hill(
    name: str, library: GaitLibrary, objective, seed: int, slope: float, bumps: float
) -> float:
    """The search runs on a plane rising at ``slope`` (rad) with ``bumps`` (m): the rolls
    facing up it (a backward roll down it), the turns up it and across it."""
    if name == "roll_forward":
        headings = (0.0,)
    elif name == "roll_backward":
        headings = (np.pi,)
    else:
        headings = (0.0, np.pi / 2)
    costs = []
    for heading in headings:
        course = hill_course(slope, heading, bumps)
        sim = TensegritySim(course, seed=seed, face=SEARCH_FACES[0])
        for face in SEARCH_FACES:
            sim.reset(face=face)
            costs.extend(_run_twice(sim, name, library, objective))
    costs.append(_disturbed_cost(sim, name, library, objective, seed))  # the last heading's
    return float(np.mean(costs))


def search_gaits(
    seed: int = 0,
    generations: int = 20,
    population: int = 10,
    names: tuple[str, ...] = NAMES,
    progress: Callable[[str, int, float], None] | None = None,
    slope: float = 0.0,
    bumps: float = 0.0,
    heading_weight: float = ROLL_HEADING_WEIGHT,
    slide_weight: float = TURN_SLIDE_WEIGHT,
) -> GaitLibrary:
    """Search every gait by CMA-ES; deterministic for a given seed and settings.

    ``slope`` (rad), ``bumps`` (m): search on a plane rising at ``slope`` with bumps
    instead of level ground; ``heading_weight`` (m/rad): the price of a roll's turn in
    the rolls' objective, ``slide_weight`` (rad/m) of a turn's displacement in the turns'
    (see the module's docstring)."""
    search_settings = (slope, bumps, heading_weight, slide_weight)
    rest = 0.725  # normalised resting length, (0.1697 - 0.09) / 0.11, a neutral phase 2
    gaits: dict[str, Gait] = {}
    scores: dict[str, float] = {}
    placeholder = {n: decode(np.r_[INITIAL_TARGETS[n], [rest] * 6, 0.3, 0.0]) for n in NAMES}
    for name in names:
        x0 = np.r_[INITIAL_TARGETS[name], [rest] * 6, 0.3, 0.0]
        strategy = cma.CMAEvolutionStrategy(
            x0,
            0.2,
            {
                "seed": seed + 1,  # cma treats seed 0 as "random"
                "popsize": population,
                "bounds": [0.0, 1.0],
                "maxiter": generations,
                "verbose": -9,
            },
        )
        best_value = evaluate(name, decode(x0), placeholder, seed, *search_settings)
        best_vector = x0
        for generation in range(generations):
            candidates = strategy.ask()
            values = [
                evaluate(name, decode(c), placeholder, seed, *search_settings) for c in candidates
            ]
            strategy.tell(candidates, values)
            index = int(np.argmin(values))
            if values[index] < best_value:
                best_value, best_vector = values[index], np.asarray(candidates[index])
            if progress is not None:
                progress(name, generation + 1, best_value)
        gaits[name] = decode(np.round(best_vector, 6))
        scores[name] = best_value
    for name in NAMES:
        gaits.setdefault(name, placeholder[name])
    search = {
        "seed": seed,
        "generations": generations,
        "population": population,
        "package_version": __version__,
        "command": f"tensegrity-mpc primitives search --seed {seed} "
        f"--generations {generations} --population {population}",
    }
    if slope != 0.0:
        search["slope"] = round(float(np.degrees(slope)), 6)  # degrees, as written
        search["command"] += f" --slope {search['slope']:g}"
    if bumps != 0.0:
        search["bumps"] = round(float(bumps), 6)  # m
        search["command"] += f" --bumps {search['bumps']:g}"
    if heading_weight != ROLL_HEADING_WEIGHT:
        search["heading_weight"] = round(float(heading_weight), 6)  # m/rad
        search["command"] += f" --heading-weight {search['heading_weight']:g}"
    if slide_weight != TURN_SLIDE_WEIGHT:
        search["slide_weight"] = round(float(slide_weight), 6)  # rad/m
        search["command"] += f" --slide-weight {search['slide_weight']:g}"
    search.update({f"objective_{name}": round(value, 6) for name, value in scores.items()})
    return GaitLibrary(
        description="motion primitives found by CMA-ES (tensegrity_mpc.primitives.search)",
        search=search,
        tracking=TRACKING,
        gaits=gaits,
    )
