"""Worker processes for the CPU-bound jobs, with admission control and real cancellation.

Not concurrent.futures.ProcessPoolExecutor: its futures cannot be stopped once running, and
killing one of its processes breaks the whole pool. Here each worker is a spawned process
with its own pipe; a job whose caller went away (cancelled, past its deadline) has its
process terminated and replaced, so the CPU is free for the next request at once.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import queue
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection

log = logging.getLogger("cellseq.grpc.pool")
POLL = 0.02  # s between checks of the caller while a job runs


class PoolFull(Exception):
    """Every worker busy and the queue full."""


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
class PoolStats:
    """Counters tests and logs read."""

    admitted: int = 0  # jobs running or waiting for a worker now
    running: int = 0
    rejected: int = 0
    terminated: int = 0  # workers killed because their caller went away
    pids: list[int] = field(default_factory=list)


class WorkerPool:
    def __init__(self, workers: int, queue_size: int):
        if workers < 1 or queue_size < 0:
            raise ValueError("workers must be >= 1 and queue_size >= 0")
        self.workers, self.queue_size = workers, queue_size
        self._ctx = mp.get_context("spawn")
        self._idle: queue.Queue[_Worker] = queue.Queue()
        self._all: dict[int, _Worker] = {}
        self._lock = threading.Lock()
        self._stats = PoolStats()

    def start(self, timeout: float = 120.0) -> None:
        """Start every worker and wait until each has imported the planning stack."""
        started = [self._spawn() for _ in range(self.workers)]
        for w in started:
            if not w.conn.poll(timeout) or w.conn.recv() != ("ready",):
                raise RuntimeError(f"worker {w.process.pid} did not start")
            self._idle.put(w)

    def stats(self) -> PoolStats:
        with self._lock:
            return PoolStats(**{**self._stats.__dict__, "pids": sorted(self._all)})

    def run(
        self, job: str, request: bytes, deadline: float | None, is_active: Callable[[], bool]
    ) -> Iterator[bytes]:
        """The job's streamed messages, then its response; ``deadline`` is time.monotonic()."""
        with self._lock:
            if self._stats.admitted >= self.workers + self.queue_size:
                self._stats.rejected += 1
                raise PoolFull()
            self._stats.admitted += 1
        try:
            worker = self._acquire(deadline, is_active)
            yield from self._drive(worker, job, request, deadline, is_active)
        finally:
            with self._lock:
                self._stats.admitted -= 1

    def close(self) -> None:
        """Stop every worker (after the server drained its requests)."""
        with self._lock:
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

    def _acquire(self, deadline: float | None, is_active: Callable[[], bool]) -> _Worker:
        while True:
            _check(deadline, is_active)
            try:
                return self._idle.get(timeout=POLL * 5)
            except queue.Empty:
                continue

    def _drive(self, worker, job, request, deadline, is_active) -> Iterator[bytes]:
        budget = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        worker.conn.send((job, request, budget))
        with self._lock:
            self._stats.running += 1
        done = False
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
                    yield message[1]
                elif kind == "result":
                    done = True
                    yield message[1]
                    return
                elif kind == "error":
                    done = True
                    raise JobFailed(*message[1:])
        finally:
            with self._lock:
                self._stats.running -= 1
            if done:
                self._idle.put(worker)
            else:  # abandoned mid-job (or the worker died): replace the process
                self._replace(worker)

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe()
        process = self._ctx.Process(target=_serve, args=(child,), daemon=True)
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
        log.info("worker replaced", extra={"fields": {"pid": worker.process.pid}})
        fresh = self._spawn()
        self._idle.put(fresh)  # its "ready" is skipped by the next job's reader


DEADLINE_SLACK = 0.25  # s: gRPC ends a call at its deadline a moment before our clock says so


def _check(deadline: float | None, is_active: Callable[[], bool]) -> None:
    """Raise Abandoned when the caller is gone: "deadline" when its deadline passed (gRPC
    then also marks the call inactive), "cancelled" when it went away before."""
    past = deadline is not None and time.monotonic() >= deadline - DEADLINE_SLACK
    if deadline is not None and time.monotonic() >= deadline:
        raise Abandoned("deadline")
    if not is_active():
        raise Abandoned("deadline" if past else "cancelled")


def _serve(conn: Connection) -> None:
    """A worker's loop: import once, then run jobs until told to stop."""
    import torch

    from service.grpc.inputs import RequestError
    from service.grpc.jobs import JOBS

    torch.set_num_threads(1)  # one job per core: a second thread only contends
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
