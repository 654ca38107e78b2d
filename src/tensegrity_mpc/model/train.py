"""Training the GNN on multi-step rollouts: ``tensegrity-mpc train``.

Each optimiser step samples windows from the training episodes, turns robot and
environment together by a random angle about z, adds noise to the input positions, and
rolls the model out for the curriculum's number of calls (``h`` steps each) from the
observed belief. The loss, summed over calls, is the MSE of the normalised velocity
changes plus ``rest_weight`` times that of the normalised rest-length changes plus
``position_weight`` times the squared position error in centimetres. Targets are taken
relative to the model's own input state, so later calls learn to undo earlier drift.

With ``ranking_weight > 0``, ``ranking_groups x ranking_candidates`` rows of each batch are
groups of candidates that ``collect-candidates`` played from one recorded state (one
history, rotation and input noise per group, as MPPI's candidates share theirs), and the loss adds
``ranking_weight`` times the squared error (in centimetres) of each candidate's end caps
*relative to its group's mean*. That is the part of the prediction by which MPPI ranks its
candidates; an error shared by the whole group (a bias) does not change the ranking and is
left to the other terms.

With ``turn_weight > 0`` the loss adds ``turn_weight`` times the squared error of the
robot's heading about z (``model.metrics.turn_error``, in units of ``TURN_SCALE``, one
degree) at every predicted step: how far a candidate turns is what the models tell apart
worst (``benchmarks/candidate_outcomes.py``), and the end caps' error weighs it little.

Every ``validate_every`` steps a 2 s rollout error on validation episodes (split by
episode) is measured, and with ``--planning-episodes`` also how the model ranks MPPI's
candidates at those episodes' states (``experiments.planning.PlanningSelection``);
``best.pt`` keeps the best by the config's ``selection_metric``, ``latest.pt`` the latest
(with the optimiser, for ``--resume``). Batches are drawn from ``(seed, step)``, so a resumed run
continues exactly as an uninterrupted one would.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tensegrity_mpc.courses import Course
from tensegrity_mpc.data.windows import TrajectoryDataset
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import write_text_atomic
from tensegrity_mpc.model.checkpoint import read_checkpoint, save_checkpoint
from tensegrity_mpc.model.config import TrainConfig
from tensegrity_mpc.model.contact_windows import (
    obstacle_contact_steps,
    sampling_probabilities,
    windows_in_contact,
)
from tensegrity_mpc.model.dynamics import GNNModel, state_from_history
from tensegrity_mpc.model.environment import (
    EnvironmentTensors,
    stack_environments,
)
from tensegrity_mpc.model.graph import RobotState
from tensegrity_mpc.model.metrics import horizon_errors, turn_error
from tensegrity_mpc.provenance import provenance, robot_parameters_dict
from tensegrity_mpc.robot import RobotParameters

POSITION_SCALE = 0.01  # m: the position loss is in units of this
TURN_SCALE = math.radians(1.0)  # rad: the turn loss is in units of this


@dataclass
class Batch:
    state: RobotState
    true_end_caps: torch.Tensor  # [B, 6, 3] at the start, noise-free
    future_commands: torch.Tensor  # [B, T, 6]
    future_end_caps: torch.Tensor  # [B, T, 6, 3]
    future_rest_lengths: torch.Tensor  # [B, T, 6]
    environment: EnvironmentTensors
    episodes: list[str]
    groups: torch.Tensor | None = None  # [G, K] rows: candidates played from one state


def refuse_held_out_courses(dataset: TrajectoryDataset) -> None:
    """Episodes on a course kept out of training (``collect --evaluation`` data) must not
    be trained on: their held-out errors would mean nothing."""
    for episode in dataset.episodes:
        if not episode.course.get("training", True):
            raise UserError(
                f"episode {episode.name} is on course {episode.course_name}, which is kept "
                "out of training (evaluation data); leave its dataset out"
            )


def _rotation_matrices(angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    rotation = np.zeros((len(angles), 3, 3))
    rotation[:, 0, 0], rotation[:, 0, 1], rotation[:, 1, 0], rotation[:, 1, 1] = c, -s, s, c
    rotation[:, 2, 2] = 1.0
    return rotation


class WindowSampler:
    """Draws training or validation batches from a set of episodes."""

    def __init__(
        self,
        dataset: TrajectoryDataset,
        episode_ids: list[int],
        config: TrainConfig,
        params: RobotParameters,
        surfaces: int,
    ) -> None:
        self.dataset, self.episode_ids, self.config, self.params = (
            dataset,
            episode_ids,
            config,
            params,
        )
        self.history = max(2, config.model.command_history)
        self._indices: dict[int, np.ndarray] = {}
        self._probabilities: dict[int, np.ndarray] = {}
        self._in_contact: dict[int, np.ndarray] = {}
        self._contact_flags: list[np.ndarray] | None = None
        self._groups: dict[int, list[np.ndarray]] = {}
        self.environments = {
            i: config.model.environment(
                Course.model_validate(dataset.episodes[i].course), surfaces=surfaces
            ).to("cpu", torch.float32)
            for i in episode_ids
        }

    def index(self, steps: int) -> np.ndarray:
        if steps not in self._indices:
            self._indices[steps] = self.dataset.window_index(self.episode_ids, self.history, steps)
            if len(self._indices[steps]) == 0:
                raise UserError(f"no episode is long enough for {steps} step windows")
        return self._indices[steps]

    def contact_flags(self) -> list[np.ndarray]:
        """Per dataset episode (``[T + 1]`` bool): the observations at which the robot
        touches a wall or a ceiling (``contact_windows``); computed once, for this
        sampler's episodes only (the others stay empty)."""
        if self._contact_flags is None:
            flags = [np.zeros(0, dtype=bool) for _ in self.dataset.episodes]
            for i in self.episode_ids:
                episode = self.dataset.episodes[i]
                flags[i] = obstacle_contact_steps(
                    episode.end_caps,
                    Course.model_validate(episode.course),
                    self.params.rod_radius,
                    self.params.end_cap_radius,
                    self.config.contact_margin,
                )
            self._contact_flags = flags
        return self._contact_flags

    def in_contact(self, steps: int) -> np.ndarray:
        """``[N]`` bool: which of ``index(steps)``'s windows are in contact (computed once)."""
        if steps not in self._in_contact:
            self._in_contact[steps] = windows_in_contact(
                self.contact_flags(), self.index(steps), steps
            )
        return self._in_contact[steps]

    def contact_share(self, steps: int) -> float:
        """The share of this sampler's ``steps``-step windows that are in contact."""
        return float(self.in_contact(steps).mean())

    def contact_share_drawn(self, steps: int) -> float:
        """The share of this sampler's draws of ``steps``-step windows that are in
        contact (contact weights and dataset shares included)."""
        in_contact = self.in_contact(steps)
        probabilities = self.probabilities(steps)
        if probabilities is None:
            return float(in_contact.mean())
        return float(probabilities[in_contact].sum())

    def probabilities(self, steps: int) -> np.ndarray | None:
        """Draw probabilities of the ``steps``-step windows; ``None`` for uniform draws."""
        shares = self.config.dataset_shares
        if self.config.contact_weight == 1.0 and shares is None:
            return None
        if steps not in self._probabilities:
            index = self.index(steps)
            if self.config.contact_weight == 1.0:
                in_contact = np.zeros(len(index), dtype=bool)  # no contact flags needed
            else:
                in_contact = self.in_contact(steps)
            folders = np.array([episode.dataset for episode in self.dataset.episodes])
            self._probabilities[steps] = sampling_probabilities(
                in_contact, self.config.contact_weight, folders[index[:, 0]], shares
            )
        return self._probabilities[steps]

    def batch(
        self,
        rows: np.ndarray,
        steps: int,
        rng: np.random.Generator | None,
        noise: float,
        shared: np.ndarray | None = None,
        groups: torch.Tensor | None = None,
    ) -> Batch:
        """The windows at ``rows`` (``[B, 2]``, ``index``'s), turned and noised with ``rng``
        (none: as recorded); with ``shared`` ``[B]``, row ``i`` takes row ``shared[i]``'s
        history, rotation and noise (a candidate group, ``groups`` ``[G, K]``)."""
        arrays = self.dataset.batch(rows, self.history, steps)
        if shared is not None:
            # A group's candidates start from one observation, as MPPI's do (their branch
            # points were observed with noise of their own).
            for key in ("history_end_caps", "history_rest_lengths", "history_commands"):
                arrays[key] = arrays[key][shared]
        history_caps = arrays["history_end_caps"][:, -2:]
        future_caps = arrays["future_end_caps"]
        environment = stack_environments([self.environments[int(e)] for e in rows[:, 0]])
        if rng is not None and self.config.rotation_augmentation:
            angles = rng.uniform(-np.pi, np.pi, len(rows))
            rotation = _rotation_matrices(angles if shared is None else angles[shared])
            history_caps = np.einsum("bij,bknj->bkni", rotation, history_caps)
            future_caps = np.einsum("bij,bknj->bkni", rotation, future_caps)
            environment = environment.rotated_about_z(torch.from_numpy(rotation).float())
        true_start = history_caps[:, -1].copy()
        if rng is not None and noise > 0:
            draws = rng.normal(0.0, noise, history_caps.shape)
            history_caps = history_caps + (draws if shared is None else draws[shared])
        h = self.config.model
        state = state_from_history(
            history_caps,
            arrays["history_rest_lengths"][:, -1],
            arrays["history_commands"],
            h.command_history,
            self.params.control_period,
        )
        return Batch(
            state=state,
            true_end_caps=torch.as_tensor(true_start, dtype=torch.float32),
            future_commands=torch.as_tensor(arrays["future_commands"], dtype=torch.float32),
            future_end_caps=torch.as_tensor(future_caps, dtype=torch.float32),
            future_rest_lengths=torch.as_tensor(arrays["future_rest_lengths"], dtype=torch.float32),
            environment=environment,
            episodes=sorted({self.dataset.episodes[int(e)].name for e in rows[:, 0]}),
            groups=groups,
        )

    def candidate_groups(self, steps: int) -> list[np.ndarray]:
        """This sampler's groups of candidates played from one state (episode ids, at least
        ``ranking_candidates`` each) whose ``steps``-step window at the branch fits."""
        if steps not in self._groups:
            members: dict[tuple[int, int], list[int]] = {}
            for i in self.episode_ids:
                episode = self.dataset.episodes[i]
                if episode.branch_group is None or episode.branch_sample is None:
                    continue
                if episode.branch_sample < self.history - 1:
                    continue
                if episode.commands.shape[0] - episode.branch_sample < steps:
                    continue  # too short (a branch that diverged is empty)
                members.setdefault(episode.branch_group, []).append(i)
            self._groups[steps] = [
                np.array(ids)
                for _, ids in sorted(members.items())
                if len(ids) >= self.config.ranking_candidates
            ]
        return self._groups[steps]

    def require_candidate_groups(self, steps: int) -> list[np.ndarray]:
        """``candidate_groups(steps)``; ``UserError`` when there are none."""
        groups = self.candidate_groups(steps)
        if not groups:
            seconds = steps * self.params.control_period
            raise UserError(
                f"ranking_weight > 0: the training episodes hold no "
                f"{self.config.ranking_candidates} candidates played from one state with a "
                f"{seconds:g} s window (give a collect-candidates dataset)"
            )
        return groups

    def _group_rows(
        self, rng: np.random.Generator, steps: int, first: int
    ) -> tuple[np.ndarray, np.ndarray, torch.Tensor]:
        """``(rows [G K, 2], shared [G K], groups [G, K])`` of ``ranking_groups`` random
        candidate groups, the batch's rows from ``first`` on: ``shared`` the row whose
        history, rotation and noise each row takes (its group's first)."""
        groups = self.require_candidate_groups(steps)
        count, per_group = self.config.ranking_groups, self.config.ranking_candidates
        chosen = rng.choice(len(groups), size=count, replace=len(groups) < count)
        rows = []
        for g in chosen:
            for i in rng.choice(groups[g], size=per_group, replace=False):
                rows.append((int(i), self.dataset.episodes[int(i)].branch_sample))
        layout = first + np.arange(count * per_group).reshape(count, per_group)
        shared = np.repeat(layout[:, 0], per_group)
        return np.array(rows, dtype=int).reshape(-1, 2), shared, torch.from_numpy(layout)

    def random_batch(self, rng: np.random.Generator, calls: int) -> Batch:
        steps = calls * self.config.model.horizon
        index = self.index(steps)
        probabilities = self.probabilities(steps)
        grouped = 0
        if self.config.ranking_weight > 0:
            grouped = self.config.ranking_groups * self.config.ranking_candidates
        size = self.config.batch_size - grouped
        if probabilities is None:  # uniform: the draws of every run before contact weights
            rows = index[rng.integers(len(index), size=size)]
        else:
            rows = index[rng.choice(len(index), size=size, p=probabilities)]
        if not grouped:
            return self.batch(rows, steps, rng, self.config.input_noise)
        group_rows, shared, groups = self._group_rows(rng, steps, size)
        shared = np.concatenate([np.arange(size), shared])
        return self.batch(
            np.concatenate([rows, group_rows]),
            steps,
            rng,
            self.config.input_noise,
            shared=shared,
            groups=groups,
        )


def targets_for_call(
    batch: Batch, call: int, horizon: int, input_state: RobotState, dt: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """True velocity changes ``[B, h, 6, 3]``, rest changes ``[B, h, 6]`` and positions
    ``[B, h, 6, 3]`` for call ``call``, relative to the model's input state."""
    window = slice(call * horizon, (call + 1) * horizon)
    positions = batch.future_end_caps[:, window]
    previous = batch.true_end_caps if call == 0 else batch.future_end_caps[:, call * horizon - 1]
    all_positions = torch.cat([previous.unsqueeze(1), positions], dim=1)
    velocities = (all_positions[:, 1:] - all_positions[:, :-1]) / dt
    with_input = torch.cat([input_state.velocities.unsqueeze(1), velocities], dim=1)
    velocity_change = with_input[:, 1:] - with_input[:, :-1]
    rest = batch.future_rest_lengths[:, window]
    with_rest = torch.cat([input_state.rest_lengths.unsqueeze(1), rest], dim=1)
    rest_change = with_rest[:, 1:] - with_rest[:, :-1]
    return velocity_change, rest_change, positions


def ranking_error(
    predicted: torch.Tensor, true: torch.Tensor, groups: torch.Tensor
) -> torch.Tensor:
    """Mean squared error (in ``POSITION_SCALE`` units) of the end caps ``[B, h, 6, 3]``
    relative to their group's mean, over the rows of ``groups`` ``[G, K]``: what tells the
    candidates of one state apart, without the error they share."""
    predicted, true = predicted[groups], true[groups]  # [G, K, h, 6, 3]
    relative = (predicted - predicted.mean(1, keepdim=True)) - (true - true.mean(1, keepdim=True))
    return ((relative / POSITION_SCALE) ** 2).mean()


def rollout_loss(
    model: GNNModel,
    batch: Batch,
    calls: int,
    config: TrainConfig,
    parts: dict[str, float] | None = None,
) -> torch.Tensor:
    """The training loss of ``calls`` autoregressive calls (the module docstring);
    ``parts``, if given, receives the weighted ranking and turn terms' shares of it
    (``ranking``, ``turn``)."""
    h = model.horizon
    ranking = batch.state.end_caps.new_zeros(())
    turn = batch.state.end_caps.new_zeros(())
    state = batch.state
    total = batch.state.end_caps.new_zeros(())
    for call in range(calls):
        output = model.step(
            state, batch.future_commands[:, call * h : (call + 1) * h], batch.environment
        )
        velocity_change, rest_change, positions = targets_for_call(batch, call, h, state, model.dt)
        velocity_target = model.normalizers["velocity_change"](velocity_change)
        rest_target = model.normalizers["rest_change"](rest_change.unsqueeze(-1)).squeeze(-1)
        total = total + ((output.velocity_change - velocity_target) ** 2).mean()
        total = total + config.rest_weight * ((output.rest_change - rest_target) ** 2).mean()
        position_error = ((output.end_caps - positions) / POSITION_SCALE) ** 2
        total = total + config.position_weight * position_error.mean()
        if batch.groups is not None and config.ranking_weight > 0:
            term = config.ranking_weight * ranking_error(output.end_caps, positions, batch.groups)
            total = total + term
            ranking = ranking + term.detach()
        if config.turn_weight > 0:
            term = (
                config.turn_weight * (turn_error(output.end_caps, positions) / TURN_SCALE**2).mean()
            )
            total = total + term
            turn = turn + term.detach()
        state = output.state
    if parts is not None:
        parts["ranking"] = ranking.item() / calls
        parts["turn"] = turn.item() / calls
    return total / calls


def accumulate_normalizers(model: GNNModel, sampler: WindowSampler, config: TrainConfig) -> None:
    """One pass over ``normalizer_batches`` batches into the normalisers' statistics."""
    rng = np.random.default_rng([config.seed, 10**9])
    for _ in range(config.normalizer_batches):
        batch = sampler.random_batch(rng, calls=1)
        h = model.horizon
        graph = model.graph(batch.state, batch.future_commands[:, :h], batch.environment)
        model.accumulate_statistics(graph)
        velocity_change, rest_change, _ = targets_for_call(batch, 0, h, batch.state, model.dt)
        model.normalizers["velocity_change"].accumulate(velocity_change)
        model.normalizers["rest_change"].accumulate(rest_change.unsqueeze(-1))


@torch.no_grad()
def validation_errors(
    model: GNNModel, sampler: WindowSampler, rows: np.ndarray, steps: int, chunk: int = 64
) -> tuple[float, float]:
    """Mean ``e_pos`` (m) and ``e_rot`` (rad) over ``steps``-step rollouts from ``rows``."""
    e_pos, e_rot, count = 0.0, 0.0, 0
    for start in range(0, len(rows), chunk):
        part = rows[start : start + chunk]
        batch = sampler.batch(part, steps, None, 0.0)
        prediction = model.rollout(batch.state, batch.future_commands, batch.environment)
        position, rotation = horizon_errors(
            prediction.end_caps, batch.future_end_caps, model.params.rod_length
        )
        e_pos += float(position.mean()) * len(part)
        e_rot += float(rotation.mean()) * len(part)
        count += len(part)
    return e_pos / count, e_rot / count


def better(measured: dict, best: dict, metric: str) -> bool:
    """Whether a validation's ``measured`` errors beat ``best``'s by ``metric``: the lower
    ``e_pos``, or the higher ``spearman`` (a ``best`` without one is beaten)."""
    if metric == "spearman":
        return measured["spearman"] > best.get("spearman", -math.inf)
    return measured["e_pos"] < best["e_pos"]


#: Builds the planning-accuracy score of a training run from its planning episodes and
#: config: a callable ``GNNModel -> median Spearman`` (``experiments.planning.
#: PlanningSelection``, passed in by the command line: the model package never imports
#: the simulator or the experiments).
PlanningScoreFactory = Callable[[Path, TrainConfig], Callable[[GNNModel], float]]


def calls_at(config: TrainConfig, step: int) -> int:
    for stage in config.curriculum:
        if step < stage.until_step:
            return stage.calls
    return config.curriculum[-1].calls


def stage_calls(config: TrainConfig) -> list[int]:
    """The calls per rollout of every curriculum stage that ``config.steps`` reaches."""
    calls, start = [], 0
    for stage in config.curriculum:
        if start < config.steps:
            calls.append(stage.calls)
        start = stage.until_step
    return calls


_STEP_PARAMETER = re.compile(r"^network\.(?:edge|node)_updates\.(\d+)\.")


def in_added_step(name: str, initial_steps: int) -> bool:
    """Is parameter ``name`` (a GNN ``state_dict`` key) in a message-passing step that
    deepening a model of ``initial_steps`` steps added?"""
    match = _STEP_PARAMETER.match(name)
    return match is not None and int(match[1]) >= initial_steps


def message_passing_steps_in(state_dict: dict[str, torch.Tensor]) -> int:
    """How many message-passing steps a GNN's ``state_dict`` holds."""
    steps = {int(match[1]) for key in state_dict if (match := _STEP_PARAMETER.match(key))}
    return max(steps) + 1 if steps else 0


def load_initial_weights(
    model: GNNModel, initial_checkpoint: Path, config: TrainConfig
) -> int | None:
    """``initial_checkpoint``'s weights and normalisers into ``model`` (fine-tuning).

    With ``config.deepen_initial`` the checkpoint may hold fewer message-passing steps
    than ``model``: its steps fill the first ones, the rest start as the identity
    (``EncodeProcessDecode.make_identity_steps``), and the number of steps it held is
    returned (``None`` where nothing was added). One-line ``UserError`` when the shapes do
    not fit.
    """
    state = read_checkpoint(initial_checkpoint)["state_dict"]
    mismatch = UserError(
        f"initial checkpoint {initial_checkpoint}: its model does not match the training "
        "config's (variant and [model] must be the same"
        + (", but for more message-passing steps)" if config.deepen_initial else ")")
    )
    steps = config.model.message_passing_steps
    initial_steps = message_passing_steps_in(state) if config.deepen_initial else steps
    if initial_steps > steps:
        raise UserError(
            f"initial checkpoint {initial_checkpoint}: {initial_steps} message-passing steps, "
            f"more than [model]'s {steps} (deepen_initial adds steps, it does not remove them)"
        )
    if initial_steps in (0, steps):  # nothing to add (or nothing to add to): a plain load
        try:
            model.load_state_dict(state)
        except RuntimeError:
            raise mismatch from None
        return None
    own = model.state_dict()
    missing = set(own) - set(state)
    expected = {key for key in own if in_added_step(key, initial_steps)}
    fits = missing == expected and set(state) <= set(own)
    if not fits or any(state[key].shape != own[key].shape for key in state):
        raise mismatch
    model.load_state_dict(state, strict=False)
    model.network.make_identity_steps(initial_steps)
    return initial_steps


def parameter_groups(model: GNNModel, config: TrainConfig, initial_steps: int | None) -> list[dict]:
    """The optimiser's parameter groups: one, or with ``added_steps_learning_rate`` two
    (the steps that deepening added, at their own rate; ``base_lr`` is each group's rate
    before the decay)."""
    rate = config.added_steps_learning_rate
    if initial_steps is None or rate is None:
        return [{"params": list(model.parameters()), "lr": config.learning_rate}]
    added, kept = [], []
    for name, parameter in model.named_parameters():
        (added if in_added_step(name, initial_steps) else kept).append(parameter)
    return [
        {"params": kept, "lr": config.learning_rate, "base_lr": config.learning_rate},
        {"params": added, "lr": rate, "base_lr": rate},
    ]


def learning_rate_schedule(
    optimizer: torch.optim.Optimizer, config: TrainConfig, step: int
) -> torch.optim.lr_scheduler.LambdaLR:
    """Exponential decay from ``learning_rate`` to ``final_learning_rate`` over
    ``config.steps`` (flat after), as torch's ``LambdaLR``, set for training step ``step``
    (a resumed run continues where it stopped)."""
    ratio = config.final_learning_rate / config.learning_rate
    for group in optimizer.param_groups:
        # Checkpoints written before the scheduler existed lack it; the base is the config's
        # (or the group's own, for the steps deepen_initial adds).
        group.setdefault("initial_lr", group.get("base_lr", config.learning_rate))
    return torch.optim.lr_scheduler.LambdaLR(
        optimizer,
        lambda at: ratio ** min(1.0, at / max(1, config.steps)),
        last_epoch=step - 1,
    )


def train(
    dataset_folders: list[Path],
    config: TrainConfig,
    out: Path,
    resume: bool = False,
    skip_corrupt: bool = False,
    progress: Callable[[int, int, float, dict], None] | None = None,
    initial_checkpoint: Path | None = None,
    planning_episodes: Path | None = None,
    planning_score: PlanningScoreFactory | None = None,
) -> dict:
    """Train (or resume) into ``out``; returns the final summary.

    ``initial_checkpoint`` starts from another model's weights and normalisers (fine-tuning)
    instead of a fresh model. With ``planning_episodes`` (a dataset of controller episodes
    with their physics states, on training courses) every validation also measures the
    median Spearman that ``planning_score(planning_episodes, config)`` measures
    (``validation_spearman`` in the history); with ``config.selection_metric =
    "spearman"`` that, not e_pos, picks ``best.pt``.
    """
    out = Path(out)
    latest_path, best_path = out / "latest.pt", out / "best.pt"
    if out.exists() and not out.is_dir():
        raise UserError(f"output {out} is a file")
    if resume and not latest_path.exists():
        raise UserError(f"--resume: {latest_path} does not exist")
    if not resume and latest_path.exists():
        raise UserError(f"output {out} holds a training run; use --resume or a new folder")
    if config.selection_metric == "spearman" and planning_episodes is None:
        raise UserError(
            'selection_metric = "spearman" needs --planning-episodes DATASET (controller '
            "episodes whose states the candidates are drawn at)"
        )
    if config.deepen_initial and initial_checkpoint is None and not resume:
        raise UserError("deepen_initial = true needs an initial checkpoint (--initial)")
    planning_source = str(planning_episodes) if planning_episodes is not None else None
    payload = None
    if resume:
        # Checked first: the data and the planning states take a while to prepare.
        payload = read_checkpoint(latest_path)
        stored = TrainConfig.model_validate(payload["train_config"])
        if stored != config:
            raise UserError(f"--resume: {latest_path} was trained with another config")
        if payload.get("planning_episodes") != planning_source:
            raise UserError(
                f"--resume: {latest_path} was trained with --planning-episodes "
                f"{payload.get('planning_episodes')}, not {planning_source}"
            )
    if config.threads:
        torch.set_num_threads(config.threads)
    params = RobotParameters()
    shares = config.dataset_shares
    if isinstance(dataset_folders, str | Path):
        dataset_folders = [dataset_folders]
    if shares is not None and len(shares) != len(dataset_folders):
        raise UserError(
            f"dataset_shares has {len(shares)} shares for {len(dataset_folders)} "
            "dataset folders: give one per folder, in the order given"
        )
    dataset = TrajectoryDataset(dataset_folders, skip_corrupt=skip_corrupt)
    refuse_held_out_courses(dataset)
    # Before anything is written: its checks refuse bad episodes; MuJoCo's costs take a while.
    planning = None
    if planning_episodes is not None:
        if planning_score is None:
            raise ValueError("planning_episodes needs planning_score")
        planning = planning_score(planning_episodes, config)
    training_ids, validation_ids = dataset.split(config.validation_fraction, config.seed)
    if not validation_ids:
        validation_ids = training_ids
    surfaces = 1
    if not config.model.flat_ground_only:
        surfaces = max(1 + len(episode.course.get("boxes", [])) for episode in dataset.episodes)
    train_sampler = WindowSampler(dataset, training_ids, config, params, surfaces)
    if config.ranking_weight > 0:  # refused now, not at the curriculum stage that needs it
        for calls in stage_calls(config):
            train_sampler.require_candidate_groups(calls * config.model.horizon)
    validation_sampler = WindowSampler(dataset, validation_ids, config, params, surfaces)
    selection_steps = round(config.selection_horizon / params.control_period)
    validation_index = validation_sampler.index(selection_steps)
    validation_rows = validation_index[
        np.random.default_rng([config.seed, 7]).choice(
            len(validation_index),
            size=min(config.validation_windows, len(validation_index)),
            replace=False,
        )
    ]
    torch.manual_seed(config.seed)
    model = GNNModel(config.model, params)
    step, best, history = 0, {"e_pos": math.inf, "e_rot": math.inf, "step": -1}, []
    initial_steps = None
    if resume:
        model.load_state_dict(payload["state_dict"])
        initial_steps = payload.get("deepened_from_steps")
    elif initial_checkpoint is not None:
        initial_steps = load_initial_weights(model, initial_checkpoint, config)
    optimizer = torch.optim.Adam(
        parameter_groups(model, config, initial_steps),
        lr=config.learning_rate,
        weight_decay=config.weight_decay,
    )
    if resume:
        optimizer.load_state_dict(payload["optimizer"])
        step, best, history = payload["step"], payload["best"], payload["history"]
    else:
        out.mkdir(parents=True, exist_ok=True)
        if initial_checkpoint is None:
            accumulate_normalizers(model, train_sampler, config)
    contact_windows = None
    if config.contact_weight != 1.0:
        share = train_sampler.contact_share(selection_steps)
        weight = config.contact_weight
        contact_windows = {
            "weight": weight,
            "margin_m": config.contact_margin,
            "window_s": config.selection_horizon,
            "share_in_contact": share,
            "share_drawn": train_sampler.contact_share_drawn(selection_steps),
        }
    manifests = [manifest.model_dump(mode="json") for manifest in dataset.manifests]
    base_payload = {
        "train_config": config.model_dump(mode="json"),
        "robot_parameters": robot_parameters_dict(params),
        "datasets": [str(folder) for folder in dataset_folders],
        "dataset_manifests": manifests,
        "provenance": provenance(params),
        "split": {"training": len(training_ids), "validation": len(validation_ids)},
        "initial_checkpoint": str(initial_checkpoint) if initial_checkpoint else None,
        "deepened_from_steps": initial_steps,
        "contact_windows": contact_windows,
        "planning_episodes": planning_source,
    }

    def checkpoint(path: Path) -> None:
        save_checkpoint(
            path,
            dict(
                base_payload,
                state_dict=model.state_dict(),
                optimizer=optimizer.state_dict(),
                step=step,
                best=best,
                history=history,
            ),
        )

    schedule = learning_rate_schedule(optimizer, config, step)
    model.train()
    running = None
    running_parts: dict[str, float] = {}
    while step < config.steps:
        rng = np.random.default_rng([config.seed, step])
        calls = calls_at(config, step)
        batch = train_sampler.random_batch(rng, calls)
        parts: dict[str, float] = {}
        loss = rollout_loss(model, batch, calls, config, parts)
        if not torch.isfinite(loss):
            names = ", ".join(batch.episodes[:4]) + (", ..." if len(batch.episodes) > 4 else "")
            raise UserError(
                f"training stopped: the loss is {loss.item()} at step {step} "
                f"(episodes {names}); the last good checkpoint {latest_path} is left as it was"
            )
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        optimizer.step()
        schedule.step()
        step += 1
        value = loss.item()
        running = value if running is None else 0.98 * running + 0.02 * value
        record = {"step": step, "loss": running, "calls": calls}
        for name, weight in (("ranking", config.ranking_weight), ("turn", config.turn_weight)):
            if weight > 0:  # the term's share of the loss, averaged alike
                term = parts[name]
                previous = running_parts.get(name)
                running_parts[name] = term if previous is None else 0.98 * previous + 0.02 * term
                record[f"{name}_loss"] = running_parts[name]
        if step % config.validate_every == 0 or step == config.steps:
            model.eval()
            e_pos, e_rot = validation_errors(
                model, validation_sampler, validation_rows, selection_steps
            )
            record.update(validation_e_pos=e_pos, validation_e_rot=e_rot)
            measured = {"e_pos": e_pos, "e_rot": e_rot, "step": step}
            if planning is not None:
                measured["spearman"] = planning(model)
                record.update(validation_spearman=measured["spearman"])
            model.train()
            history.append(record)
            if better(measured, best, config.selection_metric):
                best = measured
                checkpoint(best_path)
            checkpoint(latest_path)
            write_text_atomic(out / "history.json", json.dumps(history, indent=1) + "\n")
        if progress is not None:
            progress(step, config.steps, running, record)
    summary = {
        "steps": step,
        "best": best,
        "history": history[-1] if history else None,
        "contact_windows": contact_windows,
    }
    return summary
