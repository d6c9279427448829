"""Progress reported deep inside a job (service.planning.progress, the learner's stages)
streamed to the client as it happens: each step when it begins, when it ends, and in between
at most every ``EVERY`` seconds, so a long replay does not send a message per segment."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

from service.grpc.gen import planner_pb2 as pb

EVERY = 0.25  # s between a step's messages, its beginning and end aside


class Streamed:
    """A (step, done, total) listener that emits Progress messages: ``stages`` gives each
    step's Stage (``default`` for the others), ``wrap`` the bytes the job streams."""

    def __init__(
        self,
        emit: Callable[[bytes], None],
        began: float,
        stages: Mapping[str, int],
        wrap: Callable[[pb.Progress], bytes],
        default: int = pb.STAGE_UNSPECIFIED,
    ):
        self.emit, self.began, self.stages, self.wrap = emit, began, stages, wrap
        self.default = default
        self.step, self.sent = "", 0.0

    def __call__(self, step: str, done: int, total: int) -> None:
        now = time.perf_counter()
        if step == self.step and done < total and now - self.sent < EVERY:
            return
        self.step, self.sent = step, now
        event = pb.Progress(
            stage=self.stages.get(step, self.default),
            message=f"{step} {done}/{total}" if total else step,
            seconds=now - self.began,
            step=step,
            done=done,
            total=total,
        )
        self.emit(self.wrap(event))
