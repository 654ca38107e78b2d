"""Tasks run serially or on a local Ray instance; a dead worker's task is retried."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from ray import cloudpickle

from tensegrity_mpc.errors import UserError
from tensegrity_mpc.parallel import ParallelSettings, parallel_session, run_tasks

# The workers cannot import this test module: its functions travel by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def square(value: int) -> int:
    return value * value


def die_once(marker: Path, value: int) -> int:
    """Kills its own worker process the first time (as an out-of-memory kill would)."""
    if not marker.exists():
        marker.write_text("died once")
        os._exit(1)
    return value + 1


def refuse(value: int) -> int:
    raise UserError(f"task {value} refused")


def gather(function, tasks, settings) -> dict[int, object]:
    results: dict[int, object] = {}
    run_tasks(function, tasks, settings, lambda index, result: results.setdefault(index, result))
    return results


def test_serial_and_ray_give_the_same_results():
    tasks = [(value,) for value in range(5)]
    serial = gather(square, tasks, ParallelSettings(workers=1))
    with parallel_session(ParallelSettings(workers=2)):
        on_ray = gather(square, tasks, ParallelSettings(workers=2))
        retried = gather(die_once, [(Path(os.environ["MARKER"]), 41)], ParallelSettings(workers=2))
        with pytest.raises(UserError, match="task 3 refused"):
            gather(refuse, [(3,)], ParallelSettings(workers=2))
    assert serial == on_ray == {value: value * value for value in range(5)}
    assert retried == {0: 42}


@pytest.fixture(autouse=True)
def marker(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("MARKER", str(tmp_path / "died"))


def test_a_task_whose_worker_always_dies_fails_in_one_line(tmp_path: Path):
    def always_die() -> int:
        os._exit(1)

    with pytest.raises(UserError, match="task 0 failed 2 times"):
        gather(always_die, [()], ParallelSettings(workers=2, retries=1))


def test_bad_parallel_settings_are_refused():
    with pytest.raises(UserError, match="--workers must be at least 1"):
        ParallelSettings(workers=0)
