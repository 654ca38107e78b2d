"""``tensegrity-mpc navigate``: one navigation episode."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tensegrity_mpc.cli.app import app
from tensegrity_mpc.cli.common import (
    PRESETS_HELP,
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
    PrimitiveProposalsOption,
    RealignToleranceOption,
    SamplesOption,
    SolveIterationsOption,
    StallRecoveryOption,
    SwitchbacksOption,
    TemperatureOption,
    check_output_folder,
    mppi_options_of,
    user_errors_as_one_line,
)
from tensegrity_mpc.cli.progress import progress_bar
from tensegrity_mpc.control.costmap import HILL_ROLL_GRADE
from tensegrity_mpc.errors import UserError

NAVIGATION_LOG_PERIOD = 10.0  # s of simulated time between progress lines in a log file
NavigatePresetOption = Annotated[
    str | None,
    typer.Option(
        help="Where the MPPI options not given come from (default: gentle for mppi and "
        "oracle-mppi; for hybrid and oracle-hybrid hill on a course whose goal lies uphill "
        f"of its start, its terrain climbing more than {HILL_ROLL_GRADE:g} degrees on average, "
        f"else tuned; tuned for the others): {PRESETS_HELP}",
        show_default=False,
    ),
]


@app.command()
@user_errors_as_one_line
def navigate(
    course: Annotated[str, typer.Option(help="Course name or TOML path.")],
    controller: Annotated[
        str,
        typer.Option(
            help="hybrid, mppi, astar-wavefront, astar-reverse, oracle-mppi or oracle-hybrid."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Folder for result.json, path.png, episode.mp4.")],
    model: Annotated[Path | None, typer.Option(help="GNN checkpoint; default: bundled.")] = None,
    seed: Annotated[int, typer.Option(help="Episode seed.", min=0, max=SEED_MAX)] = 0,
    face: Annotated[
        int | None,
        typer.Option(help="Side face to start on, 0-5 (default: the seed chooses)."),
    ] = None,
    video: Annotated[bool, typer.Option(help="Also write episode.mp4.")] = False,
    traces: Annotated[
        bool,
        typer.Option(
            help="Draw MPPI's 8 best candidates' predicted CoM paths over the video "
            "(the best green)."
        ),
    ] = True,
    camera: Annotated[
        str,
        typer.Option(help="Video camera: follow (behind the robot) or top (the whole course)."),
    ] = "follow",
    video_period: Annotated[
        float,
        typer.Option(help="Simulated s between video frames (played at 10 fps: 0.5 = 5x)."),
    ] = 0.1,
    time_limit: Annotated[
        float | None, typer.Option(help="Stop earlier than the course's limit (s).", min=0.01)
    ] = None,
    preset: NavigatePresetOption = None,
    samples: SamplesOption = None,
    clearance_penalty: ClearancePenaltyOption = None,
    horizon: HorizonOption = None,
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
    primitive_effects: Annotated[
        str,
        typer.Option(
            help="A*: primitive deltas measured with the model (as the paper) or taken "
            "from the stored simulator table: model | table."
        ),
    ] = "model",
    device: Annotated[
        str, typer.Option(help="Where the GNN runs: cpu or cuda (MuJoCo is on the CPU).")
    ] = "cpu",
    rerun: Annotated[
        Path | None,
        typer.Option(
            help="Also record the episode for the Rerun viewer into this .rrd file "
            '(needs pip install -e ".\\[rerun]").'
        ),
    ] = None,
) -> None:
    """Run one navigation episode in MuJoCo."""
    from tensegrity_mpc.control.costmap import climbs_hill
    from tensegrity_mpc.control.settings import HILL_PRESET, HYBRID_CONTROLLERS
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.experiments.controllers import CONTROLLERS, check_device
    from tensegrity_mpc.experiments.navigate import run_episode

    # The registry as it is now: a controller registered by a user's code is known too.
    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}")
    loaded = load_course(course)
    if preset is None and controller in HYBRID_CONTROLLERS and climbs_hill(loaded):
        preset = HILL_PRESET
        typer.echo(
            f"note: {loaded.name} climbs a hill from start to goal; hybrid MPPI runs the "
            f"{HILL_PRESET} preset there (--preset tuned for the level-ground settings)",
            err=True,
        )
    settings = mppi_options_of(locals()).settings()
    check_device(device)
    check_output_folder(out)
    limit = loaded.time_limit
    limit = limit if time_limit is None else min(limit, time_limit)
    with progress_bar(
        "simulated s",
        limit,
        {"status": ""},
        show_count=False,
        log_every=NAVIGATION_LOG_PERIOD,
        log_template="t {completed:7.1f} s  {status}",
    ) as bar:

        def report(status: dict) -> None:
            solve = f"{status['solve_ms']:.0f} ms/solve" if status["solve_ms"] else "-"
            bar.update(
                completed=status["time"],
                status=f"distance to goal {status['distance']:5.2f} m  {solve}  "
                f"mode {status['mode']}",
            )

        result = run_episode(
            course,
            controller,
            out,
            model_path=model,
            seed=seed,
            video=video,
            video_period=video_period,
            time_limit=time_limit,
            settings=settings,
            progress=report,
            primitive_effects=primitive_effects,
            face=face,
            device=device,
            traces=traces,
            rerun=rerun,
            camera=camera,
        )
    solve = result["median_solve_ms"]
    typer.echo(
        f"{'success' if result['success'] else 'failure'} ({result['end_reason']}) after "
        f"{result['time']:.1f} s; path {result['path_length']:.2f} m; "
        f"{result['final_distance_to_goal']:.2f} m from the goal; "
        + (f"median solve {solve:.0f} ms" if solve else "no solves")
    )
    typer.echo(f"results in {out}")
