"""How far a long plan has come, for whoever shows it (the CLI's progress, gRPC's stream),
and each motion as the plan appends it, for whoever uses it before the plan ends (the replay
alongside the planning, ``service.planning.alongside``).

A plan's stages run deep below the caller (the observed model, the view taker, the cell
plan, the replay), and none of those layers has any use for a progress callback of its
own; so the caller installs one for the duration of the work (``reporting``, ``watching``)
and each stage reports to it (``report``, ``planned``), as ``robots.geometry.resolving``
installs a file resolver.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.planning.cellplan import PlannedSegment

# (stage, done, total): e.g. ("planning", 5, 24) once the fifth of 24 tasks is planned;
# done == 0 when a stage begins.
Progress = Callable[[str, int, int], None]

_listener: ContextVar[Progress | None] = ContextVar("progress", default=None)


@contextmanager
def reporting(listener: Progress | None) -> Iterator[None]:
    """Send the stages reported inside the block to ``listener`` (None: to nobody)."""
    token = _listener.set(listener)
    try:
        yield
    finally:
        _listener.reset(token)


def report(stage: str, done: int, total: int) -> None:
    """Tell the installed listener, if any, that ``done`` of ``total`` of ``stage`` are done."""
    listener = _listener.get()
    if listener is not None:
        listener(stage, done, total)


def counter(stage: str) -> Callable[[int, int], None]:
    """A (done, total) callback for a library that counts its own steps (validate_plan's
    ``progress``), reporting them as ``stage``."""
    return lambda done, total: report(stage, done, total)


_watcher: ContextVar[Callable[[PlannedSegment], None] | None] = ContextVar("planned", default=None)


@contextmanager
def watching(watcher: Callable[[PlannedSegment], None] | None) -> Iterator[None]:
    """Send each segment a plan appends inside the block to ``watcher`` (None: to nobody)."""
    token = _watcher.set(watcher)
    try:
        yield
    finally:
        _watcher.reset(token)


def planned(segment: PlannedSegment) -> None:
    """Tell the installed watcher, if any, that the plan appended ``segment`` (a later view
    may still replace the last one: the finished plan's segments are the plan)."""
    watcher = _watcher.get()
    if watcher is not None:
        watcher(segment)
