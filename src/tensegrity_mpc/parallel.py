"""Running independent tasks (navigation trials, data-collection episodes) serially or on Ray.

``run_tasks(function, tasks, settings, on_result)`` calls ``function(*task)`` for every task
and hands each result to ``on_result(index, result)`` in the calling process, as results
arrive (so the caller records progress the moment a task finishes).

- ``workers == 1`` and no address: serially in this process, without Ray (for debugging).
- otherwise on Ray: a local instance with ``workers`` CPUs (default: every core), or the
  existing cluster at ``ray_address``, with at most ``workers`` tasks in flight there.
  A task whose worker process dies is retried ``retries`` times; an exception raised by
  the task itself is not retried (it would fail the same way: every task is seeded) and is
  re-raised here as it was raised.

Each Ray worker runs PyTorch and MuJoCo on one thread (``OMP_NUM_THREADS=1``): two
processes with two threads each on two cores were measured 20x slower than one thread each.
Paths inside tasks must be absolute, and on a cluster on a filesystem every node shares.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from tensegrity_mpc.errors import UserError

WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass(frozen=True)
class ParallelSettings:
    """Where tasks run: ``workers`` (``None``: every core here, or no cap on a cluster;
    ``1``: serial, no Ray), ``ray_address`` (an existing cluster, e.g. ``"auto"`` or
    ``"ray://head:10001"``), ``retries`` (re-runs of a task whose worker died)."""

    workers: int | None = None
    ray_address: str | None = None
    retries: int = 2

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise UserError(f"--workers must be at least 1, got {self.workers}")
        if self.retries < 0:
            raise UserError(f"retries must be at least 0, got {self.retries}")

    @property
    def serial(self) -> bool:
        return self.workers == 1 and self.ray_address is None


def _import_ray():
    try:
        import ray
    except ImportError:  # pragma: no cover - ray is a dependency; kept for slim installs
        raise UserError(
            "Ray is not installed: pip install 'ray>=2.60', or run with --workers 1"
        ) from None
    return ray


def _start_ray(ray, settings: ParallelSettings) -> bool:
    """Connect to (or start) Ray; True when this call started it (and must stop it)."""
    if ray.is_initialized():
        return False
    runtime_env = {"env_vars": dict(WORKER_ENVIRONMENT)}
    try:
        if settings.ray_address is not None:
            ray.init(address=settings.ray_address, runtime_env=runtime_env, log_to_driver=False)
        else:
            ray.init(
                num_cpus=settings.workers or os.cpu_count() or 1,
                include_dashboard=False,
                runtime_env=runtime_env,
                log_to_driver=False,
            )
    except ConnectionError as error:
        raise UserError(
            f"cannot reach the Ray cluster at {settings.ray_address}: {error}"
        ) from None
    return True


@contextlib.contextmanager
def parallel_session(settings: ParallelSettings) -> Iterator[None]:
    """Keep one Ray connection open across several ``run_tasks`` calls (a loop's
    collections), instead of starting Ray for each; nothing for serial settings."""
    if settings.serial:
        yield
        return
    ray = _import_ray()
    started = _start_ray(ray, settings)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def run_tasks(
    function: Callable[..., Any],
    tasks: Sequence[tuple],
    settings: ParallelSettings,
    on_result: Callable[[int, Any], None],
) -> None:
    """Run ``function(*task)`` for each task; ``on_result(index, result)`` as each ends."""
    if not tasks:
        return
    if settings.serial:
        for index, task in enumerate(tasks):
            on_result(index, function(*task))
        return
    ray = _import_ray()
    started = _start_ray(ray, settings)
    try:
        remote = ray.remote(num_cpus=1, max_retries=settings.retries, retry_exceptions=False)(
            function
        )
        limit = settings.workers or len(tasks)
        pending = list(enumerate(tasks))
        in_flight: dict[Any, int] = {}
        while pending or in_flight:
            while pending and len(in_flight) < limit:
                index, task = pending.pop(0)
                in_flight[remote.remote(*task)] = index
            finished, _ = ray.wait(list(in_flight), num_returns=1)
            for reference in finished:
                index = in_flight.pop(reference)
                try:
                    result = ray.get(reference)
                except ray.exceptions.RayTaskError as error:
                    cause = getattr(error, "cause", None)
                    if isinstance(cause, BaseException):
                        raise cause from None
                    raise
                except ray.exceptions.RayError as error:
                    raise UserError(
                        f"task {index} failed {settings.retries + 1} times "
                        f"({type(error).__name__}); finished tasks are kept, run again to retry"
                    ) from None
                on_result(index, result)
    finally:
        if started:
            ray.shutdown()
