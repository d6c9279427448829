"""Progress of a long command on stderr: a live display of each stage and its count on a
terminal ("planning 5/24"), one line per stage otherwise (a log, a pipe), nothing with
``--quiet``. stdout keeps the result alone, so ``--json`` output stays one document."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from service.cli.render import err

if TYPE_CHECKING:
    from rich.progress import TaskID

Listener = Callable[[str, int, int], None]  # (stage, done, total), as service.planning.progress


@contextmanager
def shown(quiet: bool) -> Iterator[Listener | None]:
    """A listener that shows the stages reported to it (None with ``quiet``)."""
    if quiet:
        yield None
    elif err.is_terminal:
        with _live() as listener:
            yield listener
    else:
        yield _lines()


@contextmanager
def _live() -> Iterator[Listener]:
    """Rich's progress: a row per stage with its bar and count, gone when the command ends.
    Imported here: a command that fails early, or runs in a pipe, does not wait for it."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=err, transient=True) as bars:
        rows: dict[str, TaskID] = {}

        def update(stage: str, done: int, total: int) -> None:
            if stage not in rows:
                rows[stage] = bars.add_task(stage, total=total or None)
            bars.update(rows[stage], completed=done, total=total or None)

        yield update


def _lines() -> Listener:
    """One line on stderr as each stage begins, with the seconds since the command began."""
    began, seen = time.perf_counter(), set()

    def update(stage: str, done: int, total: int) -> None:
        if stage in seen:
            return
        seen.add(stage)
        count = f" ({total})" if total else ""
        err.print(f"[{time.perf_counter() - began:6.1f} s] {stage}{count}", markup=False)

    return update
