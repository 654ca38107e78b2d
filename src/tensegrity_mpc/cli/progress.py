"""The one progress display of the command line, on rich, written to stderr (stdout
carries the results).

On a terminal it is a live bar with the fields a command names; in a log file (stderr
not a terminal) it writes a plain line each time ``completed`` has grown by
``log_every`` (and at the end), so a long run in the background still says how it goes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


class ProgressBar:
    """Handle of a running display: ``update(completed=..., total=..., **fields)``,
    ``advance()``."""

    def __init__(
        self,
        progress: Progress,
        label: str,
        total: float | None,
        fields: dict[str, str],
        console: Console,
        log_every: float | None,
        template: str,
    ) -> None:
        self.progress, self.label, self.console = progress, label, console
        self.task = progress.add_task(label, total=total, **fields)
        self.log_every, self.template = log_every, template
        self.next_log = 0.0
        self.fields = dict(fields)
        self.completed = 0.0

    def update(
        self, completed: float | None = None, total: float | None = None, **fields: str
    ) -> None:
        if completed is not None:
            self.completed = completed
        self.fields.update(fields)
        self.progress.update(self.task, completed=completed, total=total, **fields)
        if (
            not self.console.is_terminal
            and self.log_every is not None
            and self.completed >= self.next_log
        ):
            self.log()
            self.next_log = self.completed + self.log_every

    def advance(self) -> None:
        self.update(completed=self.completed + 1)

    def log(self) -> None:
        text = self.template.format(completed=self.completed, **self.fields)
        self.console.print(f"{self.label}: {text}", highlight=False, soft_wrap=True)


@contextlib.contextmanager
def progress_bar(
    label: str,
    total: float | None,
    fields: dict[str, str] | None = None,
    show_count: bool = True,
    log_every: float | None = None,
    log_template: str = "{completed:g}",
) -> Iterator[ProgressBar]:
    """A progress display for ``total`` units of work (``None``: not known yet).

    ``fields`` (name -> initial text) are shown after the bar and can be updated;
    ``show_count`` shows "done/total" (off for work counted in seconds);
    ``log_every``/``log_template`` set the lines written when stderr is not a terminal.
    """
    console = Console(stderr=True)
    fields = fields or {}
    columns = [TextColumn(label), BarColumn()]
    if show_count:
        columns.append(MofNCompleteColumn())
    columns += [TextColumn(f"{{task.fields[{name}]}}") for name in fields]
    columns.append(TimeRemainingColumn())
    # A log file gets the plain lines only, not rich's last frame of the bar.
    with Progress(*columns, console=console, disable=not console.is_terminal) as progress:
        bar = ProgressBar(progress, label, total, fields, console, log_every, log_template)
        yield bar
        if not console.is_terminal and log_every is not None:
            bar.log()
