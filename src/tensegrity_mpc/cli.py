"""The ``tensegrity-mpc`` command. Thin: parses arguments, calls the package, prints.

A user's mistake (a bad file, an unknown name, a bad number) ends with one line on
stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import os

# Headless rendering: MuJoCo picks its OpenGL back end when first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import contextlib
import functools
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.progress import TextColumn

from tensegrity_mpc.errors import UserError

app = typer.Typer(
    help="Model predictive control of tensegrity robots over a learned GNN dynamics model.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
courses_app = typer.Typer(help="List and inspect navigation courses.", no_args_is_help=True)
app.add_typer(courses_app, name="courses")

EXIT_USER_ERROR = 2
NAVIGATION_LOG_PERIOD = 10.0  # s of simulated time between progress lines in a log file

WorkersOption = Annotated[
    int | None,
    typer.Option(
        help="Parallel Ray workers (default: every core here; no cap on a cluster). "
        "1 runs serially in this process, without Ray.",
        min=1,
    ),
]
RayAddressOption = Annotated[
    str | None,
    typer.Option(help="An existing Ray cluster (e.g. auto, ray://HEAD:10001)."),
]
RetriesOption = Annotated[int, typer.Option(help="Re-runs of a task whose Ray worker died.", min=0)]
# MPPI options shared by navigate and collect (control.navigation.MPPISettings).
SamplesOption = Annotated[int, typer.Option(help="MPPI samples.", min=1)]
ClearancePenaltyOption = Annotated[
    float,
    typer.Option(help="Cost-map weight that keeps paths off walls (0: plain metres).", min=0.0),
]
HorizonOption = Annotated[
    float, typer.Option(help="MPPI planning horizon (s), whole 0.5 s knots (the paper: 2).")
]
StallRecoveryOption = Annotated[
    float,
    typer.Option(
        help="Release every cable after this many s of MPPI without 5 cm of progress "
        "(0: off, as in the paper).",
        min=0.0,
    ),
]


def mppi_settings(samples: int, horizon: float, clearance_penalty: float, stall_recovery: float):
    """The MPPI settings of the command line, checked before any work starts."""
    from tensegrity_mpc.control.navigation import MPPISettings

    try:
        return MPPISettings.from_options(samples, horizon, clearance_penalty, stall_recovery)
    except ValueError as error:  # the only checked setting is the horizon
        raise UserError(f"--horizon: {error}") from None


def invocation() -> str:
    """This process's command line, as a user would type it again."""
    import shlex

    return " ".join(["tensegrity-mpc", *(shlex.quote(arg) for arg in sys.argv[1:])])


def parallel_settings(workers: int | None, ray_address: str | None, retries: int):
    from tensegrity_mpc.parallel import ParallelSettings

    return ParallelSettings(workers=workers, ray_address=ray_address, retries=retries)


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(EXIT_USER_ERROR)


def user_errors_as_one_line(function: Callable[..., Any]) -> Callable[..., Any]:
    """Turn ``UserError`` (and bad values) raised by a command into one line and exit 2."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except UserError as error:
            _fail(str(error))
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper


CourseArgument = Annotated[str, typer.Argument(help="A bundled course name or a course TOML path.")]


@courses_app.command("list")
@user_errors_as_one_line
def courses_list() -> None:
    """List the bundled courses and their randomised training variants."""
    from tensegrity_mpc.courses import known_course_names, load_course

    for name in known_course_names():
        course = load_course(name)
        use = "training" if course.training else "evaluation only"
        typer.echo(f"{name:24s} {course.time_limit:6.0f} s  {use:15s}  {course.description}")


@courses_app.command("show")
@user_errors_as_one_line
def courses_show(
    course: CourseArgument,
    out: Annotated[
        Path | None, typer.Option(help="PNG to write; default: COURSE-NAME.png here.")
    ] = None,
    variant_seed: Annotated[int, typer.Option(help="Seed of a NAME_random variant.")] = 0,
) -> None:
    """Summarise a course and write a top-down picture of it."""
    from tensegrity_mpc.courses import load_course
    from tensegrity_mpc.courses.picture import save_course_picture
    from tensegrity_mpc.courses.summary import summarize_course
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    loaded = load_course(course, variant_seed=variant_seed)
    _, width, height = resting_dimensions(RobotParameters())
    for line in summarize_course(loaded).lines(robot_width=width, robot_height=height):
        typer.echo(line)
    for box in loaded.boxes:
        typer.echo(
            f"  box {box.name} ({box.kind}): centre {tuple(round(v, 3) for v in box.center)} m,"
            f" half size {tuple(round(v, 3) for v in box.half_size)} m, euler {box.euler} deg"
        )
    path = out if out is not None else Path(f"{loaded.name}.png")
    _check_writable_file(path)
    save_course_picture(loaded, path)
    typer.echo(f"picture written to {path}")


@contextlib.contextmanager
def _progress(label: str, total: int) -> Iterator[Callable[[], None]]:
    """A progress bar; yields a function that advances it by one."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress(
        TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn()
    ) as progress:
        task = progress.add_task(label, total=total)
        yield lambda: progress.advance(task)


def _check_writable_file(path: Path) -> None:
    if path.exists() and path.is_dir():
        raise UserError(f"{path} is a folder, not a file")


def _check_output_folder(path: Path) -> None:
    if path.exists() and not path.is_dir():
        raise UserError(f"output folder {path} is a file")


@app.command()
@user_errors_as_one_line
def demo(
    course: Annotated[str, typer.Option(help="Course name or TOML path.")] = "flat_obstacles",
    seconds: Annotated[float, typer.Option(help="Simulated time (s).", min=0.1)] = 12.0,
    seed: Annotated[int, typer.Option(help="Seed: resting face and commands.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("outputs/demo"),
    fps: Annotated[int, typer.Option(help="Video frames per second.", min=1, max=100)] = 25,
) -> None:
    """Simulate the robot under a scripted cable pattern; write a video and pictures."""
    from tensegrity_mpc.demo import run_simulation_demo

    _check_output_folder(out)
    result = run_simulation_demo(course, seconds=seconds, seed=seed, out=out, fps=fps)
    for label, path in result.items():
        typer.echo(f"{label}: {path}")


primitives_app = typer.Typer(
    help="Motion primitives: their effect, videos, and the gait search.", no_args_is_help=True
)
app.add_typer(primitives_app, name="primitives")


@primitives_app.command("show")
@user_errors_as_one_line
def primitives_show(
    measure: Annotated[
        bool, typer.Option(help="Measure now in simulation instead of printing the stored table.")
    ] = False,
    trials: Annotated[int, typer.Option(help="Trials per resting face when measuring.", min=1)] = 2,
    gaits: Annotated[Path | None, typer.Option(help="Gait TOML file; default: bundled.")] = None,
    out: Annotated[Path | None, typer.Option(help="Write the measured table here (JSON).")] = None,
) -> None:
    """Print each primitive's SE(2) effect: mean ± std of dx, dy, dtheta and duration."""
    from tensegrity_mpc.primitives import load_gait_library
    from tensegrity_mpc.primitives.effects import (
        CONDITIONS,
        format_table,
        load_effects_table,
        measure_effects,
        save_effects_table,
    )

    if not measure:
        if gaits is not None or out is not None:
            raise UserError("--gaits and --out need --measure")
        table = load_effects_table()
        typer.echo("stored table (measure again with --measure):")
    else:
        library = load_gait_library(gaits)
        total = len(CONDITIONS) * 4 * 6 * trials
        with _progress("measuring primitives", total) as advance:
            table = measure_effects(library=library, trials_per_face=trials, progress=advance)
        if out is not None:
            _check_writable_file(out)
            save_effects_table(table, out)
    for line in format_table(table):
        typer.echo(line)


@primitives_app.command("video")
@user_errors_as_one_line
def primitives_video(
    name: Annotated[str, typer.Argument(help="roll_forward, roll_backward, cw or ccw.")],
    course: Annotated[str, typer.Option(help="Course name or TOML path.")] = "flat",
    face: Annotated[int, typer.Option(help="Resting face index (0-5).", min=0, max=5)] = 0,
    repeat: Annotated[int, typer.Option(help="Times to run it in a row.", min=1)] = 3,
    seed: Annotated[int, typer.Option(help="Simulation seed.")] = 0,
    out: Annotated[Path | None, typer.Option(help="MP4 to write; default: NAME.mp4.")] = None,
) -> None:
    """Render a primitive, run a few times in a row from a resting face, to MP4."""
    from tensegrity_mpc.primitives import NAMES
    from tensegrity_mpc.primitives.video import render_primitive_video

    if name not in NAMES:
        raise UserError(f"unknown primitive {name!r}; known: {', '.join(NAMES)}")
    path = out if out is not None else Path(f"{name}.mp4")
    _check_writable_file(path)
    results = render_primitive_video(name, course, face=face, repeat=repeat, seed=seed, out=path)
    for result in results:
        dx, dy, dtheta = result.delta
        typer.echo(
            f"{name}: dx {100 * dx:+.1f} cm, dy {100 * dy:+.1f} cm, "
            f"dtheta {np.degrees(dtheta):+.1f} deg in {result.duration:.2f} s"
        )
    typer.echo(f"video written to {path}")


@primitives_app.command("search")
@user_errors_as_one_line
def primitives_search(
    seed: Annotated[int, typer.Option(help="Search seed.")] = 0,
    generations: Annotated[int, typer.Option(help="CMA-ES generations.", min=1)] = 20,
    population: Annotated[int, typer.Option(help="CMA-ES population.", min=2)] = 10,
    out: Annotated[Path, typer.Option(help="Gait TOML file to write.")] = Path("gaits.toml"),
) -> None:
    """Search the gaits by CMA-ES in simulation and write them as a gait TOML file.

    The bundled file is src/tensegrity_mpc/primitives/data/gaits.toml; the same seed and
    settings give the same file.
    """
    from tensegrity_mpc.io import write_text_atomic
    from tensegrity_mpc.primitives.gaits import NAMES, gait_library_to_toml
    from tensegrity_mpc.primitives.search import search_gaits

    _check_writable_file(out)
    with _progress("searching gaits", len(NAMES) * generations) as advance:
        library = search_gaits(
            seed=seed,
            generations=generations,
            population=population,
            progress=lambda name, generation, best: advance(),
        )
    write_text_atomic(out, gait_library_to_toml(library))
    for name in NAMES:
        typer.echo(f"{name}: objective {library.search[f'objective_{name}']}")
    typer.echo(f"gaits written to {out}")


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
        str, typer.Option(help="What chooses the commands: primitives, hybrid or mppi.")
    ] = "primitives",
    model: Annotated[
        Path | None, typer.Option(help="GNN checkpoint for hybrid/mppi; default: bundled.")
    ] = None,
    samples: SamplesOption = 128,
    horizon: HorizonOption = 2.0,
    clearance_penalty: ClearancePenaltyOption = 0.0,
    stall_recovery: StallRecoveryOption = 0.0,
    episodes: Annotated[int, typer.Option(help="Number of episodes.")] = 10,
    seed: Annotated[int, typer.Option(help="Dataset seed.")] = 0,
    duration: Annotated[float, typer.Option(help="Seconds simulated per episode.")] = 60.0,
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
) -> None:
    """Collect a trajectory dataset; restarting the same command resumes it."""
    from tensegrity_mpc.data.collect import collect as run_collection
    from tensegrity_mpc.data.manifest import CollectionSettings

    courses = list(courses) + [arg for arg in context.args if not arg.startswith("-")]
    unknown = [arg for arg in context.args if arg.startswith("-")]
    if unknown:
        raise UserError(f"unknown option {unknown[0]}")
    if episodes <= 0:
        raise UserError(f"--episodes must be > 0, got {episodes}")
    if duration <= 0:
        raise UserError(f"--duration must be > 0, got {duration}")
    if end_cap_noise < 0 or rest_length_noise < 0:
        raise UserError("noise standard deviations must be >= 0")
    mppi_settings(samples, horizon, clearance_penalty, stall_recovery)
    settings = CollectionSettings(
        controller=controller,
        model=str(model) if model else None,
        mppi_samples=samples,
        mppi_horizon=horizon,
        mppi_clearance_penalty=clearance_penalty,
        mppi_stall_recovery=stall_recovery,
        courses=courses,
        episodes=episodes,
        seed=seed,
        episode_duration=duration,
        end_cap_noise=end_cap_noise,
        rest_length_noise=rest_length_noise,
    )
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from tensegrity_mpc.data.collect import validate_settings
    from tensegrity_mpc.experiments.loop import navigation_runners

    runners = navigation_runners()
    validate_settings(settings, out, runners)
    with Progress(
        TextColumn("collecting episodes"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("collect", total=episodes, rate="")

        def report(done: int, total: int, rate: float) -> None:
            progress.update(task, completed=done, rate=f"{rate:.0f} sim-s/s")

        manifest = run_collection(
            settings,
            out,
            rerecord_corrupt=skip_corrupt,
            progress=report,
            runners=runners,
            parallel=parallel_settings(workers, ray_address, retries),
        )
    hours = sum(entry.sim_time for entry in manifest.episodes) / 3600.0
    size = sum(entry.bytes for entry in manifest.episodes)
    typer.echo(
        f"{len(manifest.episodes)} episodes, {hours:.2f} h simulated, {size / 1e6:.1f} MB in {out}"
    )


@app.command()
@user_errors_as_one_line
def train(
    datasets: Annotated[list[Path], typer.Argument(help="Dataset folders (with manifest.json).")],
    out: Annotated[Path, typer.Option(help="Run folder: best.pt, latest.pt, history.json.")],
    config: Annotated[Path | None, typer.Option(help="Training config TOML.")] = None,
    variant: Annotated[
        str | None, typer.Option(help="flat_ground, edges_only, distances_only or full.")
    ] = None,
    steps: Annotated[int | None, typer.Option(help="Override the config's steps.", min=1)] = None,
    seed: Annotated[int | None, typer.Option(help="Override the config's seed.")] = None,
    resume: Annotated[bool, typer.Option(help="Continue the run in --out.")] = False,
    skip_corrupt: Annotated[bool, typer.Option(help="Skip corrupt episodes.")] = False,
    initial: Annotated[
        Path | None,
        typer.Option(help="Fine-tune: start from this checkpoint's weights and normalisers."),
    ] = None,
) -> None:
    """Train the GNN dynamics model on multi-step rollouts."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from tensegrity_mpc.model.config import load_train_config
    from tensegrity_mpc.model.train import train as run_training

    train_config = load_train_config(config, variant=variant, steps=steps, seed=seed)
    with Progress(
        TextColumn("training"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("loss {task.fields[loss]}  val e_pos {task.fields[validation]}"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("train", total=train_config.steps, loss="-", validation="-")

        def report(step: int, total: int, loss: float, record: dict) -> None:
            fields = {"loss": f"{loss:.4f}"}
            if "validation_e_pos" in record:
                fields["validation"] = f"{record['validation_e_pos']:.5f} m"
            progress.update(task, completed=step, **fields)

        summary = run_training(
            datasets,
            train_config,
            out,
            resume=resume,
            skip_corrupt=skip_corrupt,
            progress=report,
            initial_checkpoint=initial,
        )
    best = summary["best"]
    typer.echo(
        f"best validation 2 s rollout: e_pos {best['e_pos']:.5f} m, "
        f"e_rot {np.degrees(best['e_rot']):.2f} deg at step {best['step']}; "
        f"model {out / 'best.pt'}"
    )


@app.command("evaluate-model")
@user_errors_as_one_line
def evaluate_model(
    model: Annotated[
        list[str], typer.Option(help="NAME=CHECKPOINT or CHECKPOINT; repeat for several.")
    ],
    data: Annotated[list[Path], typer.Option(help="Held-out dataset folder(s).")],
    out: Annotated[Path, typer.Option(help="Folder for JSON, CSV, plot and table.")],
    starts: Annotated[int, typer.Option(help="Start states per trajectory.", min=1)] = 10,
    horizon: Annotated[float, typer.Option(help="Rollout horizon (s).", min=0.01)] = 2.0,
    seed: Annotated[int, typer.Option(help="Seed of the start-state draw.")] = 0,
    skip_corrupt: Annotated[bool, typer.Option(help="Skip corrupt episodes.")] = False,
) -> None:
    """The paper's e_pos / e_rot of one or more models on held-out trajectories."""
    from tensegrity_mpc.model.evaluate import evaluate_models, write_evaluation

    checkpoints: dict[str, Path] = {}
    for item in model:
        name, _, path = item.rpartition("=")
        path_obj = Path(path)
        name = name or (path_obj.parent.name if path_obj.parent.name else path_obj.stem)
        if name in checkpoints:
            raise UserError(f"model name {name!r} given twice; use NAME=CHECKPOINT")
        checkpoints[name] = path_obj
    _check_output_folder(out)
    results = evaluate_models(
        checkpoints, data, starts=starts, horizon=horizon, seed=seed, skip_corrupt=skip_corrupt
    )
    paths = write_evaluation(results, out)
    for name, values in results["models"].items():
        overall = values["courses"]["all"]
        typer.echo(
            f"{name:16s} e_pos {overall['e_pos']:.5f} m  e_rot "
            f"{np.degrees(overall['e_rot']):.2f} deg ({overall['windows']} windows)"
        )
    for label, path in paths.items():
        typer.echo(f"{label}: {path}")


@app.command()
@user_errors_as_one_line
def navigate(
    course: Annotated[str, typer.Option(help="Course name or TOML path.")],
    controller: Annotated[
        str, typer.Option(help="hybrid, mppi, astar-wavefront, astar-reverse or oracle-mppi.")
    ],
    out: Annotated[Path, typer.Option(help="Folder for result.json, path.png, episode.mp4.")],
    model: Annotated[Path | None, typer.Option(help="GNN checkpoint; default: bundled.")] = None,
    seed: Annotated[int, typer.Option(help="Episode seed.")] = 0,
    face: Annotated[
        int | None,
        typer.Option(help="Side face to start on, 0-5 (default: the seed chooses)."),
    ] = None,
    video: Annotated[bool, typer.Option(help="Also write episode.mp4.")] = False,
    video_period: Annotated[
        float,
        typer.Option(help="Simulated s between video frames (played at 10 fps: 0.5 = 5x)."),
    ] = 0.1,
    time_limit: Annotated[
        float | None, typer.Option(help="Stop earlier than the course's limit (s).", min=0.01)
    ] = None,
    samples: SamplesOption = 128,
    clearance_penalty: ClearancePenaltyOption = 0.0,
    horizon: HorizonOption = 2.0,
    stall_recovery: StallRecoveryOption = 0.0,
    primitive_effects: Annotated[
        str,
        typer.Option(
            help="A*: primitive deltas measured with the model (as the paper) or taken "
            "from the stored simulator table: model | table."
        ),
    ] = "model",
) -> None:
    """Run one navigation episode in MuJoCo."""
    from tensegrity_mpc.experiments.navigate import CONTROLLERS, run_episode

    if controller not in CONTROLLERS:
        raise UserError(f"unknown controller {controller!r}; known: {', '.join(CONTROLLERS)}")
    settings = mppi_settings(samples, horizon, clearance_penalty, stall_recovery)
    _check_output_folder(out)
    line: dict = {"text": ""}

    def report(status: dict) -> None:
        solve = f"{status['solve_ms']:.0f} ms/solve" if status["solve_ms"] else "-"
        text = (
            f"t {status['time']:7.1f} s  distance to goal {status['distance']:5.2f} m  "
            f"{solve}  mode {status['mode']}"
        )
        if sys.stderr.isatty():
            sys.stderr.write("\r" + text.ljust(len(line["text"])))
            sys.stderr.flush()
        elif status["time"] >= line.get("next_log", 0.0):
            # not a terminal (a log file): one line every LOG_PERIOD s of simulated time
            sys.stderr.write(text + "\n")
            sys.stderr.flush()
            line["next_log"] = status["time"] + NAVIGATION_LOG_PERIOD
        line["text"] = text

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
    )
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    solve = result["median_solve_ms"]
    typer.echo(
        f"{'success' if result['success'] else 'failure'} ({result['end_reason']}) after "
        f"{result['time']:.1f} s; path {result['path_length']:.2f} m; "
        f"{result['final_distance_to_goal']:.2f} m from the goal; "
        + (f"median solve {solve:.0f} ms" if solve else "no solves")
    )
    typer.echo(f"results in {out}")


@app.command()
@user_errors_as_one_line
def experiment(
    config: Annotated[Path, typer.Option(help="Experiment config TOML.")],
    out: Annotated[
        Path,
        typer.Option(
            help="Run folder; a restart runs only missing trials, and several processes may "
            "work on one folder at once (each skips the trials another holds)."
        ),
    ],
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    retries: RetriesOption = 2,
) -> None:
    """Run the grid of navigation trials (course x controller x model iteration x trial)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    from tensegrity_mpc.experiments.grid import load_experiment_config, run_experiment

    load_experiment_config(config)  # refuse a bad config before anything starts
    with Progress(
        TextColumn("trials"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[last]}"),
        TimeRemainingColumn(),
    ) as progress:
        task = progress.add_task("experiment", total=None, last="")
        grid_size = 0  # told by run_experiment's first progress call

        def report(done: int, total: int, result: dict | None) -> None:
            nonlocal grid_size
            grid_size = total
            last = ""
            if result is not None:
                last = (
                    f"{result['course']} {result['controller']}: "
                    f"{'success' if result['success'] else 'failure'}"
                )
            progress.update(task, completed=done, total=total, last=last)

        results = run_experiment(
            config,
            out,
            parallel_settings(workers, ray_address, retries),
            progress=report,
            command=invocation(),
        )
    elsewhere = grid_size - len(results)
    typer.echo(
        f"{len(results)} trials in {out}"
        + (f" ({elsewhere} left to another process that held them)" if elsewhere > 0 else "")
        + f"; tables: tensegrity-mpc report {out}"
    )


@app.command()
@user_errors_as_one_line
def report(
    runs: Annotated[
        list[Path],
        typer.Argument(
            help="An experiment or loop run folder; or several experiment run folders, "
            "merged into one Table I (with --out).",
            show_default=False,
        ),
    ],
    ablation: Annotated[
        Path | None,
        typer.Option(help="evaluate-model output (evaluation.json) with the model variants."),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Report folder; default RUN/report.")] = None,
    copy_videos: Annotated[
        bool, typer.Option(help="Copy the videos into the report folder instead of linking.")
    ] = False,
) -> None:
    """Write Table I (Markdown, CSV; 95 % intervals), the figures and a summary page."""
    from tensegrity_mpc.report.build import write_report

    written = write_report(runs, ablation, out, copy_videos)
    folder = out if out is not None else runs[0] / "report"
    table = folder / "table1.md"
    if table.exists():
        typer.echo(table.read_text(encoding="utf-8").split("\n\n")[0])
    typer.echo(f"written under {folder}: " + ", ".join(p.name for p in written))


@app.command()
@user_errors_as_one_line
def loop(
    config: Annotated[Path, typer.Option(help="Loop config TOML.")],
    out: Annotated[Path, typer.Option(help="Run folder; a restart resumes where it stopped.")],
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    retries: RetriesOption = 2,
) -> None:
    """The GNN-MPPI data-collection loop: collect, retrain, evaluate, iteration by iteration.
    Collection episodes run in parallel on Ray; training runs in this process."""
    from tensegrity_mpc.experiments.loop import load_loop_config, run_loop

    load_loop_config(config)
    status = run_loop(
        config,
        out,
        progress=lambda message: typer.echo(message, err=True),
        parallel=parallel_settings(workers, ray_address, retries),
    )
    for iteration, record in sorted(status["iterations"].items(), key=lambda kv: int(kv[0])):
        typer.echo(
            f"iteration {iteration}: held-out e_pos {record['e_pos']:.5f} m, "
            f"e_rot {np.degrees(record['e_rot']):.2f} deg"
        )
    typer.echo(f"artefacts in {out}")


@app.command("export-model")
@user_errors_as_one_line
def export_model(
    checkpoint: Annotated[Path, typer.Argument(help="A training checkpoint (best.pt).")],
    out: Annotated[Path, typer.Option(help="Where to write the slim checkpoint.")],
) -> None:
    """Write a checkpoint without its optimiser state (for shipping a model)."""
    from tensegrity_mpc.model.checkpoint import read_checkpoint, save_checkpoint

    payload = read_checkpoint(checkpoint)
    payload.pop("optimizer", None)
    _check_writable_file(out)
    save_checkpoint(out, payload)
    typer.echo(f"{out}: {out.stat().st_size / 1e6:.2f} MB (step {payload['step']})")


@app.command()
@user_errors_as_one_line
def robot() -> None:
    """Print every robot parameter with its unit and source, and the resting size."""
    from tensegrity_mpc.robot import RobotParameters
    from tensegrity_mpc.sim.rest_poses import resting_dimensions

    params = RobotParameters()
    for name, value, unit, source in params.as_table():
        typer.echo(f"{name:28s} {value:12.6g} {unit:10s} {source}")
    depth, width, height = resting_dimensions(params)
    typer.echo(
        f"at rest: {height:.3f} m high, {width:.3f} m wide along the axis, "
        f"{depth:.3f} m deep along the heading; mass {3 * params.rod_mass:.2f} kg; "
        f"cables reel at up to {params.max_cable_speed * 100:.2f} cm/s"
    )


@app.command()
@user_errors_as_one_line
def version() -> None:
    """Print the package version."""
    from tensegrity_mpc import __version__

    typer.echo(__version__)


def main() -> None:
    """Entry point of the ``tensegrity-mpc`` command."""
    try:
        app()
    except UserError as error:  # raised outside a command body (argument callbacks)
        typer.echo(f"error: {error}", err=True)
        sys.exit(EXIT_USER_ERROR)
