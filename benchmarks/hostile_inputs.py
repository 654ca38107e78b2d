"""Sweep hostile inputs across every command and count how each ends.

Run: ``.venv/bin/python benchmarks/hostile_inputs.py [--verbose]``. Each case is one
``tensegrity-mpc`` command line with a bad argument, file or folder (made in a temporary
folder), run in this process (Typer's ``CliRunner``). A case ends in one of:

- **clean refusal**: exit status 2, no traceback, and nothing written where it was not
  asked (the case's output folder absent or unchanged, no file outside the work folder);
- **traceback**: an exception the command did not turn into a message;
- **accepted bad input**: the command succeeded (exit 0) on input it should refuse, or
  wrote where it was not asked.

It prints a table of the cases and the counts; the aim is 0 tracebacks and 0 accepted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import traceback
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

VALID_COURSE = """name = "ok"
time_limit = 60.0
bounds = [-1.0, 3.0, -1.0, 1.0]
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 2.0
y = 0.0
radius = 0.3
[[boxes]]
name = "wall"
kind = "wall"
center = [1.0, 0.0, 0.2]
half_size = [0.05, 0.3, 0.2]
"""


def course(**replace: str) -> str:
    """The valid course with lines replaced (``key=new line``, keys as they start)."""
    lines = VALID_COURSE.splitlines()
    for start, line in replace.items():
        lines = [line if existing.startswith(start) else existing for existing in lines]
    return "\n".join(lines) + "\n"


COURSE_CASES = {
    "name with ../": course(name='name = "../escaped"'),
    "name with /": course(name='name = "a/b"'),
    "empty name": course(name='name = ""'),
    "time_limit inf": course(time_limit="time_limit = inf"),
    "time_limit nan": course(time_limit="time_limit = nan"),
    "time_limit negative": course(time_limit="time_limit = -5.0"),
    "time_limit huge": course(time_limit="time_limit = 1e12"),
    "bounds 1e308": course(bounds="bounds = [-1e308, 1e308, -1.0, 1.0]"),
    "bounds +-1000 m": course(bounds="bounds = [-1000.0, 1000.0, -1000.0, 1000.0]"),
    "bounds reversed": course(bounds="bounds = [3.0, -1.0, -1.0, 1.0]"),
    "bounds too short": course(bounds="bounds = [3.0, -1.0]"),
    "bounds strings": course(bounds='bounds = ["a", "b", "c", "d"]'),
    "heading inf": course(heading="heading = inf"),
    "start x nan": course(x="x = nan"),
    "goal radius 0": course(radius="radius = 0.0"),
    "goal radius huge": course(radius="radius = 1e6"),
    "box centre nan": course(center="center = [nan, 0.0, 0.2]"),
    "box half size 0": course(half_size="half_size = [0.0, 0.3, 0.2]"),
    "box half size huge": course(half_size="half_size = [1e9, 0.3, 0.2]"),
    "box kind unknown": course(kind='kind = "lava"'),
    "unknown key": VALID_COURSE + "colour = 3\n",
    "not TOML": "name = \n[[[",
    "binary file": "\x00\x01\x02",
    "missing goal": VALID_COURSE.split("[goal]")[0] + VALID_COURSE.split("radius = 0.3\n")[1],
    "10,000 boxes": VALID_COURSE
    + "".join(
        f'[[boxes]]\nname = "b{k}"\nkind = "floor"\ncenter = [-0.5, 0.5, 0.0]\n'
        "half_size = [0.01, 0.01, 0.01]\n"
        for k in range(10_000)
    ),
}


def cases(work: Path) -> list[tuple[str, list[str], Path | None]]:
    """``(label, arguments, output path that must not appear)``."""
    courses = work / "courses"
    courses.mkdir()
    found = []
    for label, text in COURSE_CASES.items():
        path = courses / f"{len(found):02d}.toml"
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        out = work / f"nav-{len(found)}"
        found.append((f"navigate: course {label}", ["navigate", "--course", str(path),
                      "--controller", "astar-reverse", "--primitive-effects", "table",
                      "--time-limit", "0.1", "--out", str(out)], out))  # fmt: skip
    for label, path in (("show", courses / "00.toml"), ("show ../ name", courses / "01.toml")):
        found.append((f"courses {label}", ["courses", "show", str(path)], None))
    evil = work / "evil.pt"
    marker = work / "payload-ran"
    import torch

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"format": "tensegrity-mpc/gnn-checkpoint", "x": Payload()}, evil)
    garbage = work / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    a_file = work / "a-file"
    a_file.write_text("")
    folder = work / "a-folder"
    folder.mkdir()
    from tensegrity_mpc.model.bundled import bundled_model_path

    bundled = bundled_model_path()
    nav = ["navigate", "--course", "flat", "--controller", "mppi"]
    for label, extra in {
        "pickled checkpoint": ["--model", str(evil)],
        "garbage checkpoint": ["--model", str(garbage)],
        "folder as checkpoint": ["--model", str(folder)],
        "missing checkpoint": ["--model", str(work / "nope.pt")],
        "seed -1": ["--seed", "-1"],
        "seed 2**32": ["--seed", str(2**32)],
        "seed 2**70": ["--seed", str(2**70)],
        "samples 0": ["--samples", "0"],
        "samples 10**9": ["--samples", str(10**9)],
        "horizon 0.7": ["--horizon", "0.7"],
        "horizon nan": ["--horizon", "nan"],
        "horizon inf": ["--horizon", "inf"],
        "clearance penalty inf": ["--clearance-penalty", "inf"],
        "stall recovery -1": ["--stall-recovery", "-1"],
        "face 6": ["--face", "6"],
        "face -1": ["--face", "-1"],
        "video period 0": ["--video-period", "0"],
        "video period inf": ["--video-period", "inf"],
        "time limit nan": ["--time-limit", "nan"],
        "device tpu": ["--device", "tpu"],
        "unknown controller": ["--controller", "teleport"],
        "unknown course": ["--course", "atlantis"],
        "primitive effects bogus": ["--primitive-effects", "bogus"],
        "preset bogus": ["--preset", "bogus"],
        "body weight -1": ["--body-weight", "-1"],
        "heading weight nan": ["--heading-weight", "nan"],
        "footprint radius 5": ["--footprint-radius", "5"],
        "noise correlation 1": ["--noise-correlation", "1"],
        "rerun not .rrd": ["--rerun", str(work / "episode.mp4")],
        "rerun in a missing folder": ["--rerun", str(work / "missing" / "episode.rrd")],
    }.items():
        out = work / f"nav-{label.replace(' ', '-').replace('*', '')}"
        found.append((f"navigate: {label}", [*nav, *extra, "--out", str(out)], out))
    found.append(("navigate: --out under a file", [*nav, "--out", str(a_file / "x")], None))
    found.append(("navigate: --out is a file", [*nav, "--out", str(a_file)], None))
    collect = ["collect", "--courses", "flat", "--episodes", "1", "--duration", "0.2"]
    for label, extra in {
        "seed -1": ["--seed", "-1"],
        "episodes 0": ["--episodes", "0"],
        "episodes 10**7": ["--episodes", str(10**7)],
        "duration inf": ["--duration", "inf"],
        "noise nan": ["--end-cap-noise", "nan"],
        "evaluation course": ["--courses", "obstacle_course_3d"],
        "unknown controller": ["--controller", "teleport"],
        "pickled checkpoint": ["--controller", "mppi", "--model", str(evil)],
        "unknown option": ["--bogus"],
    }.items():
        out = work / f"data-{label.replace(' ', '-').replace('*', '')}"
        found.append((f"collect: {label}", [*collect, *extra, "--out", str(out)], out))
    found.append(("collect: --out is a file", [*collect, "--out", str(a_file)], None))
    configs = work / "configs"
    configs.mkdir()
    for label, kind, text in (
        ("experiment: trials 10**9", "experiment", "trials = 1000000000\n"),
        ("experiment: seed -1", "experiment", "seed = -1\n"),
        ("experiment: time_limit nan", "experiment", "time_limit = nan\n"),
        ("experiment: horizon inf", "experiment", "horizon = inf\n"),
        ("experiment: unknown controller", "experiment", 'controllers = ["teleport"]\n'),
        ("experiment: model is pickled", "experiment", f'model = "{evil}"\n'),
        ("experiment: not TOML", "experiment", "[[[\n"),
        ("loop: mppi_horizon inf", "loop", "mppi_horizon = inf\n"),
        ("loop: seed 2**40", "loop", f"seed = {2**40}\n"),
        ("loop: missing keys", "loop", "iterations = 2\n"),
        ("train: steps -1", "train", "steps = -1\n"),
        ("train: learning rate nan", "train", "learning_rate = nan\n"),
        ("train: unknown key", "train", "colour = 1\n"),
    ):
        path = configs / f"{len(found)}.toml"
        path.write_text(text)
        out = work / f"run-{len(found)}"
        if kind == "experiment":
            arguments = ["experiment", "--config", str(path), "--out", str(out)]
        elif kind == "loop":
            arguments = ["loop", "--config", str(path), "--out", str(out)]
        else:
            arguments = ["train", str(folder), "--config", str(path), "--out", str(out)]
        found.append((label, arguments, out))
    found += [
        ("experiment: config is a folder", ["experiment", "--config", str(folder), "--out",
         str(work / "e1")], work / "e1"),
        ("loop: config is a folder", ["loop", "--config", str(folder), "--out", str(work / "l1")],
         work / "l1"),
        ("train: dataset is not one", ["train", str(folder), "--out", str(work / "t1")],
         work / "t1"),
        ("train: --initial pickled", ["train", str(folder), "--initial", str(evil), "--out",
         str(work / "t2")], work / "t2"),
        ("evaluate-model: pickled", ["evaluate-model", "--model", str(evil), "--data",
         str(folder), "--out", str(work / "v1")], work / "v1"),
        ("evaluate-model: horizon inf", ["evaluate-model", "--model", str(bundled), "--data",
         str(folder), "--horizon", "inf", "--out", str(work / "v2")], work / "v2"),
        ("export-model: pickled", ["export-model", str(evil), "--out", str(work / "x.pt")],
         work / "x.pt"),
        ("export-model: out is a folder", ["export-model", str(bundled), "--out", str(folder)],
         None),
        ("report: not a run folder", ["report", str(folder)], folder / "report"),
        ("report: missing folder", ["report", str(work / "nope")], None),
        ("report: ablation is a folder", ["report", str(folder), "--ablation", str(folder)],
         folder / "report"),
        ("demo: seed -1", ["demo", "--seed", "-1", "--out", str(work / "d1")], work / "d1"),
        ("demo: seconds 0", ["demo", "--seconds", "0", "--out", str(work / "d2")], work / "d2"),
        ("demo: course ../ name", ["demo", "--course", str(courses / "00.toml"), "--out",
         str(work / "d3")], work / "d3"),
        ("primitives video: unknown", ["primitives", "video", "hop", "--out",
         str(work / "p.mp4")], work / "p.mp4"),
        ("primitives video: face 9", ["primitives", "video", "cw", "--face", "9", "--out",
         str(work / "p2.mp4")], work / "p2.mp4"),
        ("primitives show: gaits is a folder", ["primitives", "show", "--measure", "--gaits",
         str(folder)], None),
        ("courses show: variant seed -1", ["courses", "show", "flat_obstacles_random",
         "--variant-seed", "-1"], None),
    ]  # fmt: skip
    return found


def outside_files(work: Path, before: set[Path]) -> list[Path]:
    """Files created next to the work folder (outside it) since ``before``."""
    return [path for path in work.parent.iterdir() if path not in before and path != work]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--verbose", action="store_true", help="print each case's stderr")
    arguments = parser.parse_args()
    from typer.testing import CliRunner

    from tensegrity_mpc.cli import app

    counts = {"clean refusal": 0, "traceback": 0, "accepted bad input": 0}
    rows = []
    with tempfile.TemporaryDirectory() as temporary:
        root = Path(temporary)
        work = root / "work"
        work.mkdir()
        os.chdir(work)
        before = set(root.iterdir())
        for label, command, out in cases(work):
            result = CliRunner().invoke(app, command)
            error = result.exception
            escaped = outside_files(work, before)
            if error is not None and not isinstance(error, SystemExit):
                outcome = "traceback"
                detail = "".join(traceback.format_exception_only(error)).strip()
            elif result.exit_code == 2 and not escaped and (out is None or not out.exists()):
                outcome = "clean refusal"
                lines = [line.strip(" │╭╰╮╯─") for line in result.stderr.splitlines()]
                words = [
                    line
                    for line in lines
                    if any(c.isalpha() for c in line)
                    and line != "Error"
                    and not line.startswith(("Usage:", "Try "))
                ]
                detail = " ".join(words)
            else:
                outcome = "accepted bad input"
                detail = f"exit {result.exit_code}" + (f", wrote {escaped}" if escaped else "")
                if out is not None and out.exists():
                    detail += f", wrote {out.name}"
            if (work / "payload-ran").exists():
                outcome, detail = "accepted bad input", "the pickled payload ran"
                (work / "payload-ran").unlink()
            counts[outcome] += 1
            rows.append((label, outcome, detail[:110]))
            if arguments.verbose:
                print(f"--- {label}: {outcome}\n{result.stderr}")
    width = max(len(label) for label, _, _ in rows)
    for label, outcome, detail in rows:
        print(f"{label:{width}s}  {outcome:18s}  {detail}")
    print()
    print(f"{len(rows)} hostile cases: " + ", ".join(f"{n} {k}" for k, n in counts.items()))


if __name__ == "__main__":
    main()
