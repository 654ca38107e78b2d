"""``tensegrity-mpc collect``: trajectory datasets."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_mpc.cli.app import app
from tensegrity_mpc.cli.common import (
    SEED_MAX,
    BodyWeightOption,
    BoundsAsWallsOption,
    ClearancePenaltyOption,
    CorridorWidthOption,
    FootprintRadiusOption,
    GaitsOption,
    HeadingCosinePastClimbsOption,
    HeadingCosineUnderCeilingsOption,
    HeadingMeasureOption,
    HeadingOffUnderCeilingsOption,
    HeadingOnSlopesOption,
    HeadingTerminalWeightOption,
    HeadingWeightOption,
    HillRollingOption,
    HillRollToleranceOption,
    HorizonOption,
    MppiNearCeilingsOption,
    NearGoalPatienceOption,
    NoiseAnnealOption,
    NoiseCorrelationOption,
    OrientationToleranceOption,
    PresetOption,
    PrimitiveProposalsOption,
    RayAddressOption,
    RealignToleranceOption,
    RetriesOption,
    SamplesOption,
    SolveIterationsOption,
    StallRecoveryOption,
    SwitchbacksOption,
    TemperatureOption,
    check_output_folder,
    mppi_options,
    mppi_options_of,
    parallel_settings,
    user_errors_as_one_line,
    with_extra_values,
)
from tensegrity_mpc.cli.progress import progress_bar
from tensegrity_mpc.errors import UserError


@app.command(context_settings={"allow_extra_args": True})
@user_errors_as_one_line
def collect(
    context: typer.Context,
    out: Annotated[Path, typer.Option(help="Dataset folder (created; resumed if it exists).")],
    courses: Annotated[
        list[str],
        typer.Option(help="Training courses: names or TOML paths (--courses a b c)."),
    ],
    controller: Annotated[
        str,
        typer.Option(help="What chooses the commands: primitives, hybrid, mppi or oracle-mppi."),
    ] = "primitives",
    model: Annotated[
        Path | None, typer.Option(help="GNN checkpoint for hybrid/mppi; default: bundled.")
    ] = None,
    preset: PresetOption = None,
    samples: SamplesOption = None,
    horizon: HorizonOption = None,
    clearance_penalty: ClearancePenaltyOption = None,
    stall_recovery: StallRecoveryOption = None,
    body_weight: BodyWeightOption = None,
    heading_weight: HeadingWeightOption = None,
    heading_measure: HeadingMeasureOption = None,
    heading_terminal_weight: HeadingTerminalWeightOption = None,
    heading_off_under_ceilings: HeadingOffUnderCeilingsOption = None,
    heading_cosine_under_ceilings: HeadingCosineUnderCeilingsOption = None,
    heading_on_slopes: HeadingOnSlopesOption = None,
    heading_cosine_past_climbs: HeadingCosinePastClimbsOption = None,
    footprint_radius: FootprintRadiusOption = None,
    noise_correlation: NoiseCorrelationOption = None,
    temperature: TemperatureOption = None,
    solve_iterations: SolveIterationsOption = None,
    noise_anneal: NoiseAnnealOption = None,
    orientation_tolerance: OrientationToleranceOption = None,
    corridor_width: CorridorWidthOption = None,
    near_goal_patience: NearGoalPatienceOption = None,
    realign_tolerance: RealignToleranceOption = None,
    primitive_proposals: PrimitiveProposalsOption = None,
    switchbacks: SwitchbacksOption = None,
    mppi_near_ceilings: MppiNearCeilingsOption = None,
    hill_rolling: HillRollingOption = None,
    hill_roll_tolerance: HillRollToleranceOption = None,
    bounds_as_walls: BoundsAsWallsOption = None,
    gaits: GaitsOption = None,
    episodes: Annotated[int, typer.Option(help="Number of episodes.")] = 10,
    seed: Annotated[int, typer.Option(help="Dataset seed.", min=0, max=SEED_MAX)] = 0,
    duration: Annotated[float, typer.Option(help="Seconds simulated per episode.")] = 60.0,
    starts: Annotated[
        str,
        typer.Option(
            help="Where episodes start: anywhere (over the course, random heading), "
            "course (the course's own start, facing the goal) or route (anywhere along the "
            "cost map's path from the start to the goal, facing along it within 45 degrees)."
        ),
    ] = "anywhere",
    explore: Annotated[
        float,
        typer.Option(
            help="Chance (0-1) that an MPPI decision is replaced by one of that solve's "
            "candidates, played for its whole horizon: data on the plans the model ranks, "
            "not only the ones it chose (controller episodes only; default 0)."
        ),
    ] = 0.0,
    end_cap_noise: Annotated[float, typer.Option(help="Observation noise std (m).")] = 0.0,
    rest_length_noise: Annotated[float, typer.Option(help="Encoder noise std (m).")] = 0.0,
    skip_corrupt: Annotated[
        bool, typer.Option(help="Re-record corrupt episodes found when resuming.")
    ] = False,
    workers: Annotated[
        int,
        typer.Option(help="Parallel Ray workers; 1 (default) runs serially, without Ray.", min=1),
    ] = 1,
    ray_address: RayAddressOption = None,
    retries: RetriesOption = 2,
    evaluation: Annotated[
        bool,
        typer.Option(
            help="Evaluation data (held-out errors of `evaluate`): courses kept out of "
            "training are allowed; `train` refuses such episodes."
        ),
    ] = False,
) -> None:
    """Collect a trajectory dataset; restarting the same command resumes it."""
    from tensegrity_mpc.data.collect import collect as run_collection
    from tensegrity_mpc.data.manifest import CollectionSettings
    from tensegrity_mpc.validation import validate

    courses = with_extra_values(courses, context)
    if episodes <= 0:
        raise UserError(f"--episodes must be > 0, got {episodes}")
    if duration <= 0:
        raise UserError(f"--duration must be > 0, got {duration}")
    if end_cap_noise < 0 or rest_length_noise < 0:
        raise UserError("noise standard deviations must be >= 0")
    options = mppi_options_of(locals())
    check_output_folder(out)
    values = dict(
        controller=controller,
        model=str(model) if model else None,
        **{f"mppi_{name}": value for name, value in options.model_dump().items()},
        courses=courses,
        episodes=episodes,
        seed=seed,
        episode_duration=duration,
        end_cap_noise=end_cap_noise,
        rest_length_noise=rest_length_noise,
        starts=starts,
        explore=explore,
    )
    settings = validate(CollectionSettings, values, "collect")
    if controller != "primitives" and model is not None:
        from tensegrity_mpc.model.checkpoint import load_model

        load_model(model)  # a checkpoint that cannot drive the episodes, refused before any
    from tensegrity_mpc.data.collect import validate_settings
    from tensegrity_mpc.experiments.loop import navigation_runners

    runners = navigation_runners()
    validate_settings(settings, out, runners, training=not evaluation)
    with progress_bar(
        "collecting episodes",
        episodes,
        {"rate": ""},
        log_every=1,
        log_template="{completed:g} of " + str(episodes) + " episodes {rate}",
    ) as bar:

        def report(done: int, total: int, rate: float) -> None:
            bar.update(completed=done, rate=f"{rate:.0f} sim-s/s")

        manifest = run_collection(
            settings,
            out,
            rerecord_corrupt=skip_corrupt,
            progress=report,
            runners=runners,
            parallel=parallel_settings(workers, ray_address, retries),
            training=not evaluation,
        )
    hours = sum(entry.sim_time for entry in manifest.episodes) / 3600.0
    size = sum(entry.bytes for entry in manifest.episodes)
    typer.echo(
        f"{len(manifest.episodes)} episodes, {hours:.2f} h simulated, {size / 1e6:.1f} MB in {out}"
    )


@app.command("collect-candidates")
@user_errors_as_one_line
def collect_candidates(
    episodes: Annotated[
        Path, typer.Option(help="A dataset of controller episodes to branch from.")
    ],
    out: Annotated[Path, typer.Option(help="Dataset folder (created; resumed if it exists).")],
    states: Annotated[
        int, typer.Option(help="States per episode, evenly spaced.", min=1, max=10_000)
    ] = 10,
    candidates: Annotated[
        int, typer.Option(help="Candidates played per state.", min=1, max=4096)
    ] = 16,
    samples: Annotated[
        int, typer.Option(help="Candidates drawn per state (the controller's).", min=2, max=4096)
    ] = 128,
    preset: PresetOption = None,
    history: Annotated[
        int,
        typer.Option(
            help="Recorded samples kept before each state (a model's command history).",
            min=2,
            max=1000,
        ),
    ] = 10,
    seed: Annotated[int, typer.Option(help="Dataset seed.", min=0, max=SEED_MAX)] = 0,
) -> None:
    """Play the planner's own candidates from recorded states: a dataset of several
    futures per state, drawn as MPPI draws them (default preset: gentle, MPPI alone's);
    restarting the same command resumes it."""
    from tensegrity_mpc.experiments.branching import collect_candidates as run

    preset = preset or "gentle"
    mppi_options(preset, samples=samples)  # an unknown preset: one line, before any work
    with progress_bar(
        "playing candidates",
        None,
        {"rate": ""},
        log_every=100,
        log_template="{completed:g} episodes {rate}",
    ) as bar:

        def report(done: int, count: int, rate: float) -> None:
            bar.update(completed=done, total=count, rate=f"{rate:.0f} sim-s/s")

        manifest = run(
            episodes,
            out,
            states=states,
            candidates=candidates,
            samples=samples,
            preset=preset,
            history=history,
            seed=seed,
            progress=report,
        )
    hours = sum(entry.sim_time for entry in manifest.episodes) / 3600.0
    size = sum(entry.bytes for entry in manifest.episodes)
    typer.echo(
        f"{len(manifest.episodes)} episodes, {hours:.2f} h simulated, {size / 1e6:.1f} MB in {out}"
    )
