"""``tensegrity-mpc report RUN [RUN ...]``: Table I, the figures, the video gallery and a
summary page.

``RUN`` is an experiment run folder (``experiment.toml``, ``trials/``) or a loop run
folder (``loop.json``); several experiment run folders (no cell in two of them) are merged
into one report under ``--out``. Everything is written under ``RUN/report/`` by default:

- ``table1.md`` / ``table1.csv``: success rate and mean completion time per course,
  controller and model iteration, with 95 % intervals (Wilson; percentile bootstrap);
- ``trials.csv``: one row per trial (seed, success, time, final distance, solve and wall
  time, mode counts), for comparisons seed by seed;
- ``figures/paths-COURSE.png``, ``figures/success_per_iteration.png``;
- ``figures/model_error_per_iteration.png`` (a loop run, or the experiment's ``loop``);
- ``figures/ablation.png`` from ``--ablation EVALUATION.json`` (``evaluate-model`` output
  holding the variants trained on iteration-0 data);
- ``summary.md``: the exact commands and versions, the tables, the figures and links to
  every recorded video.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.io import write_text_atomic
from tensegrity_mpc.report import figures
from tensegrity_mpc.report.table import (
    PLANNING_HEADER,
    PLANNING_METRICS,
    collect_results,
    details_table,
    markdown_table,
    planning_cells,
    result_iteration,
    settings_label,
    table_rows,
    trial_rows,
)
from tensegrity_mpc.validation import parse_toml, require_file


def _read_json(path: Path, what: str) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as error:
        raise UserError(f"{what} {path}: unreadable ({error.__class__.__name__})") from None


def _loop_figures(loop: Path, report: Path) -> tuple[list[Path], dict]:
    status = _read_json(loop / "loop.json", "loop status")
    evaluations = {}
    for k, record in status["iterations"].items():
        folder = loop / f"iteration-{k}"
        if (folder / "evaluation" / "evaluation.json").is_file():
            evaluations[f"iteration-{k}"] = _read_json(
                folder / "evaluation" / "evaluation.json", "evaluation"
            )
        for variant in record.get("baselines", {}):
            path = folder / f"baseline-{variant}" / "evaluation" / "evaluation.json"
            if path.is_file():
                evaluations[f"iteration-{k}-{variant}"] = _read_json(path, "evaluation")
    out = figures.model_error_per_iteration(
        status, evaluations, report / "figures" / "model_error_per_iteration.png"
    )
    return [out], status


def _loop_table(status: dict) -> str:
    lines = [
        "| iteration | model | held-out e_pos (m) | e_rot (deg) |",
        "|---|---|---|---|",
    ]
    for k in sorted(status["iterations"], key=int):
        record = status["iterations"][k]
        if record.get("evaluated"):
            lines.append(
                f"| {k} | full | {record['e_pos']:.5f} | {math.degrees(record['e_rot']):.2f} |"
            )
        for variant, baseline in sorted(record.get("baselines", {}).items()):
            if baseline.get("evaluated"):
                lines.append(
                    f"| {k} | {variant} | {baseline['e_pos']:.5f} | "
                    f"{math.degrees(baseline['e_rot']):.2f} |"
                )
    return "\n".join(lines) + "\n"


def _planning_table(status: dict) -> str | None:
    """Planning-relevant accuracy per iteration and model (``None`` if the loop has none)."""
    lines = [
        f"| iteration | model | course | states | {PLANNING_HEADER} |",
        "|---|---|---|---|" + "---|" * len(PLANNING_METRICS),
    ]
    for k in sorted(status["iterations"], key=int):
        record = status["iterations"][k]
        models = [("full", record), *sorted(record.get("baselines", {}).items())]
        for name, model_record in models:
            for course, metrics in sorted(model_record.get("planning", {}).items()):
                lines.append(
                    f"| {k} | {name} | {course} | {metrics['states']} | {planning_cells(metrics)} |"
                )
    return "\n".join(lines) + "\n" if len(lines) > 2 else None


def write_report(
    runs: Path | Sequence[Path],
    ablation: Path | None = None,
    out: Path | None = None,
    copy_videos: bool = False,
    warn: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write the report of one run folder, or of several experiment run folders merged into
    one Table I, into ``out`` (default ``RUN/report``; required for several runs); returns
    the files written. Merged runs must not share a cell (course, controller, model): each
    cell keeps the settings of the one experiment that ran it. With ``copy_videos`` the
    recorded videos are copied into ``out/videos/`` (for a report that travels without its
    run folders); otherwise the gallery links to them."""
    runs = [runs] if isinstance(runs, Path) else list(runs)
    if not runs:
        raise UserError("report: give at least one run folder")
    for run in runs:
        if not run.is_dir():
            raise UserError(f"run folder {run}: no such folder")
        if not ((run / "experiment.toml").is_file() or (run / "loop.json").is_file()):
            raise UserError(f"run folder {run}: neither an experiment run nor a loop run")
    experiments = [run for run in runs if (run / "experiment.toml").is_file()]
    loop_folders = {run for run in runs if (run / "loop.json").is_file()}
    if len(runs) > 1:
        resolved = [run.resolve() for run in runs]
        twice = next((run for k, run in enumerate(runs) if resolved[k] in resolved[:k]), None)
        if twice is not None:
            raise UserError(f"run folder {twice} is given twice")
        if out is None:
            raise UserError("report: several run folders need --out")
        loops = [run for run in runs if run not in experiments]
        if loops:
            raise UserError(f"run folder {loops[0]}: a loop run is reported alone")
    if ablation is not None:
        require_file(ablation, f"ablation evaluation {ablation}")
    report = out if out is not None else runs[0] / "report"
    if report.exists() and not report.is_dir():
        raise UserError(f"report folder {report} is a file")
    written: list[Path] = []
    sections: list[str] = [f"# Report: {', '.join(run.name for run in runs)}\n"]

    damaged_trials: list[Path] = []
    if experiments:
        results: list[dict] = []
        commands: list[str] = []
        owner: dict[tuple[str, str, str], Path] = {}
        course_files: list[Path] = []  # course files (not bundled names) the configs list
        for run in experiments:
            config_text = (run / "experiment.toml").read_text(encoding="utf-8")
            # The experiment validated its config when it ran; the report needs its loop
            # folder and course files only (and must not depend on the experiments package
            # that wrote it).
            config = parse_toml(config_text, f"{run}/experiment.toml")
            course_files += _course_files(run, config)
            loop = config.get("loop")
            if loop is not None and not isinstance(loop, str):
                raise UserError(f"{run}/experiment.toml: field 'loop': not a folder name")
            if loop and (Path(loop) / "loop.json").is_file():
                loop_folders.add(Path(loop))
            damaged: list[Path] = []
            mine = collect_results(run, damaged)
            for path in damaged:
                damaged_trials.append(path)
                if warn is not None:
                    warn(f"{path}: damaged (left out of the report; `experiment` re-runs it)")
            if not mine:
                raise UserError(f"run folder {run}: no trial results yet")
            for result in mine:
                # Runs may add seeds to a cell (an experiment with another first seed), not
                # run the same seed twice.
                key = (
                    result["course"],
                    result["controller"],
                    result_iteration(result),
                    settings_label(result),
                    result["seed"],
                )
                if owner.setdefault(key, run) != run:
                    raise UserError(
                        f"cell {'/'.join(key[:3])} is in both {owner[key]} and {run} (seed "
                        f"{key[4]}, MPPI settings {key[3]}); report them apart"
                    )
            results += mine
            commands += _commands_section(run, config_text, len(experiments) > 1)
        rows = table_rows(results)
        wide, details = markdown_table(rows), details_table(rows)
        write_text_atomic(report / "table1.md", wide + "\n" + details)
        write_text_atomic(report / "table1.csv", _csv_text(rows))
        write_text_atomic(report / "trials.csv", _csv_text(trial_rows(results)))
        written += [report / "table1.md", report / "table1.csv", report / "trials.csv"]
        # The whole command, so that the summary says how to rebuild exactly this report.
        command = " ".join(["tensegrity-mpc report", *map(str, runs)])
        command += f" --ablation {ablation}" if ablation is not None else ""
        command += f" --out {out}" if out is not None else ""
        command += " --copy-videos" if copy_videos else ""
        sections += [*commands, f"Report: `{command}`\n"]
        if damaged_trials:
            sections += [
                "## Damaged trials\n",
                "Left out of every table: their `result.json` is damaged (a crash while "
                "writing it). Running the experiment again re-runs them.\n",
                *[f"- `{path}`" for path in damaged_trials],
                "",
            ]
        sections += [
            "## Table I\n",
            "Success rate (%) and mean completion time (s; a failed trial counts with the "
            "time limit, as in the paper), 95 % intervals in brackets.\n",
            wide,
            "\n### Every cell\n",
            details,
            "\nEvery trial, seed by seed: [trials.csv](trials.csv).\n",
        ]
        figure_lines = ["## Figures\n"]
        success = figures.success_per_iteration(
            rows, report / "figures" / "success_per_iteration.png"
        )
        written.append(success)
        figure_lines.append(f"![success per iteration]({success.relative_to(report)})\n")
        for course in sorted({r["course"] for r in results}):
            mine = [r for r in results if r["course"] == course]
            found = figures.course_of_results(course, mine, course_files)
            if found is None:  # a course file that is no longer where the trials ran it
                figure_lines.append(
                    f"(No path picture for `{course}`: its course file was not found.)\n"
                )
                continue
            path = figures.paths_over_cost_map(
                found, mine, report / "figures" / f"paths-{course}.png"
            )
            written.append(path)
            figure_lines.append(f"![{course} paths]({path.relative_to(report)})\n")
        sections += figure_lines
        gallery, videos = _gallery(experiments, report, copy_videos)
        sections += gallery
        written += videos

    # One loop's model-error figure; merged experiments over different loops get none.
    if len(loop_folders) == 1:
        (loop_folder,) = loop_folders
        loop_figures, status = _loop_figures(loop_folder, report)
        written += loop_figures
        sections += [
            f"## Model error per loop iteration ({loop_folder})\n",
            _loop_table(status),
            f"\n![model error per iteration]({loop_figures[0].relative_to(report)})\n",
        ]
        planning = _planning_table(status)
        if planning is not None:
            sections += [
                "## Planning-relevant accuracy per loop iteration\n",
                "How each model ranks MPPI's candidates against MuJoCo's "
                "(`iteration-K/planning/`; medians over states):\n",
                planning,
            ]
    if ablation is not None:
        bars = figures.ablation_bars(
            _read_json(ablation, "ablation evaluation"), report / "figures" / "ablation.png"
        )
        written.append(bars)
        sections += [f"## Ablation ({ablation})\n", f"![ablation]({bars.relative_to(report)})\n"]
    summary = report / "summary.md"
    write_text_atomic(summary, "\n".join(sections))
    written.append(summary)
    return written


def _csv_text(rows: list[dict]) -> str:
    """``rows`` (one dict per row, the same keys) as CSV text with a header."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _course_files(run: Path, config: dict) -> list[Path]:
    """The course files (not bundled names) that a run's config lists that exist, as given
    (relative to where the command ran) or relative to the run folder."""
    files = [
        path
        for entry in config.get("courses", [])
        if isinstance(entry, str) and entry.endswith(".toml")
        for path in (Path(entry), run / entry)
    ]
    return [path for path in files if path.is_file()]


def _commands_section(run: Path, config_text: str, named: bool = False) -> list[str]:
    lines = [f"## How {run} was produced\n" if named else "## How this was produced\n"]
    log = run / "invocations.jsonl"
    entries = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    for entry in entries:
        lines.append(
            f"- {entry['started']}: `{entry['command']}` (commit {entry['git_commit']}, "
            f"workers {entry['workers'] or 'all cores'}"
            f"{', Ray at ' + entry['ray_address'] if entry.get('ray_address') else ''})"
        )
    if entries:
        versions = entries[-1]["versions"]
        lines.append(
            "\nVersions: " + ", ".join(f"{key} {value}" for key, value in versions.items())
        )
    lines += [
        "\nExperiment config:\n",
        "```toml\n" + config_text.rstrip() + "\n```\n",
    ]
    return lines


def _gallery(runs: list[Path], report: Path, copy_videos: bool) -> tuple[list[str], list[Path]]:
    import shutil

    videos = [v for run in runs for v in sorted(run.glob("trials/*/*/*/trial-*/episode.mp4"))]
    if not videos:
        text = "None recorded (set `videos = true` in the experiment config).\n"
        return ["## Videos\n", text], []
    lines = ["## Videos\n", "| course | controller | model | trial | result | video |"]
    lines.append("|---|---|---|---|---|---|")
    copied: list[Path] = []
    for video in videos:
        trial, model, controller, course = video.parent.name, *reversed(video.parts[-5:-2])
        result_path = video.parent / "result.json"
        outcome = "-"
        if result_path.exists():
            result = json.loads(result_path.read_text())
            outcome = (
                f"success in {result['time']:.0f} s"
                if result["success"]
                else f"{result['final_distance_to_goal']:.2f} m short"
            )
        target = video
        if copy_videos:
            target = report / "videos" / f"{course}-{controller}-{model}-{trial}.mp4"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(video, target)
            copied.append(target)
        link = os.path.relpath(target, report)
        lines.append(f"| {course} | {controller} | {model} | {trial} | {outcome} | [mp4]({link}) |")
    return [*lines, ""], copied
