"""Progress on long runs: a live bar in a terminal, plain lines in a log.

Rich draws nothing until the end when its output is not a terminal (CI logs, ``| tee``,
``nohup``), so there :class:`LineProgress` prints one line when a task starts, at every
``step`` of its total and when it ends — with the elapsed time; with ``step=None`` only the
line when it ends (``quadfibs evaluate`` and ``compare``: one line per family). Both take the
subset of Rich's ``Progress`` API the commands use: ``add_task``, ``advance``, ``update``.
"""

from __future__ import annotations

import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


class LineProgress:
    """Rich's ``Progress`` API, written as one plain line per ``step`` of each task's total.

    ``step=None``: one line per task, when it finishes.
    """

    def __init__(self, console: Console, step: float | None = 0.1) -> None:
        self.console, self.step = console, step
        self.tasks: dict[int, dict] = {}

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def add_task(self, description: str, total: float, suffix=None, **_) -> int:
        """A task; ``suffix()``, if given, is appended to its last line (e.g. the time left)."""
        task = len(self.tasks)
        self.tasks[task] = {"description": description, "total": float(total), "done": 0.0,
                            "shown": 0.0, "t0": time.perf_counter(), "suffix": suffix}
        if self.step is not None:
            self.console.print(f"{description}: 0/{total:,.0f}")
        return task

    def advance(self, task: int, advance: float = 1.0) -> None:
        self.update(task, completed=self.tasks[task]["done"] + advance)

    def update(self, task: int, completed: float | None = None, **_) -> None:
        t = self.tasks[task]
        if completed is None:
            return
        t["done"] = min(float(completed), t["total"])
        finished = t["done"] >= t["total"]
        if finished and t["shown"] >= t["total"]:
            return
        if finished or (self.step is not None
                        and t["done"] - t["shown"] >= self.step * t["total"]):
            t["shown"] = t["done"]
            tail = t["suffix"]() if finished and t["suffix"] is not None else ""
            self.console.print(f"{t['description']}: {t['done']:,.0f}/{t['total']:,.0f} "
                               f"({time.perf_counter() - t['t0']:.0f} s){tail}")


def progress_display(console: Console | None, step: float | None = 0.1
                     ) -> Progress | LineProgress:
    """A live bar in a terminal, plain lines otherwise, nothing for ``console=None``.

    ``step``: in plain lines, one at every this share of a task (None: only when it ends).
    """
    if console is not None and not console.is_terminal:
        return LineProgress(console, step)
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), console=console,
                    transient=False, disable=console is None)
