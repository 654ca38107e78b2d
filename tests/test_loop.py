"""The GNN-MPPI data-collection loop on a tiny config, killed midway and resumed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import collection_settings, noiseless_dataset, run_cli

from tensegrity_mpc.data.collect import collect
from tensegrity_mpc.data.episode import load_episode
from tensegrity_mpc.data.manifest import read_manifest
from tensegrity_mpc.errors import UserError
from tensegrity_mpc.experiments import loop as loop_module
from tensegrity_mpc.experiments.loop import navigation_runners, run_loop
from tensegrity_mpc.model.checkpoint import read_checkpoint

TRAINING = """
steps = 2
batch_size = 2
validate_every = 1
normalizer_batches = 1
validation_windows = 2
selection_horizon = 0.2
validation_fraction = 0.5
[model]
latent = 8
message_passing_steps = 1
horizon = 5
command_history = 3
"""


@pytest.fixture(scope="module")
def heldout(tmp_path_factory) -> Path:
    return noiseless_dataset(
        tmp_path_factory, "heldout", courses=["flat"], episodes=1, seed=9, episode_duration=2.5
    )


def write_config(folder: Path, heldout: Path, **changes) -> Path:
    training = folder / "train.toml"
    training.write_text(TRAINING)
    values = {
        "iterations": 2,
        "courses": '["flat"]',
        "primitive_episodes": 2,
        "controller_episodes": 1,
        "controllers": '["mppi"]',
        "duration": 1.0,
        "training_config": f'"{training}"',
        "heldout": f'"{heldout}"',
        "evaluation_starts": 1,
        "mppi_samples": 4,
    }
    values.update(changes)
    config = folder / "loop.toml"
    config.write_text("".join(f"{key} = {value}\n" for key, value in values.items()))
    return config


def test_collecting_with_an_mppi_controller_records_its_modes(
    tmp_path: Path, heldout: Path, monkeypatch
):
    import tensegrity_mpc.experiments.controllers as controllers_module
    from tensegrity_mpc.control.settings import MPPISettings
    from tensegrity_mpc.data.episode import load_episode

    used = []
    original = controllers_module.build_controller

    def recording(name, course, sim, model, seed, settings, *rest):
        used.append(settings)
        return original(name, course, sim, model, seed, settings, *rest)

    monkeypatch.setattr(controllers_module, "build_controller", recording)
    out = tmp_path / "mppi-data"
    collect(
        collection_settings(
            controller="mppi",
            courses=["flat"],
            episodes=1,
            episode_duration=0.6,
            end_cap_noise=0.0,
            rest_length_noise=0.0,
            mppi_samples=4,
            mppi_horizon=1.0,
            mppi_clearance_penalty=2.0,
            mppi_stall_recovery=30.0,
        ),
        out,
        runners=navigation_runners(),
    )
    episode = load_episode(out / "episode-000000.npz")
    assert episode.mode_names == ["mppi"] and episode.steps == 60
    assert read_manifest(out).settings.controller == "mppi"
    expected = MPPISettings(samples=4, horizon=1.0, clearance_penalty=2.0, stall_time=30.0)
    assert used == [expected], "the dataset's MPPI settings drive its episodes"


def test_collect_drives_episodes_with_the_oracle_mppi(tmp_path: Path):
    """Demonstrations of what a perfect model would do: MuJoCo-oracle MPPI episodes."""
    out = tmp_path / "oracle-data"
    result = run_cli(
        "collect",
        "--controller",
        "oracle-mppi",
        "--courses",
        "low_clearance",
        "--episodes",
        "1",
        "--duration",
        "0.5",
        "--samples",
        "4",
        "--preset",
        "tuned",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    episode = load_episode(out / "episode-000000.npz")
    assert episode.mode_names == ["oracle-mppi"] and episode.steps == 50
    assert read_manifest(out).settings.mppi_preset == "tuned"


def test_the_loop_runs_resumes_and_refuses_another_config(
    tmp_path: Path, heldout: Path, monkeypatch
):
    config = write_config(
        tmp_path, heldout, mppi_horizon=1.0, mppi_stall_recovery=30.0, starts='"course"'
    )
    out = tmp_path / "run"
    original = loop_module.collect
    calls = {"count": 0}

    def killed_in_iteration_one(settings, folder, **kwargs):
        calls["count"] += 1
        assert (settings.mppi_horizon, settings.mppi_stall_recovery) == (1.0, 30.0)
        assert settings.starts == "course"  # the loop's starts reach every collection
        if settings.controller == "mppi" and calls["count"] == 2:
            raise KeyboardInterrupt  # killed at the start of iteration 1
        return original(settings, folder, **kwargs)

    monkeypatch.setattr(loop_module, "collect", killed_in_iteration_one)
    with pytest.raises(KeyboardInterrupt):
        run_loop(config, out)
    partial = json.loads((out / "loop.json").read_text())
    assert partial["iterations"]["0"]["evaluated"] and "1" not in partial["iterations"]
    monkeypatch.setattr(loop_module, "collect", original)
    status = run_loop(config, out)
    assert set(status["iterations"]) == {"0", "1"}
    for iteration in ("0", "1"):
        assert status["iterations"][iteration]["evaluated"]
    assert len(status["iterations"]["1"]["datasets"]) == 2
    assert (out / "iteration-1" / "data-mppi" / "manifest.json").exists()
    assert (out / "iteration-1" / "evaluation" / "evaluation.json").exists()
    for change in ({"seed": 5}, {"iterations": 1}):
        other = write_config(tmp_path, heldout, **change)
        with pytest.raises(UserError, match="made by another loop config"):
            run_loop(other, out)
    assert json.loads((out / "loop.json").read_text()) == status


def test_a_config_with_more_iterations_continues_a_finished_loop(tmp_path: Path, heldout: Path):
    out = tmp_path / "run"
    first = run_loop(write_config(tmp_path, heldout, iterations=1), out)
    trained = (out / "iteration-0" / "model" / "best.pt").read_bytes()
    status = run_loop(write_config(tmp_path, heldout, iterations=2), out)
    assert set(first["iterations"]) == {"0"} and set(status["iterations"]) == {"0", "1"}
    assert (out / "iteration-0" / "model" / "best.pt").read_bytes() == trained
    assert "iterations = 2" in (out / "loop.toml").read_text()
    # The planning evaluation added to the finished loop: models kept, each one evaluated.
    planned = run_loop(
        write_config(
            tmp_path,
            heldout,
            iterations=2,
            planning_states=1,
            planning_courses='["flat"]',
            planning_samples=4,
            planning_seconds=5.0,
        ),
        out,
    )
    assert (out / "iteration-0" / "model" / "best.pt").read_bytes() == trained
    assert all(planned["iterations"][k]["planning"]["flat"]["states"] == 1 for k in ("0", "1"))


def test_iteration_zero_has_its_own_recipe_and_controllers_their_own_episodes(
    tmp_path: Path, heldout: Path, monkeypatch
):
    """``initial_training_config`` trains iteration 0 (and its baselines), the
    ``training_config`` every later one; controller episodes take ``controller_duration``
    and ``controller_starts``, the primitive episodes ``duration`` and ``starts``."""
    scratch = tmp_path / "scratch.toml"
    scratch.write_text(TRAINING.replace("steps = 2", "steps = 3"))
    config = write_config(
        tmp_path,
        heldout,
        initial_training_config=f'"{scratch}"',
        controller_duration=1.5,
        controller_starts='"course"',
        controller_explore=1.0,
        baselines='["flat_ground"]',
    )
    collected, trained = [], []
    original_collect, original_train = loop_module.collect, loop_module._train_and_evaluate

    def recording_collect(settings, folder, **kwargs):
        collected.append(
            (settings.controller, settings.episode_duration, settings.starts, settings.explore)
        )
        return original_collect(settings, folder, **kwargs)

    def recording_train(title, label, folder, training, *args, **kwargs):
        trained.append((label, training.steps, training.variant))
        return original_train(title, label, folder, training, *args, **kwargs)

    monkeypatch.setattr(loop_module, "collect", recording_collect)
    monkeypatch.setattr(loop_module, "_train_and_evaluate", recording_train)
    run_loop(config, tmp_path / "run")
    assert collected == [("primitives", 1.0, "anywhere", 0.0), ("mppi", 1.5, "course", 1.0)]
    explored = load_episode(tmp_path / "run" / "iteration-1" / "data-mppi" / "episode-000000.npz")
    assert explored.mode_names == ["explore"], "every MPPI decision explored at 1.0"
    assert trained == [
        ("iteration-0", 3, None),  # the recipe's own variant (full)
        ("iteration-0-flat_ground", 3, "flat_ground"),
        ("iteration-1", 2, None),
        ("iteration-1-flat_ground", 2, "flat_ground"),
    ]
    other_network = tmp_path / "wider.toml"
    other_network.write_text(TRAINING.replace("latent = 8", "latent = 16"))
    mismatched = write_config(
        tmp_path, heldout, initial_training_config=f'"{other_network}"', fine_tune="true"
    )
    with pytest.raises(UserError, match="different networks"):
        run_loop(mismatched, tmp_path / "other")
    missing = write_config(tmp_path, heldout, initial_training_config='"nowhere.toml"')
    with pytest.raises(UserError, match=r"nowhere\.toml"):
        run_loop(missing, tmp_path / "other")
    assert not (tmp_path / "other").exists()


def test_bad_loop_configs_are_refused(tmp_path: Path, heldout: Path):
    config = write_config(tmp_path, heldout, controllers='["teleport"]')
    with pytest.raises(UserError, match="unknown controllers teleport"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, courses='["obstacle_course_3d"]')
    with pytest.raises(UserError, match="kept out of training"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, planning_courses='["atlantis"]')
    with pytest.raises(UserError, match="atlantis"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, starts='"nowhere"')
    with pytest.raises(UserError, match="starts"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, controller_starts='"nowhere"')
    with pytest.raises(UserError, match="controller_starts"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, controller_explore=1.5)
    with pytest.raises(UserError, match="controller_explore"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, controller_duration=-1.0)
    with pytest.raises(UserError, match="controller_duration"):
        run_loop(config, tmp_path / "out")
    config = write_config(tmp_path, heldout, mppi_horizon=1.3)
    with pytest.raises(UserError, match=r"mppi_horizon.*not a whole number of 0\.5 s knots"):
        run_loop(config, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_loop_on_ray_with_a_baseline_and_its_report(tmp_path: Path, heldout: Path):
    from conftest import run_cli

    from tensegrity_mpc.parallel import ParallelSettings

    config = write_config(
        tmp_path,
        heldout,
        controller_episodes=2,
        baselines='["flat_ground"]',
        planning_states=2,
        planning_courses='["flat"]',
        planning_samples=6,
        planning_seconds=5.0,
    )
    out = tmp_path / "run"
    status = run_loop(config, out, parallel=ParallelSettings(workers=2))
    for iteration in ("0", "1"):
        record = status["iterations"][iteration]
        assert record["evaluated"] and record["baselines"]["flat_ground"]["evaluated"]
    collected = json.loads((out / "iteration-1" / "data-mppi" / "manifest.json").read_text())
    assert sorted(e["index"] for e in collected["episodes"]) == [0, 1]
    baseline = out / "iteration-1" / "baseline-flat_ground" / "model" / "best.pt"
    assert baseline.exists()
    report = run_cli("report", str(out))
    assert report.returncode == 0, report.stderr
    summary = (out / "report" / "summary.md").read_text()
    assert "| 1 | flat_ground |" in summary
    # Planning-relevant accuracy of every iteration's model and baseline, on one set of
    # recorded states.
    for iteration in ("0", "1"):
        record = status["iterations"][iteration]
        for planning in (record["planning"], record["baselines"]["flat_ground"]["planning"]):
            assert planning["flat"]["states"] == 2
            assert -1.0 <= planning["flat"]["spearman"] <= 1.0 and planning["flat"]["regret"] >= 0
        assert (out / f"iteration-{iteration}" / "planning" / "planning.md").is_file()
    assert len(read_manifest(out / "planning-states").episodes) == 1
    assert "## Planning-relevant accuracy per loop iteration" in summary
    assert "| 1 | flat_ground | flat | 2 |" in summary
    assert "| cost bias (m) | cost error about it (m) | true cost spread (m) |" in summary
    assert all(
        record["planning"]["flat"]["spread"] >= 0 for record in status["iterations"].values()
    )
    figure = out / "report" / "figures" / "model_error_per_iteration.png"
    assert figure.read_bytes()[:4] == b"\x89PNG"


def test_the_planning_table_reads_a_loop_recorded_before_cost_errors():
    from tensegrity_mpc.report.build import _planning_table

    old = {"states": 3, "spearman": 0.5, "regret": 0.02, "top10": 0.5}
    new = {**old, "cost_bias": -0.005, "cost_error": 0.012, "spread": 0.034}
    table = _planning_table(
        {"iterations": {"0": {"planning": {"flat": old}}, "1": {"planning": {"flat": new}}}}
    )
    assert "| 0 | full | flat | 3 | 0.50 | 0.020 | 50 % | - | - | - |" in table
    assert "| 1 | full | flat | 3 | 0.50 | 0.020 | 50 % | -0.005 | 0.012 | 0.034 |" in table


def test_the_loop_plays_the_planners_candidates_and_gives_them_their_share(
    tmp_path: Path, heldout: Path, monkeypatch
):
    """With ``candidate_states``, each controller dataset of iterations >= 1 is followed by
    its candidates (collect-candidates), and training draws ``candidate_share`` of its
    windows from them; iteration 0 trains as before."""
    config = write_config(
        tmp_path,
        heldout,
        mppi_horizon=1.0,
        controller_duration=2.5,
        candidate_states=1,
        candidates_per_state=2,
        candidate_samples=4,
        candidate_preset='"tuned"',
        candidate_share=0.6,
    )
    shares = []
    original_train = loop_module._train_and_evaluate

    def recording_train(title, label, folder, training, *args, **kwargs):
        shares.append((label, training.dataset_shares))
        return original_train(title, label, folder, training, *args, **kwargs)

    monkeypatch.setattr(loop_module, "_train_and_evaluate", recording_train)
    out = tmp_path / "run"
    status = run_loop(config, out)
    candidates = out / "iteration-1" / "data-mppi-candidates"
    manifest = read_manifest(candidates)
    assert manifest.settings.controller == "candidates"
    assert manifest.provenance["candidates"]["source"] == str(out / "iteration-1" / "data-mppi")
    assert manifest.provenance["candidates"]["preset"] == "tuned"
    assert len(manifest.episodes) == 2  # 1 episode x 1 state x 2 candidates
    branched = load_episode(candidates / manifest.episodes[0].file)
    assert branched.mode_names == ["executed", "candidate"]
    assert status["iterations"]["1"]["datasets"] == [
        str(out / "iteration-0" / "data-primitives"),
        str(out / "iteration-1" / "data-mppi"),
        str(candidates),
    ]
    assert shares == [("iteration-0", None), ("iteration-1", pytest.approx((0.2, 0.2, 0.6)))]
    # Resumed: nothing is collected again.
    before = {path.name: path.stat().st_mtime_ns for path in candidates.iterdir()}
    run_loop(config, out)
    assert {path.name: path.stat().st_mtime_ns for path in candidates.iterdir()} == before


def test_the_loop_sets_dataset_shares_evenly_within_each_kind():
    from tensegrity_mpc.model.config import TrainConfig

    training = TrainConfig()
    folders = [Path("a/data-primitives"), Path("b/data-mppi"), Path("b/data-hybrid")]
    assert loop_module.with_dataset_shares(training, folders, 0.5) is training
    folders += [Path("b/data-mppi-candidates"), Path("b/data-hybrid-candidates")]
    shared = loop_module.with_dataset_shares(training, folders, 0.4)
    assert shared.dataset_shares == pytest.approx((0.2, 0.2, 0.2, 0.2, 0.2))
    shared = loop_module.with_dataset_shares(training, folders, 0.7)
    assert shared.dataset_shares == pytest.approx((0.1, 0.1, 0.1, 0.35, 0.35))


def test_bad_candidate_settings_of_a_loop_are_refused(tmp_path: Path, heldout: Path):
    cases = [
        (
            {"candidate_states": 1, "candidates_per_state": 8, "candidate_samples": 4},
            r"candidates_per_state \(8\) must be <= candidate_samples \(4\)",
        ),
        (
            {"candidate_states": 1, "controller_duration": 2.0},
            r"too short for candidates: gentle's 4 s horizon",
        ),
        ({"candidate_preset": '"bold"'}, "candidate_preset"),
        ({"candidate_share": 1.0}, "candidate_share"),
        ({"candidate_states": -1}, "candidate_states"),
    ]
    for changes, message in cases:
        with pytest.raises(UserError, match=message):
            run_loop(write_config(tmp_path, heldout, **changes), tmp_path / "out")
    shared = tmp_path / "shared.toml"
    shared.write_text("dataset_shares = [1.0]\n" + TRAINING)
    config = write_config(tmp_path, heldout, training_config=f'"{shared}"')
    with pytest.raises(UserError, match=r"sets dataset_shares; .* the loop sets them"):
        run_loop(config, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_ranking_loss_without_candidates_in_the_loop_is_refused(tmp_path: Path, heldout: Path):
    ranking = tmp_path / "ranking.toml"
    ranking.write_text(
        "ranking_weight = 1.0\nranking_groups = 1\nranking_candidates = 3\n"
        + TRAINING.replace("batch_size = 2", "batch_size = 4")
    )
    plain = f'"{tmp_path / "train.toml"}"'  # write_config's training config: no ranking loss
    later = {
        "training_config": f'"{ranking}"',
        "initial_training_config": plain,
        "controller_duration": 4.5,
    }
    cases = [
        (later, "set candidate_states or name a collect-candidates dataset"),
        (
            {**later, "candidate_states": 1, "candidates_per_state": 2},
            r"groups 3 candidates per state .* \(candidates_per_state = 2\)",
        ),
        (  # iteration 0 has no candidates of its own, whatever the later ones have
            {"training_config": f'"{ranking}"', "candidate_states": 1, "controller_duration": 4.5},
            "iteration 0 trains on initial_datasets only",
        ),
    ]
    for changes, message in cases:
        with pytest.raises(UserError, match=message):
            run_loop(write_config(tmp_path, heldout, **changes), tmp_path / "out")
        assert not (tmp_path / "out").exists()
    # From a given model, iteration 0 fine-tunes only its baselines, with the later recipe.
    bundled_network = tmp_path / "ranking_bundled.toml"
    bundled_network.write_text(
        'variant = "full"\nranking_weight = 1.0\n[model]\nlatent = 64\nhorizon = 20\n'
    )
    given = {
        "training_config": f'"{bundled_network}"',
        "initial_model": '"bundled"',
        "initial_datasets": f'["{heldout}"]',
        "candidate_states": 1,
        "controller_duration": 4.5,
    }
    with pytest.raises(UserError, match="iteration 0 trains on initial_datasets only"):
        loop_module.load_loop_config(
            write_config(tmp_path, heldout, **given, baselines='["flat_ground"]')
        )
    loop_module.load_loop_config(write_config(tmp_path, heldout, **given, baselines="[]"))
    # Candidates enough from iteration 1 on, none needed at iteration 0: accepted.
    accepted = write_config(tmp_path, heldout, **later, candidate_states=1, candidates_per_state=3)
    loop_module.load_loop_config(accepted)


def test_a_loop_can_start_from_a_given_model_and_datasets(
    tmp_path: Path, heldout: Path, monkeypatch
):
    """``initial_model`` is iteration 0's model (nothing collected or trained there);
    ``initial_datasets`` are trained on at every iteration; iteration 1 drives MPPI with
    the given model."""
    made = tmp_path / "made"
    run_loop(write_config(tmp_path, heldout, iterations=1), made)
    checkpoint = made / "iteration-0" / "model" / "best.pt"
    primitives = made / "iteration-0" / "data-primitives"
    config = write_config(
        tmp_path,
        heldout,
        initial_model=f'"{checkpoint}"',
        initial_datasets=f'["{primitives}"]',
        fine_tune="true",
        baselines='["flat_ground"]',
    )
    models = []
    original = loop_module.collect

    def recording(settings, folder, **kwargs):
        models.append((settings.controller, settings.model))
        return original(settings, folder, **kwargs)

    starts = []
    original_train = loop_module._train_and_evaluate

    def recording_train(title, label, folder, training, datasets, initial, *args, **kwargs):
        starts.append((label, initial, kwargs.get("given")))
        return original_train(title, label, folder, training, datasets, initial, *args, **kwargs)

    monkeypatch.setattr(loop_module, "collect", recording)
    monkeypatch.setattr(loop_module, "_train_and_evaluate", recording_train)
    out = tmp_path / "run"
    status = run_loop(config, out)
    zero = out / "iteration-0"
    # The baseline of iteration 0 is fine-tuned from the given model; later ones from theirs.
    assert starts == [
        ("iteration-0", None, checkpoint),
        ("iteration-0-flat_ground", checkpoint, None),
        ("iteration-1", zero / "model" / "best.pt", None),
        ("iteration-1-flat_ground", zero / "baseline-flat_ground" / "model" / "best.pt", None),
    ]
    assert not (zero / "data-primitives").exists()
    assert (zero / "model" / "best.pt").read_bytes() == checkpoint.read_bytes()
    assert status["iterations"]["0"]["given"] == str(checkpoint)
    assert status["iterations"]["0"]["evaluated"]
    assert models == [("mppi", str(zero / "model" / "best.pt"))]
    assert status["iterations"]["1"]["datasets"] == [
        str(primitives),
        str(out / "iteration-1" / "data-mppi"),
    ]
    assert status["iterations"]["0"]["baselines"]["flat_ground"]["datasets"] == [str(primitives)]
    # The bundled model by name; every bad start refused in one line, nothing written.
    bundled = write_config(tmp_path, heldout, iterations=1, initial_model='"bundled"')
    assert loop_module.load_loop_config(bundled)[0].initial_model == "bundled"
    wider = tmp_path / "wider.toml"
    wider.write_text(TRAINING.replace("latent = 8", "latent = 16"))
    cases = [
        ({"initial_model": '"nowhere.pt"'}, r"checkpoint nowhere\.pt: no such file"),
        (
            {
                "initial_model": f'"{checkpoint}"',
                "fine_tune": "true",
                "training_config": f'"{wider}"',
            },
            "is another network than training_config",
        ),
        (
            {"initial_model": f'"{checkpoint}"', "baselines": '["flat_ground"]'},
            "trained on initial_datasets: name them",
        ),
        ({"initial_datasets": f'["{tmp_path}"]'}, r"initial dataset .* has no manifest"),
    ]
    for changes, message in cases:
        with pytest.raises(UserError, match=message):
            run_loop(write_config(tmp_path, heldout, **changes), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_loop_chooses_its_models_by_the_planning_spearman_at_its_selection_episodes(
    tmp_path: Path, heldout: Path, tmp_path_factory
):
    selection = noiseless_dataset(
        tmp_path_factory, "selection", courses=["flat"], episodes=1, seed=3, episode_duration=3.0
    )
    ranked = tmp_path / "ranked.toml"
    ranked.write_text(
        'selection_metric = "spearman"\nplanning_states = 1\nplanning_samples = 4\n'
        'planning_preset = "tuned"\n' + TRAINING
    )
    config = write_config(tmp_path, heldout, iterations=1, training_config=f'"{ranked}"')
    with pytest.raises(UserError, match=r"ranked\.toml chooses best\.pt by the planning Spearman"):
        run_loop(config, tmp_path / "run")
    missing = write_config(tmp_path, heldout, selection_episodes=f'"{tmp_path}"')
    with pytest.raises(UserError, match=r"selection episodes .* have no manifest"):
        run_loop(missing, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    config = write_config(
        tmp_path,
        heldout,
        iterations=1,
        training_config=f'"{ranked}"',
        selection_episodes=f'"{selection}"',
    )
    run_loop(config, tmp_path / "run")
    best = read_checkpoint(tmp_path / "run" / "iteration-0" / "model" / "best.pt")
    assert best["planning_episodes"] == str(selection)
    history = json.loads((tmp_path / "run" / "iteration-0" / "model" / "history.json").read_text())
    assert all(-1.0 <= record["validation_spearman"] <= 1.0 for record in history)


def test_the_loops_planning_judges_with_its_preset_and_given_states_and_rejudges_on_change(
    tmp_path: Path, heldout: Path, tmp_path_factory
):
    planning = {
        "planning_states": 1,
        "planning_courses": '["flat"]',
        "planning_samples": 4,
        "planning_seconds": 5.0,
        "planning_starts": '"course"',
    }
    out = tmp_path / "run"
    status = run_loop(write_config(tmp_path, heldout, iterations=1, **planning), out)
    used = status["iterations"]["0"]["planning_settings"]
    assert (used["preset"], used["starts"], used["episodes"]) == ("tuned", "course", None)
    assert used["seed"] == 0  # the loop's seed where planning_seed is not given
    assert read_manifest(out / "planning-states").settings.starts == "course"
    # Another preset: judged again with it (the model kept).
    trained = (out / "iteration-0" / "model" / "best.pt").read_bytes()
    status = run_loop(
        write_config(tmp_path, heldout, iterations=1, planning_preset='"paper"', **planning), out
    )
    assert status["iterations"]["0"]["planning_settings"]["preset"] == "paper"
    assert (out / "iteration-0" / "model" / "best.pt").read_bytes() == trained
    # Given states: the loop records none of its own.
    given = noiseless_dataset(
        tmp_path_factory, "judging", courses=["flat"], episodes=1, seed=4, episode_duration=3.0
    )
    other = tmp_path / "other"
    judged = {"planning_episodes": f'"{given}"', "planning_seed": 7}
    status = run_loop(write_config(tmp_path, heldout, iterations=1, **judged, **planning), other)
    assert status["iterations"]["0"]["planning_settings"]["episodes"] == str(given)
    assert status["iterations"]["0"]["planning_settings"]["seed"] == 7
    assert status["iterations"]["0"]["planning"]["flat"]["states"] == 1
    assert not (other / "planning-states").exists()
    missing = write_config(tmp_path, heldout, planning_episodes=f'"{tmp_path}"', **planning)
    with pytest.raises(UserError, match=r"planning episodes .* have no manifest"):
        run_loop(missing, tmp_path / "refused")
    assert not (tmp_path / "refused").exists()
