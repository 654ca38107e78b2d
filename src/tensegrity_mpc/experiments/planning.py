"""Planning-relevant accuracy: does a model rank a controller's candidate plans the way
reality does? (``tensegrity-mpc evaluate-planning``.)

At ``states`` states per course, taken from recorded controller episodes (a dataset; by
default one recorded here with the hybrid controller), the MPPI sampler of ``navigate``
draws ``samples`` candidate sequences around what the controller then did (its executed
commands over the horizon, at 0.5 s knots: the nominal, kept as candidate 0), with the
noise and horizon of ``preset`` (tuned, the hybrid's, by default; with ``turning`` or
``gentle``, MPPI alone's, the primitives' patterns from the robot's present face are among
the candidates, as in ``navigate``). Every candidate is rolled out by each model from the
observations (the model's own belief) and by MuJoCo from the recorded full physics state,
and costed with that preset's navigation cost (``control.cost.NavigationCost``). Per state:

- ``spearman``: the rank correlation of the model's costs with MuJoCo's (0 when the model
  gives every candidate one cost);
- ``regret`` (m of cost-to-go): MuJoCo's cost of the model's best candidate less MuJoCo's
  best cost;
- ``top10``: whether the model's best candidate is among MuJoCo's best 10 %;
- ``cost_bias`` (m): the median over candidates of the model's cost less MuJoCo's (the
  part of the error that every candidate shares, which changes no ranking);
- ``cost_error`` (m): the median over candidates of that error's distance from
  ``cost_bias`` (the part that differs from candidate to candidate, which does), beside
  the state's ``spread`` (m): the interquartile range of MuJoCo's costs over the
  candidates (one number per state, the same for every model). A model ranks the
  candidates well only where ``cost_error`` is small against ``spread``, so the two say
  why a Spearman is low: errors large in themselves, or candidates that differ too little
  for errors of that size.

Per term of the navigation cost (``NavigationCost.terms``: ``running``, ``terminal``,
``heading_terminal``, ...), per state (``terms`` in each model's record): the term's own
``cost_error`` (as above, of that term alone) and ``spearman_alone``, the rank correlation
with MuJoCo's costs of MuJoCo's costs with that one term replaced by the model's: how much
of the ranking that term's error alone would cost; the same per part of the prediction
(``parts``: ``PREDICTION_PARTS``, the terms that read where the CoM goes, the heading,
the body's depth into walls, taken from the model together). They say which part of a
prediction the model must get right.

Per course and model: the medians of ``spearman``, ``regret``, ``cost_bias``,
``cost_error`` and ``spread`` over states, the share of ``top10``, and under ``terms`` the
medians of each term's ``cost_error`` and ``spearman_alone`` (and under ``parts``).

A course is labelled with its own name, also where the dataset was recorded from a course
file (whose path the manifest keeps), unless two of the dataset's courses share a name:
those keep their paths.
A model is a ``Dynamics`` factory: ``course -> BatchedDynamics``; checkpoints become GNNs,
the name ``oracle`` (as a path) is MuJoCo itself (Spearman 1, regret 0: a check), and
``oracle-observed`` is MuJoCo started from the state that the last two observations imply
(``sim.oracle.physics_state_from_observations``: no spin about the rods' axes, velocities
by finite differences, no warm start): perfect physics with only what a learned model
sees, the ceiling of any model of the observations. ``oracle_factory(params=...)`` is
MuJoCo built with other physical parameters, from the true state: a model whose only
error is a wrong parameter (``benchmarks/perturbed_physics_planning.py``).

With two models or more, each later model is also set against the first **state by state**
(``paired`` in the JSON, a second table in the Markdown): on how many of the same states
its Spearman is higher, lower or equal, the median of the differences, and the two-sided
sign test's p-value (ties left out). Medians over ten states per course cannot separate
models a few hundredths apart; the paired count over the same states can.

An earlier run on the same states and candidates (the same dataset, states per course,
samples, seed and preset) can be merged into a new one (``evaluate-planning --reuse``,
``merge_planning``): its models' per-state records join the new run's, first, and the
summary and the paired comparison are made again over all of them, so that a model is
scored once, not again in every comparison it is part of.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.control.cost import NavigationCost, total_cost
from tensegrity_mpc.control.costmap import CostMap
from tensegrity_mpc.control.mppi import MPPI
from tensegrity_mpc.control.proposals import proposals_of
from tensegrity_mpc.control.settings import MPPIOptions, MPPISettings
from tensegrity_mpc.courses import Course
from tensegrity_mpc.data.manifest import read_manifest
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.interfaces import BatchedDynamics, Observation, ObservationHistory
from tensegrity_mpc.io import write_json_atomic, write_text_atomic
from tensegrity_mpc.report.table import PLANNING_HEADER, PLANNING_METRICS, planning_cells
from tensegrity_mpc.robot import NUM_ACTUATED_CABLES, RobotParameters
from tensegrity_mpc.sim.oracle import MujocoOracle, physics_state_from_observations

ORACLE = "oracle"  # a model "path" meaning MuJoCo itself
ORACLE_OBSERVED = "oracle-observed"  # ... MuJoCo from what the observations show
TOP_SHARE = 0.1  # "among the true best 10 %"
DynamicsFactory = Callable[[Course], BatchedDynamics]


def checkpoint_factory(path: Path, samples: int) -> DynamicsFactory:
    """A GNN checkpoint as a factory of ``GNNDynamics`` (loaded once)."""
    from tensegrity_mpc.model.checkpoint import load_model
    from tensegrity_mpc.model.dynamics import GNNDynamics

    model, _ = load_model(path)
    return lambda course: GNNDynamics(model, course, samples)


class _OracleAsModel:
    """MuJoCo as a "model" of the evaluation: its belief is the recorded physics state,
    handed over by ``evaluate_planning`` as ``history.physics_state``."""

    command_history = 0

    def __init__(self, course: Course, params: RobotParameters | None = None) -> None:
        self.oracle = MujocoOracle(course, params=params, threads=torch.get_num_threads())
        self.control_period = self.oracle.params.control_period

    def belief(self, history: ObservationHistory) -> np.ndarray:
        return history.physics_state

    def rollout(self, belief: np.ndarray, controls: torch.Tensor):
        return self.oracle.rollout(belief, controls)


class _OracleFromObservations(_OracleAsModel):
    """MuJoCo as a "model" whose belief is built from the last two observations only."""

    def belief(self, history: ObservationHistory) -> np.ndarray:
        previous, latest = history.observations[-2:]
        return physics_state_from_observations(self.oracle.model, previous, latest)


def oracle_factory(
    observed: bool = False, params: RobotParameters | None = None
) -> DynamicsFactory:
    """MuJoCo itself as a model (Spearman 1, regret 0 by construction: a check); with
    ``observed``, MuJoCo from the state the observations imply (a ceiling). With
    ``params``, the simulator built from those physical parameters instead of the true
    ones (the same state layout), started from the true state: a model whose only error is
    a wrong parameter, against which to measure what a learned model's errors cost."""
    kind = _OracleFromObservations if observed else _OracleAsModel
    if params is None:
        return kind
    return lambda course: kind(course, params=params)


def model_factory(path: str, samples: int) -> DynamicsFactory:
    """``--model NAME=PATH``'s factory: ``oracle``, ``oracle-observed`` or a checkpoint."""
    if path in (ORACLE, ORACLE_OBSERVED):
        return oracle_factory(observed=path == ORACLE_OBSERVED)
    return checkpoint_factory(Path(path), samples)


def model_factories(items: list[str], samples: int) -> dict[str, DynamicsFactory]:
    """``--model NAME=PATH`` items -> {name: factory} (``model_factory``); ``UserError`` for
    an item without a name or a path, or a name given twice."""
    factories: dict[str, DynamicsFactory] = {}
    for item in items:
        name, separator, path = item.partition("=")
        if not separator or not name or not path:
            raise UserError(f"--model {item!r}: give NAME=CHECKPOINT or NAME=oracle")
        if name in factories:
            raise UserError(f"model name {name!r} given twice")
        factories[name] = model_factory(path, samples)
    return factories


def record_states(
    courses: list[str], out: Path, seconds: float, seed: int, starts: str = "anywhere"
) -> Path:
    """One hybrid-controller episode of ``seconds`` per course (bundled model, tuned
    preset, started anywhere on the course, or at its own start with ``starts =
    "course"``) recorded as a dataset in ``out`` (resumed and reused when it is there):
    the states ``evaluate_planning`` draws from. Courses kept out of training are
    allowed: this is evaluation data (do not train on it)."""
    from tensegrity_mpc.data.collect import collect, validate_settings
    from tensegrity_mpc.data.manifest import CollectionSettings
    from tensegrity_mpc.experiments.loop import navigation_runners
    from tensegrity_mpc.validation import validate

    settings = validate(
        CollectionSettings,
        {
            "controller": "hybrid",
            "courses": list(courses),
            "episodes": len(courses),
            "seed": seed,
            "episode_duration": seconds,
            "end_cap_noise": 0.0,
            "rest_length_noise": 0.0,
            "mppi_preset": "tuned",
            "starts": starts,
        },
        "evaluate-planning",
    )
    runners = navigation_runners()
    # Evaluation states, never training data: held-out courses (obstacle_course_3d) too.
    validate_settings(settings, out, runners, training=False)
    collect(settings, out, runners=runners, training=False)
    return out


TERM_METRICS = ("cost_error", "spearman_alone")


def costs_of(cost: NavigationCost, prediction) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``cost``'s terms of ``prediction`` (``Prediction`` ``[M, T, 6, 3]``) as float64
    arrays ``[M]`` (m), and the cost ``[M]`` (m), summed as the navigation cost sums them
    (in the model's precision) before it is widened: the cost MPPI would see."""
    terms = cost.terms(prediction)
    total = total_cost(terms).double().numpy()
    return {name: value.double().numpy() for name, value in terms.items()}, total


def bias_and_error(error: np.ndarray) -> tuple[float, float]:
    """A cost error ``[M]`` (m) -> its median over candidates (the bias, which changes no
    ranking) and the median distance from it (what differs between candidates)."""
    bias = float(np.median(error))
    return bias, float(np.median(np.abs(error - bias)))


#: The predicted quantities the cost's terms read, as groups of terms: where the CoM goes
#: (``running``, ``terminal``, ``goal``, ``bounds``), which way the body heads (both
#: heading terms read one heading) and how deep the end caps go into walls (``body``).
PREDICTION_PARTS = {
    "com": ("running", "terminal", "goal", "bounds"),
    "heading": ("heading", "heading_terminal"),
    "body": ("body",),
}


def term_breakdown(
    predicted_terms: dict[str, np.ndarray],
    true_terms: dict[str, np.ndarray],
    true: np.ndarray,
    groups: dict[str, tuple[str, ...]] | None = None,
) -> dict[str, dict[str, float]]:
    """Per term (``[M]`` arrays of a model's and MuJoCo's terms, MuJoCo's cost ``[M]``),
    or per group of terms (``groups``: ``{name: terms}``, those of a group the cost lacks
    left out, empty groups skipped): the ``cost_error`` about its bias of the terms' sum
    and ``spearman_alone``, the rank correlation with ``true`` of ``true`` with only those
    terms taken from the model."""
    if groups is None:
        groups = {name: (name,) for name in predicted_terms}
    breakdown = {}
    for name, members in groups.items():
        present = [term for term in members if term in predicted_terms]
        if not present:
            continue
        error = sum(predicted_terms[term] - true_terms[term] for term in present)
        breakdown[name] = {
            "cost_error": bias_and_error(error)[1],
            "spearman_alone": spearman(true + error, true),
        }
    return breakdown


def spearman(predicted: np.ndarray, true: np.ndarray) -> float:
    """Rank correlation of two cost vectors ``[M]`` (0 when either is constant)."""
    if np.ptp(predicted) == 0 or np.ptp(true) == 0:
        return 0.0
    ranks_a = np.argsort(np.argsort(predicted)).astype(float)
    ranks_b = np.argsort(np.argsort(true)).astype(float)
    return float(np.corrcoef(ranks_a, ranks_b)[0, 1])


def state_indices(steps: int, first: int, horizon_steps: int, count: int) -> list[int]:
    """``count`` evenly spaced sample indices with ``first`` steps before and a whole
    horizon after them (fewer if the episode is short)."""
    last = steps - horizon_steps
    if last < first:
        return []
    return sorted({round(float(x)) for x in np.linspace(first, last, count)})


def history_at(episode, index: int, command_history: int) -> ObservationHistory:
    """The observation history a controller had at sample ``index`` of ``episode``."""
    history = ObservationHistory(command_history)
    for k in (index - 1, index):
        observation = Observation(
            time=float(episode["time"][k]),
            end_caps=episode["end_caps"][k],
            rest_lengths=episode["rest_lengths"][k],
        )
        history.observations.append(observation)
    start = max(0, index - max(1, command_history))
    history.commands = [row for row in episode["commands"][start:index]]
    return history


def candidate_sampler(
    settings: MPPISettings,
    period: float,
    samples: int,
    seed: int,
    generator: torch.Generator,
) -> Callable[[object, int, ObservationHistory], torch.Tensor]:
    """``draw(episode, index, history)``: ``samples`` candidate sequences ``[M, T, 6]`` in
    [-1, 1] (``T`` control periods of ``period`` s over ``settings.horizon``) drawn by
    ``navigate``'s MPPI sampler with ``settings`` around what the recorded ``episode`` then
    did (its commands from sample ``index`` over the horizon, the nominal: candidate 0),
    from ``generator`` (shared, so one stream runs over all the states drawn with it).
    With primitive proposals (``turning``, ``gentle``) the primitives' patterns from the
    face of ``history``'s latest observation are among them, as in ``navigate``'s MPPI.
    The episode must hold a whole horizon of commands after ``index``."""
    steps = round(settings.horizon / period)
    knot = round(settings.knot / period)
    sampler = MPPI(
        dynamics=lambda state, controls: controls,
        cost=lambda states_, controls: torch.zeros(controls.shape[0]),
        nu=NUM_ACTUATED_CABLES,
        horizon=steps,
        num_samples=samples,
        temperature=settings.temperature,
        noise_sigma=settings.noise_sigma,
        u_min=-1.0,
        u_max=1.0,
        execute_steps=knot,
        knot_steps=knot,
        seed=seed,
    )
    sampler.generator = generator
    proposals = proposals_of(settings, period)

    def draw(episode, index: int, history: ObservationHistory) -> torch.Tensor:
        executed = torch.as_tensor(episode["commands"][index : index + steps])
        sampler.reset(executed.float())
        return sampler.candidates(
            None if proposals is None else proposals(history.observations[-1])
        )

    return draw


def course_labels(names: dict[str, str]) -> dict[str, str]:
    """``{manifest course: label}`` from ``{manifest course: the course's own name}``: the
    name, or the manifest's entry (a course file's path) where two entries share a name."""
    counts = Counter(names.values())
    return {entry: name if counts[name] == 1 else entry for entry, name in names.items()}


@dataclass
class PlanningState:
    """One state of ``prepare_states``: its candidates and MuJoCo's costs of them."""

    course_name: str  #: the manifest's course entry
    course: Course
    episode: str  #: the episode's file in the dataset
    index: int  #: the sample index in the episode
    cost: NavigationCost
    history: ObservationHistory  #: what the controller saw (``physics_state`` set too)
    controls: torch.Tensor  #: the candidates ``[M, T, 6]``
    true_terms: dict[str, np.ndarray]  #: MuJoCo's cost terms ``[M]`` each (m)
    true: np.ndarray  #: MuJoCo's costs ``[M]`` (m)

    @property
    def threshold(self) -> float:
        """MuJoCo's cost at the ``TOP_SHARE`` quantile (m)."""
        return float(np.quantile(self.true, TOP_SHARE))

    @property
    def spread(self) -> float:
        """The interquartile range of MuJoCo's costs over the candidates (m)."""
        lower, upper = np.quantile(self.true, [0.25, 0.75])
        return float(upper - lower)


def prepare_states(
    dataset: Path,
    states: int = 10,
    samples: int = 128,
    seed: int = 0,
    preset: str = "tuned",
    history_length: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[PlanningState]:
    """Up to ``states`` states per course of ``dataset``'s episodes, spread evenly over
    them, each with ``samples`` candidates drawn by ``navigate``'s MPPI sampler with
    ``preset``'s settings (seeded) and MuJoCo's costs of them from the recorded state;
    ``history_length`` observations' and commands' worth of history before each."""
    from tensegrity_mpc.data.episode import load_episode

    settings = MPPIOptions(preset=preset, samples=samples).settings()
    manifest = read_manifest(dataset)
    if not manifest.episodes:
        raise UserError(f"dataset {dataset}: no episodes")
    by_course: dict[str, list] = {}
    for entry in manifest.episodes:
        by_course.setdefault(entry.course, []).append(entry)
    # A course without one long enough episode would silently drop out of the figures.
    horizon_steps = round(settings.horizon / RobotParameters().control_period)
    short = sorted(
        course_name
        for course_name, entries in by_course.items()
        if not any(
            state_indices(entry.steps, history_length + 1, horizon_steps, 1) for entry in entries
        )
    )
    if short:
        raise UserError(
            f"dataset {dataset}: no episode of {', '.join(short)} is long enough for a "
            f"{settings.horizon:g} s horizon after {history_length + 1} samples of history "
            "(it ended early, at the goal or the bounds): record them from the course's own "
            "start or its route, or longer"
        )
    prepared: list[PlanningState] = []
    generator = torch.Generator().manual_seed(seed)
    tasks = []
    for course_name, entries in by_course.items():
        per_episode = max(1, math.ceil(states / len(entries)))
        for entry in entries:
            tasks.append((course_name, entry, per_episode))
    done, total = 0, states * len(by_course)
    for course_name, entry, per_episode in tasks:
        episode = load_episode(dataset / entry.file)
        course = Course.model_validate(episode.metadata["course"])
        oracle = MujocoOracle(course, threads=torch.get_num_threads())
        period = oracle.params.control_period
        steps = round(settings.horizon / period)
        cost = NavigationCost(course, CostMap.from_settings(course, settings), settings)
        draw = candidate_sampler(settings, period, samples, seed, generator)
        indices = state_indices(episode.steps, history_length + 1, steps, per_episode)
        for index in indices:
            if sum(1 for s in prepared if s.course_name == course_name) >= states:
                break
            history = history_at(episode, index, history_length)
            controls = draw(episode, index, history)
            true_terms, true = costs_of(
                cost, oracle.rollout(episode["physics_state"][index], controls)
            )
            history.physics_state = episode["physics_state"][index]  # for the oracle only
            prepared.append(
                PlanningState(
                    course_name,
                    course,
                    entry.file,
                    index,
                    cost,
                    history,
                    controls,
                    true_terms,
                    true,
                )
            )
            done += 1
            if progress is not None:
                progress(done, total)
    if not prepared:
        raise UserError(
            f"dataset {dataset}: no episode is long enough for a {settings.horizon:g} s horizon"
        )
    return prepared


def predicted_costs(
    state: PlanningState, model: BatchedDynamics
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """``model``'s cost terms and costs ``[M]`` (m) of ``state``'s candidates."""
    belief = model.belief(state.history)
    with torch.inference_mode():
        prediction = model.rollout(belief, state.controls)
    return costs_of(state.cost, prediction)


def score_costs(
    state: PlanningState, predicted_terms: dict[str, np.ndarray], predicted: np.ndarray
) -> dict:
    """The record of predicted cost terms and costs ``[M]`` at one prepared state:
    ``spearman``, ``regret``, ``top10``, ``cost_bias``, ``cost_error``, ``terms`` and
    ``parts`` (the module docstring)."""
    true = state.true
    choice = int(np.argmin(predicted))
    bias, error = bias_and_error(predicted - true)
    return {
        "spearman": spearman(predicted, true),
        "regret": float(true[choice] - true.min()),
        "top10": bool(true[choice] <= state.threshold),
        "cost_bias": bias,
        "cost_error": error,
        "terms": term_breakdown(predicted_terms, state.true_terms, true),
        "parts": term_breakdown(predicted_terms, state.true_terms, true, PREDICTION_PARTS),
    }


def score_state(state: PlanningState, model: BatchedDynamics) -> dict:
    """One model's record at one prepared state (``score_costs``)."""
    return score_costs(state, *predicted_costs(state, model))


def costs_at_states(
    prepared: list[PlanningState],
    factory: DynamicsFactory,
    progress: Callable[[], None] | None = None,
) -> list[tuple[dict[str, np.ndarray], np.ndarray]]:
    """``predicted_costs`` of one model at every prepared state (``factory`` called once
    per episode, as a controller builds its dynamics once per course); ``progress`` is
    called after each state."""
    costs, episode, model = [], None, None
    for state in prepared:
        if state.episode != episode:
            episode, model = state.episode, factory(state.course)
        costs.append(predicted_costs(state, model))
        if progress is not None:
            progress()
    return costs


def score_states(
    prepared: list[PlanningState],
    factory: DynamicsFactory,
    progress: Callable[[], None] | None = None,
) -> list[dict]:
    """``score_costs`` of one model at every prepared state (``costs_at_states``)."""
    costs = costs_at_states(prepared, factory, progress)
    return [score_costs(state, *cost) for state, cost in zip(prepared, costs, strict=True)]


def history_needed(models: dict[str, DynamicsFactory], dataset: Path) -> int:
    """As many steps of history as the longest-remembering of ``models`` needs on
    ``dataset``'s first course (at least one)."""
    from tensegrity_mpc.data.episode import load_episode

    manifest = read_manifest(dataset)
    if not manifest.episodes:
        raise UserError(f"dataset {dataset}: no episodes")
    first = Course.model_validate(
        load_episode(dataset / manifest.episodes[0].file).metadata["course"]
    )
    return max([getattr(factory(first), "command_history", 0) for factory in models.values()] + [1])


def evaluate_planning(
    models: dict[str, DynamicsFactory],
    dataset: Path,
    states: int = 10,
    samples: int = 128,
    seed: int = 0,
    preset: str = "tuned",
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """The planning-relevant accuracy of ``models`` on ``dataset``'s episodes (see the
    module docstring): ``{"models": {name: {course: metrics}}, "states": [...]}``."""
    manifest = read_manifest(dataset)
    history_length = history_needed(models, dataset)
    # One tick per state drawn and per state scored by each model.
    total = states * len({entry.course for entry in manifest.episodes}) * (1 + len(models))
    done = 0

    def tick(*_) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(min(done, total), total)

    prepared = prepare_states(dataset, states, samples, seed, preset, history_length, tick)
    scores = {name: score_states(prepared, factory, tick) for name, factory in models.items()}
    return planning_results(prepared, scores, dataset, samples, seed, preset)


def planning_results(
    prepared: list[PlanningState],
    scores: dict[str, list[dict]],
    dataset: Path,
    samples: int,
    seed: int,
    preset: str,
) -> dict:
    """``evaluate_planning``'s result from its prepared states and each model's per-state
    records (``{name: [score_costs record per state]}``, in the order of ``prepared``)."""
    settings = MPPIOptions(preset=preset, samples=samples).settings()
    models = list(scores)
    names = {}
    for state in prepared:
        names.setdefault(state.course_name, state.course.name)
    labels = course_labels(names)
    per_state = []
    for k, state in enumerate(prepared):
        record = {
            "course": labels[state.course_name],
            "episode": state.episode,
            "index": state.index,
            "spread": state.spread,
        }
        for name in models:
            record[name] = scores[name][k]
        per_state.append(record)
    return {
        "dataset": str(dataset),
        "paired": paired_comparison(per_state, list(models), [*labels.values(), "all"]),
        "samples": samples,
        "horizon_s": settings.horizon,
        "preset": preset,
        "seed": seed,
        "models": summarise(per_state, list(models), [*labels.values(), "all"]),
        "model_names": list(models),  # the order: the JSON's keys are sorted
        "states": per_state,
    }


def summarise(per_state: list[dict], models: list[str], courses: list[str]) -> dict:
    """``{model: {course: medians over its states}}`` from the per-state records."""
    summary: dict[str, dict] = {}
    for name in models:
        summary[name] = {}
        for course_name in courses:
            chosen = states_on(per_state, course_name)
            rows = [s[name] for s in chosen]
            if not rows:
                continue
            summary[name][course_name] = {
                "states": len(rows),
                "spearman": float(np.median([r["spearman"] for r in rows])),
                "regret": float(np.median([r["regret"] for r in rows])),
                "top10": float(np.mean([r["top10"] for r in rows])),
                "cost_bias": float(np.median([r["cost_bias"] for r in rows])),
                "cost_error": float(np.median([r["cost_error"] for r in rows])),
                "spread": float(np.median([s["spread"] for s in chosen])),
                **{
                    key: {
                        term: {
                            metric: float(np.median([r[key][term][metric] for r in rows]))
                            for metric in TERM_METRICS
                        }
                        for term in rows[0].get(key, {})
                    }
                    for key in ("terms", "parts")
                },
            }
    return summary


#: What must agree for two runs' per-state records to be of the same states and candidates.
SAME_CANDIDATES = ("samples", "horizon_s", "preset", "seed")


def read_planning(path: Path) -> dict:
    """An earlier run's ``planning.json``, checked enough to merge (``UserError`` if not)."""
    try:
        results = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserError(f"--reuse {path}: not a readable planning.json ({error})") from None
    needed = ("dataset", "models", "states", *SAME_CANDIDATES)
    if (
        not isinstance(results, dict)
        or any(key not in results for key in needed)
        or not all(
            isinstance(state, dict) and all(name in state for name in results["models"])
            for state in results["states"]
        )
    ):
        raise UserError(f"--reuse {path}: not an evaluate-planning result (planning.json)")
    return results


def check_reusable(earlier: dict, path: Path, dataset: Path | str, **settings) -> None:
    """Refuse an earlier run whose states or candidates cannot be this run's: another
    dataset, or another value of any of ``settings`` (``samples=128, seed=0, ...``)."""
    if Path(earlier["dataset"]).resolve() != Path(dataset).resolve():
        raise UserError(f"--reuse {path}: its states come from {earlier['dataset']}, not {dataset}")
    for key, value in settings.items():
        if earlier[key] != value:
            raise UserError(f"--reuse {path}: it has {key} {earlier[key]}, this run {value}")


def merge_planning(earlier: list[tuple[Path, dict]], results: dict) -> dict:
    """``results`` with the models of ``earlier`` runs (their paths and results) put first,
    their per-state records joined to this run's, the summary and the paired comparison
    remade: the same states and candidates are scored once per model, not once per run.
    Refused (``UserError``) where the runs differ in their states or candidates."""
    merged = [dict(record) for record in results["states"]]
    keys = [(s["course"], s["episode"], s["index"]) for s in merged]
    names: list[str] = []
    for path, run in earlier:
        check_reusable(
            run, path, results["dataset"], **{key: results[key] for key in SAME_CANDIDATES}
        )
        if [(s["course"], s["episode"], s["index"]) for s in run["states"]] != keys:
            raise UserError(
                f"--reuse {path}: its states are not this run's (another --states, or models "
                "that remember another length of history)"
            )
        for name in run.get("model_names", sorted(run["models"])):
            if name in names or name in results["models"]:
                raise UserError(f"--reuse {path}: model name {name!r} given twice")
            names.append(name)
            for record, earlier_record in zip(merged, run["states"], strict=True):
                record[name] = earlier_record[name]
    models = [*names, *results["model_names"]]
    courses = list(next(iter(results["models"].values())))
    return {
        **results,
        "paired": paired_comparison(merged, models, courses),
        "models": summarise(merged, models, courses),
        "model_names": models,
        "states": merged,
    }


def states_on(per_state: list[dict], course_name: str) -> list[dict]:
    """The per-state records of one course label (every record for ``"all"``)."""
    return [s for s in per_state if course_name in ("all", s["course"])]


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign-test p-value of ``wins`` against ``losses`` (ties left out;
    1.0 when there are none of either)."""
    if wins + losses == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(wins, wins + losses, 0.5).pvalue)


def paired_comparison(per_state: list[dict], models: list[str], courses: list[str]) -> list[dict]:
    """Every model after the first against the first, on the same states: per course (and
    ``all``) the states where its Spearman is higher, lower and equal, the median of its
    Spearman less the first's, and the sign test's p-value. Empty with one model."""
    if len(models) < 2:
        return []
    rows = []
    reference = models[0]
    for name in models[1:]:
        for course_name in courses:
            chosen = states_on(per_state, course_name)
            if not chosen:
                continue
            difference = np.array([s[name]["spearman"] - s[reference]["spearman"] for s in chosen])
            higher, lower = int((difference > 0).sum()), int((difference < 0).sum())
            rows.append(
                {
                    "model": name,
                    "against": reference,
                    "course": course_name,
                    "states": len(chosen),
                    "spearman_higher": higher,
                    "spearman_lower": lower,
                    "spearman_equal": len(chosen) - higher - lower,
                    "spearman_difference": float(np.median(difference)),
                    "sign_test_p": sign_test(higher, lower),
                }
            )
    return rows


def write_planning(results: dict, out: Path) -> dict[str, Path]:
    """``planning.json``, ``planning.csv``, ``planning.md`` and ``planning.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"planning.{name}" for name in ("json", "csv", "md", "png")}
    write_json_atomic(paths["json"], results)
    # The CSV keeps one row per model and course; the per-term medians are in the JSON.
    rows = [
        {
            "model": model,
            "course": course,
            **{k: v for k, v in metrics.items() if k not in ("terms", "parts")},
        }
        for model, courses in results["models"].items()
        for course, metrics in courses.items()
    ]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["model", "course", "states", *PLANNING_METRICS])
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(paths["csv"], buffer.getvalue())
    lines = [
        f"Planning-relevant accuracy: {results['samples']} candidates of "
        f"{results['horizon_s']:g} s per state, {results['preset']} preset, seed "
        f"{results['seed']}; medians over states.\n",
        f"| model | course | states | {PLANNING_HEADER} |",
        "|---|---|---|" + "---|" * len(PLANNING_METRICS),
    ]
    for row in rows:
        lines.append(
            f"| {row['model']} | {row['course']} | {row['states']} | {planning_cells(row)} |"
        )
    paired = results.get("paired") or []
    if paired:
        lines += [
            "",
            "Paired, state by state: each model's Spearman against the first model's on the "
            "same states (sign test, two-sided, ties left out).\n",
            "| model | against | course | states | higher | lower | equal "
            "| median difference | sign-test p |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in paired:
            lines.append(
                f"| {row['model']} | {row['against']} | {row['course']} | {row['states']} "
                f"| {row['spearman_higher']} | {row['spearman_lower']} | "
                f"{row['spearman_equal']} | {row['spearman_difference']:+.2f} | "
                f"{row['sign_test_p']:.3g} |"
            )
    lines += term_table(results)
    write_text_atomic(paths["md"], "\n".join(lines) + "\n")
    _plot(results, paths["png"])
    return paths


def term_table(results: dict) -> list[str]:
    """The Markdown lines of the per-term table over all states (none for results written
    before the breakdown existed); per course it is in the JSON."""
    rows = [
        (model, term if key == "terms" else f"all {term} terms", metrics)
        for model, courses in results["models"].items()
        for key in ("terms", "parts")
        for term, metrics in courses.get("all", {}).get(key, {}).items()
    ]
    if not rows:
        return []
    lines = [
        "",
        "Per term of the navigation cost, all states (medians): the term's own cost error "
        "about its bias, and the Spearman of MuJoCo's costs with only that term taken from "
        "the model.\n",
        "| model | term | cost error about its bias (m) | Spearman with only this term wrong |",
        "|---|---|---|---|",
    ]
    for model, term, metrics in rows:
        lines.append(
            f"| {model} | {term} | {metrics['cost_error']:.3f} | {metrics['spearman_alone']:.2f} |"
        )
    return lines


def _plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tensegrity_mpc.io import atomic_output_path

    courses = sorted({s["course"] for s in results["states"]})
    models = list(results["models"])
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / max(1, len(models))
    for k, name in enumerate(models):
        for metric, ax in zip(("spearman", "regret"), axes, strict=True):
            data = [
                [s[name][metric] for s in results["states"] if s["course"] == c] for c in courses
            ]
            positions = np.arange(len(courses)) + (k - (len(models) - 1) / 2) * width
            parts = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True)
            for box in parts["boxes"]:
                box.set_facecolor(f"C{k}")
            ax.plot([], [], color=f"C{k}", lw=6, label=name)
    for ax, label in zip(
        axes, ("Spearman rank correlation with MuJoCo", "top-1 regret (m)"), strict=True
    ):
        ax.set_xticks(np.arange(len(courses)), courses, rotation=20)
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    with atomic_output_path(path) as temporary:
        figure.savefig(temporary, dpi=90)
    plt.close(figure)


class PlanningSelection:
    """The planning-relevant accuracy of the model in training: MPPI's candidates at the
    states of a dataset of controller episodes, with MuJoCo's costs of them computed once
    (``experiments.planning.prepare_states``, ``config``'s states, samples and preset,
    seeded by ``config.seed``), so that each validation only rolls the model out
    (``model.train.train``'s ``planning_score``; ``config`` a ``TrainConfig``)."""

    def __init__(self, episodes: Path, config) -> None:
        from tensegrity_mpc.data.collect import check_training_courses

        # Checked from the manifest (collect's own check), before MuJoCo's costs (minutes):
        # a model chosen on a held-out course would be tuned to it.
        courses = sorted({entry.course for entry in read_manifest(episodes).episodes})
        try:
            check_training_courses(courses)
        except UserError as error:
            raise UserError(f"--planning-episodes {episodes}: {error}") from None
        self.samples = config.planning_samples
        self.states = prepare_states(
            episodes,
            config.planning_states,
            config.planning_samples,
            config.seed,
            config.planning_preset,
            history_length=max(1, config.model.command_history),
        )

    def __call__(self, model) -> float:
        """The median over the states of the rank correlation of ``model``'s costs of the
        candidates with MuJoCo's."""
        from tensegrity_mpc.model.dynamics import GNNDynamics

        records = score_states(self.states, lambda course: GNNDynamics(model, course, self.samples))
        return float(np.median([record["spearman"] for record in records]))
