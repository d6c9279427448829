"""The ground-truth replay alongside the planning, in a second process: each segment is
replayed as the plan appends it, so on a machine with a core to spare the report is ready
soon after the plan (`cellseq plan`: the replay was 0.5-0.8 s of a 3.8-5.6 s command, idle).

The process is forked when the planning starts, with the planner's modules, the robot and
the cell already loaded; it builds the ground-truth worlds while the parent plans, replays
each segment it is sent (``robots.validation.Replay.segment``), and at the end assembles the
report from the finished plan's segments (``Replay.report``), replaying any the plan
replaced after appending it (a view's hold). Nothing goes back into the plan: the report
is evaluation, as in process. Forking is for a command's own process (the CLI), not for a
server's, whose threads a fork would copy half of.
"""

from __future__ import annotations

import logging
import os
import pickle
import socket
import sys
import traceback
from typing import TYPE_CHECKING, BinaryIO

from robots.cell import Cell
from robots.robot import Robot
from robots.validation import Replay, Segment, SegmentReplay, ValidationReport

if TYPE_CHECKING:
    from service.planning.cellplan import PlannedSegment


class ReplayFailed(RuntimeError):
    """The replaying process failed or ended without a report."""


class ReplayAlongside:
    """A forked process replaying the segments it is sent; ``close`` ends it (a context)."""

    def __init__(self, robot: Robot, cell: Cell):
        ours, theirs = socket.socketpair()
        for stream in (sys.stdout, sys.stderr):  # the child would write their buffers again
            stream.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns, never runs the parent's exit handlers
            ours.close()
            code = 1
            try:
                _quiet()
                _serve(theirs.makefile("rb"), theirs.makefile("wb"), robot, cell)
                code = 0
            finally:
                os._exit(code)
        theirs.close()
        self.pid, self.sock = pid, ours
        self._out, self._in = ours.makefile("wb"), ours.makefile("rb")
        self._sent: dict[int, PlannedSegment] = {}  # by id: kept, so no id is reused

    def __enter__(self) -> ReplayAlongside:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, planned: PlannedSegment) -> None:
        """Replay ``planned`` now (a ``service.planning.progress.watching`` watcher)."""
        self._sent[id(planned)] = planned
        _write(self._out, (id(planned), planned.segment))

    def report(self, plan: list[PlannedSegment]) -> ValidationReport:
        """The report of the finished plan ``plan``: segments sent as they are replayed, the
        others (replaced or never sent) replayed now."""
        final = [id(p) if self._sent.get(id(p)) is p else p.segment for p in plan]
        _write(self._out, final)
        try:
            kind, value = pickle.load(self._in)
        except (EOFError, OSError) as e:
            raise ReplayFailed(f"the replay ended without a report ({e or 'closed'})") from e
        if kind != "report":
            raise ReplayFailed(f"the replay failed:\n{value}")
        return value

    def close(self) -> None:
        """End the process (at once if it is still waiting for segments) and reap it."""
        for stream in (self._out, self._in):
            stream.close()
        self.sock.close()
        os.waitpid(self.pid, 0)


def _quiet() -> None:
    """The child says nothing but its report: its standard streams and logging go nowhere,
    so no warning waits on a stream lock another thread of the parent (the progress display)
    held when it forked, and it holds no pipe a reader of the parent's output waits on."""
    nowhere = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):
        os.dup2(nowhere, fd)
    os.close(nowhere)
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115  for the process's life
    logging.disable(logging.CRITICAL)


def _write(out: BinaryIO, message: object) -> None:
    pickle.dump(message, out, protocol=pickle.HIGHEST_PROTOCOL)
    out.flush()


def _serve(inbox: BinaryIO, outbox: BinaryIO, robot: Robot, cell: Cell) -> None:
    """Replay what arrives until the finished plan does; then send its report (or why not)."""
    try:
        replay = Replay(robot, cell)
        for tool in sorted({t.tool for t in cell.require_part().tasks}):
            replay.world(tool)  # while the parent computes its first segment
        done: dict[int, tuple[Segment, SegmentReplay]] = {}
        while not isinstance(message := pickle.load(inbox), list):
            key, segment = message
            done[key] = segment, replay.segment(segment)
        runs = [done[m] if isinstance(m, int) else (m, replay.segment(m)) for m in message]
        report = replay.report([s for s, _ in runs], [r for _, r in runs])
        _write(outbox, ("report", report))
    except EOFError:  # the parent closed: the plan failed, nothing to report
        return
    except BaseException:
        _write(outbox, ("error", traceback.format_exc()))
        raise
