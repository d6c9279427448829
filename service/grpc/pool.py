"""Worker processes for the CPU-bound jobs, with admission control and real cancellation.

Not concurrent.futures.ProcessPoolExecutor: its futures cannot be stopped once running, and
killing one of its processes breaks the whole pool. Here each worker is a process of its own
with its own pipe, forked from a forkserver that imported the planning stack once (a clean
process of multiprocessing's, not this gRPC server: forking a process with gRPC threads is
unsafe), so a new worker is ready in milliseconds instead of seconds of imports. A job whose
caller went away (cancelled, past its deadline) has its process terminated and replaced, so
the CPU is free for the next request at once. The replacement takes work only once it is
ready, so no request waits on a process still starting.

Admission is first come, first served: a request that finds every worker busy waits in a
bounded line and is handed the next free worker in its turn; past the line it is refused
at once with an estimate of when to try again, and its retry may wait in a second line of
the same length.
"""

from __future__ import annotations

import collections
import contextlib
import importlib
import logging
import multiprocessing as mp
import os
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

from service.grpc.admission import JobTimes, place_frees

log = logging.getLogger("cellseq.grpc.pool")
POLL = 0.02  # s between checks of the caller while a job runs
WAIT_POLL = 0.1  # s between checks of a waiting caller
# What the jobs import (service.grpc.jobs and the CLI load the planning stack, the learner and
# the store lazily): the forkserver imports it once, so a worker forked from it has it loaded
# and no request, nor any replacement worker, pays for it.
PRELOAD = (
    "service.grpc.jobs",
    "sequencing.training",
    "sequencing.sequencer",
    "service.learning.training",
    "service.learning.ordering",
    "service.learning.feedback",
    "service.store.modelstore",
    "service.store.training",
    "robots.motion",
    "robots.timing",
    "robots.validation",
    "service.planning.validated",
    "service.planning.observed",
    "service.web.view3d.build",
)
START_TIMEOUT = 120.0  # s for a worker to import the planning stack
RETRY_BOUNDS = (0.5, 30.0)  # s: the retry delay a refused request is told


class PoolFull(Exception):
    """Every worker busy and the queue full; ``retry_after`` estimates, in seconds, when a
    place is likely free."""

    def __init__(self, retry_after: float):
        super().__init__(f"all workers busy, queue full; retry after {retry_after:.1f} s")
        self.retry_after = retry_after


class Abandoned(Exception):
    """The caller cancelled or ran out of time; ``reason`` is "cancelled" or "deadline"."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


class JobFailed(Exception):
    """The job refused the request (``code``: invalid_argument, not_found) or crashed."""

    def __init__(self, code: str, message: str, violations: list[tuple[str, str]]):
        super().__init__(message)
        self.code, self.violations = code, violations


@dataclass
class _Worker:
    process: mp.process.BaseProcess
    conn: Connection


@dataclass
class _Ticket:
    """A waiting request's place in line; the pool sets ``worker`` when its turn comes."""

    job: str
    worker: _Worker | None = None
    turn: threading.Event = field(default_factory=threading.Event)


@dataclass
class PoolStats:
    """Counters tests and logs read."""

    admitted: int = 0  # jobs running or waiting for a worker now
    running: int = 0
    rejected: int = 0
    terminated: int = 0  # workers killed because their caller went away
    idle: int = 0  # ready workers without a job
    pids: list[int] = field(default_factory=list)


class WorkerPool:
    def __init__(self, workers: int, queue_size: int):
        if workers < 1 or queue_size < 0:
            raise ValueError("workers must be >= 1 and queue_size >= 0")
        self.workers, self.queue_size = workers, queue_size
        self._ctx = mp.get_context("forkserver")
        self._ctx.set_forkserver_preload([__name__, *PRELOAD])
        self._idle: list[_Worker] = []
        self._line: collections.deque[_Ticket] = collections.deque()
        self._all: dict[int, _Worker] = {}
        self._lock = threading.Lock()
        self._stats = PoolStats()
        self._times = JobTimes()  # each method's typical time on a worker
        self._promised: list[float] = []  # time.monotonic() of the turns given to refusals
        self._started: dict[int, tuple[str, float]] = {}  # worker pid: its job, when it began
        self._reserved: collections.Counter[str] = collections.Counter()  # admitted, by job
        self._closed = False

    def start(self, timeout: float = START_TIMEOUT) -> None:
        """Start every worker and wait until each has imported the planning stack."""
        started = [self._spawn() for _ in range(self.workers)]
        for w in started:
            if not _ready(w, timeout):
                raise RuntimeError(f"worker {w.process.pid} did not start")
            self._release(w)

    def stats(self) -> PoolStats:
        with self._lock:
            counts = {**self._stats.__dict__, "idle": len(self._idle), "pids": sorted(self._all)}
            return PoolStats(**counts)

    def reserve(self, job: str, attempt: int = 0) -> None:
        """Admit a request for ``job`` now or refuse it (PoolFull); ``run(..., reserved=True)``
        then uses the place. A long-running operation is admitted when it is started, so that
        a refusal reaches the call that started it."""
        with self._lock:
            # A retry may wait in a second line as long as the first, so that a client
            # refused once is served next time rather than losing its place again to
            # clients whose calls just ended and who ask again at once.
            limit = self.workers + self.queue_size * (2 if attempt else 1)
            if self._stats.admitted >= limit:
                self._stats.rejected += 1
                raise PoolFull(self._retry_after())
            self._stats.admitted += 1
            self._reserved[job] += 1

    def run(
        self,
        job: str,
        request: bytes,
        deadline: float | None,
        is_active: Callable[[], bool],
        attempt: int = 0,
    ) -> Iterator[bytes]:
        """The job's streamed messages, then its response; ``deadline`` is time.monotonic(),
        ``attempt`` how often the client was refused before (gRPC says so on a retry)."""
        for _, data in self.events(job, request, deadline, is_active, attempt):
            yield data

    def events(
        self,
        job: str,
        request: bytes,
        deadline: float | None,
        is_active: Callable[[], bool],
        attempt: int = 0,
        reserved: bool = False,
        started: Callable[[], None] | None = None,
    ) -> Iterator[tuple[str, bytes]]:
        """As ``run``, each message with its kind ("progress" or "result"); ``started`` is
        called (it must not raise) when a worker takes the job."""
        if not reserved:
            self.reserve(job, attempt)
        try:
            worker = self._acquire(job, deadline, is_active)
            if started is not None:
                started()
            yield from self._drive(worker, job, request, deadline, is_active)
        finally:
            self.unreserve(job)

    def unreserve(self, job: str) -> None:
        """Give back a place ``reserve`` took for ``job`` (the job ended, or never ran)."""
        with self._lock:
            self._stats.admitted -= 1
            self._reserved[job] -= 1

    def _retry_after(self) -> float:
        """When to come back (called under the lock): when a place should free for this
        refusal, the earlier refusals whose turn has not come yet each taking one before
        it (service.grpc.admission)."""
        now = time.monotonic()
        self._promised = [t for t in self._promised if t > now]
        running = [(job, now - began) for job, began in self._started.values()]
        waiting = collections.Counter(self._reserved)
        waiting.subtract(job for job, _ in running)
        queued = [t.job for t in self._line]
        waiting.subtract(queued)
        # Admitted but neither running nor in line yet (between admission and the queue).
        queued += [job for job, n in waiting.items() for _ in range(max(n, 0))]
        wait = place_frees(self._times, self.workers, running, queued, len(self._promised))
        low, high = RETRY_BOUNDS
        wait = min(max(wait, low), high)
        self._promised.append(now + wait)
        return wait

    def close(self) -> None:
        """Stop every worker (after the server drained its requests)."""
        with self._lock:
            self._closed = True
            workers = list(self._all.values())
            self._all.clear()
        for w in workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                w.conn.send(None)
        for w in workers:
            w.process.join(5)
            if w.process.is_alive():
                w.process.kill()
                w.process.join()

    def _acquire(self, job: str, deadline: float | None, is_active: Callable[[], bool]) -> _Worker:
        """A free worker for ``job``, in the order the requests came."""
        with self._lock:
            if self._idle and not self._line:
                return self._idle.pop()
            ticket = _Ticket(job)
            self._line.append(ticket)
        while not ticket.turn.wait(WAIT_POLL):
            try:
                _check(deadline, is_active)
            except Abandoned:
                with self._lock:
                    if ticket.worker is None:
                        self._line.remove(ticket)
                        raise
                self._release(ticket.worker)  # handed a worker as the caller left
                raise
        assert ticket.worker is not None
        return ticket.worker

    def _release(self, worker: _Worker) -> None:
        """Hand a free worker to the first request in line, else keep it idle."""
        with self._lock:
            if self._line:
                ticket = self._line.popleft()
                ticket.worker = worker
                ticket.turn.set()
            else:
                self._idle.append(worker)

    def _drive(self, worker, job, request, deadline, is_active) -> Iterator[tuple[str, bytes]]:
        budget = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        worker.conn.send((job, request, budget))
        with self._lock:
            self._stats.running += 1
            began, done = time.monotonic(), False
            self._started[worker.process.pid] = (job, began)
        try:
            while True:
                if not worker.conn.poll(POLL):
                    _check(deadline, is_active)
                    continue
                try:
                    message = worker.conn.recv()
                except EOFError:
                    raise JobFailed("internal", f"worker {worker.process.pid} died", []) from None
                kind = message[0]
                if kind == "progress":
                    yield kind, message[1]
                elif kind == "result":
                    done = True
                    yield kind, message[1]
                    return
                elif kind == "error":
                    done = True
                    raise JobFailed(*message[1:])
        finally:
            with self._lock:
                self._stats.running -= 1
                self._started.pop(worker.process.pid, None)
                if done:  # an abandoned job's time says nothing of its method
                    self._times.ended(job, time.monotonic() - began)
            if done:
                self._release(worker)
            else:  # abandoned mid-job (or the worker died): replace the process
                self._replace(worker)

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        environ = dict(os.environ)  # as a spawned worker would inherit it now
        process = self._ctx.Process(target=_serve, args=(child, self.workers, environ), daemon=True)
        process.start()
        child.close()
        worker = _Worker(process, parent)
        with self._lock:
            self._all[process.pid] = worker
        return worker

    def _replace(self, worker: _Worker) -> None:
        with self._lock:
            self._all.pop(worker.process.pid, None)
            self._stats.terminated += 1
        worker.process.terminate()
        worker.process.join(5)
        if worker.process.is_alive():
            worker.process.kill()
            worker.process.join()
        if self._closed:  # shutting down: no replacement
            return
        log.info("worker replaced", extra={"fields": {"pid": worker.process.pid}})
        threading.Thread(target=self._start_replacement, name="worker-start", daemon=True).start()

    def _start_replacement(self) -> None:
        """Spawn a worker and let it take work once it is ready (in the background: the
        request that replaced its predecessor is not kept waiting for it)."""
        fresh = self._spawn()
        if _ready(fresh, START_TIMEOUT) and not self._closed:
            log.info("worker ready", extra={"fields": {"pid": fresh.process.pid}})
            self._release(fresh)
            return
        with self._lock:
            self._all.pop(fresh.process.pid, None)
        fresh.process.kill()
        fresh.process.join()
        if not self._closed:
            log.error("worker did not start", extra={"fields": {"pid": fresh.process.pid}})


DEADLINE_SLACK = 0.25  # s: gRPC ends a call at its deadline a moment before our clock says so


def _ready(worker: _Worker, timeout: float) -> bool:
    try:
        return worker.conn.poll(timeout) and worker.conn.recv() == ("ready",)
    except (EOFError, OSError):  # it died while starting
        return False


def gone_reason(deadline: float | None) -> str:
    """Why a caller known to be gone went: "deadline" when its deadline has passed (within
    gRPC's slack), "cancelled" when it went away before."""
    past = deadline is not None and time.monotonic() >= deadline - DEADLINE_SLACK
    return "deadline" if past else "cancelled"


def _check(deadline: float | None, is_active: Callable[[], bool]) -> None:
    """Raise Abandoned when the caller is gone (gRPC also marks a call past its deadline
    inactive)."""
    if deadline is not None and time.monotonic() >= deadline:
        raise Abandoned("deadline")
    if not is_active():
        raise Abandoned(gone_reason(deadline))


def _serve(conn: Connection, workers: int, environ: dict[str, str]) -> None:
    """A worker's loop: import once, then run jobs until told to stop (one of ``workers``).
    ``environ`` is the server's environment when it started the worker (the forkserver's own
    is the one it had at the server's first worker: the served folders may have changed)."""
    os.environ.clear()
    os.environ.update(environ)
    from sequencing.threads import set_torch_threads
    from service.grpc.inputs import RequestError
    from service.grpc.jobs import JOBS

    for module in PRELOAD:
        importlib.import_module(module)
    set_torch_threads(jobs=workers)
    conn.send(("ready",))
    while (message := conn.recv()) is not None:
        job, request, budget = message
        try:
            result = JOBS[job](request, budget, lambda data: conn.send(("progress", data)))
            conn.send(("result", result))
        except RequestError as e:
            conn.send(("error", e.code, str(e), e.violations))
        except Exception as e:  # a bug: report it to the caller, keep the worker
            traceback.print_exc()
            conn.send(("error", "internal", f"{type(e).__name__}: {e}", []))
