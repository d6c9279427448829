"""How long a refused request should wait before it tries again: the expected time until a
place among the admitted jobs frees, from each method's typical job time.

A single moving average over every job let one cancelled five-minute Train tell every short
call to come back in 30 s while calls took 2 s. Here each method has its own estimate, only
jobs that ended enter it (a cancelled or abandoned job's time says nothing of the method), and
the wait is read off a first-come-first-served replay of the jobs admitted now: when the
running ones should end, and when the queued ones would start and end on the first free
worker. Successive refusals are promised successive places, so that refused clients do not
all come back at once.
"""

from __future__ import annotations

import heapq
import statistics
from dataclasses import dataclass, field

SMOOTHING = 0.2  # weight of a method's newest job time in its moving average
OVERDUE = 0.25  # a job past its estimate is taken to need this share of it again
DEFAULT_SECONDS = 1.0  # a method with no job ended yet, when no method has one


@dataclass
class JobTimes:
    """Each method's typical time on a worker (moving average over the jobs that ended)."""

    seconds: dict[str, float] = field(default_factory=dict)

    def ended(self, job: str, seconds: float) -> None:
        """A job of ``job`` ended after ``seconds`` on its worker."""
        before = self.seconds.get(job)
        self.seconds[job] = (
            seconds if before is None else (1 - SMOOTHING) * before + SMOOTHING * seconds
        )

    def of(self, job: str | None) -> float:
        """The estimate for ``job``; for an unknown or unseen one, the median of the others."""
        if job in self.seconds:
            return self.seconds[job]
        return statistics.median(self.seconds.values()) if self.seconds else DEFAULT_SECONDS


def place_frees(
    times: JobTimes,
    workers: int,
    running: list[tuple[str, float]],
    queued: list[str | None],
    promised: int = 0,
) -> float:
    """Seconds until the ``promised``-th next admitted job ends (0: the first), given the
    ``running`` jobs (method, seconds they have run), the ``queued`` ones in their order
    (method, None where not known yet) and ``workers``."""
    busy = [(max(times.of(j) - ran, OVERDUE * times.of(j)), True) for j, ran in running]
    free = busy + [(0.0, False)] * max(workers - len(busy), 0)
    heapq.heapify(free)
    ends: list[float] = []
    for job in queued:
        at, ends_a_job = heapq.heappop(free)
        if ends_a_job:
            ends.append(at)
        heapq.heappush(free, (at + times.of(job), True))
    ends = sorted(ends + [at for at, ends_a_job in free if ends_a_job])
    if promised < len(ends):
        return ends[promised]
    # Past every admitted job: places free as the promised retries' own jobs end, each of
    # a typical length, spread over the workers.
    last = ends[-1] if ends else 0.0
    typical = statistics.median(times.seconds.values()) if times.seconds else DEFAULT_SECONDS
    return last + (promised - len(ends) + 1) * typical / workers
