"""Long-running operations (AIP-151): Train and StartPlanCell answer at once with a
google.longrunning.Operation and run in the background on this server's workers.

An operation's record lives in the store ($CELLSEQ_DB), not in this process: behind a load
balancer the Get, Wait, Cancel, List and Delete calls (the google.longrunning.Operations
service) reach any replica, and each answers from the store. A cancel asked of another
replica is seen here within ``RENEW_SECONDS``. The server running an operation renews its
record while it runs; one whose server was killed stops being renewed and is ended as
ABORTED after its silent limit (``SILENT_LIMIT`` unless the server was given another:
``cellseq serve --silent-limit``) by whichever replica looks next.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import socket
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import timedelta

import grpc
from google.longrunning import operations_pb2
from google.protobuf import any_pb2, message
from google.rpc import status_pb2
from sqlalchemy.exc import SQLAlchemyError

from service.grpc import errors
from service.grpc.gen import planner_pb2 as pb
from service.grpc.pool import Abandoned, JobFailed, WorkerPool
from service.store import operations as records
from service.store.db import Store, StoreError, open_store

log = logging.getLogger("cellseq.grpc.operations")
PREFIX = "operations/"
RENEW_SECONDS = 2.0  # a running operation's record renewed, and cancel requests read, this often
SILENT_LIMIT = timedelta(seconds=30)  # not renewed for this long: its server stopped
# A shorter limit would end an operation whose server is alive after one slow renewal.
MIN_SILENT_LIMIT = timedelta(seconds=3 * RENEW_SECONDS)
MAX_SECONDS = 3600.0  # an operation's own deadline
MAX_WAIT_SECONDS = 60.0  # WaitOperation holds a call at most this long (the client asks again)
WAIT_POLL = 0.5  # s between reads of the store while waiting on another replica's operation
MAX_WAITERS = 16  # WaitOperation calls held at once; past them Wait answers at once
RETENTION = timedelta(days=7)  # ended operations are forgotten after this
PAGE_SIZE, MAX_PAGE_SIZE = 50, 500
# A listing shows each operation's name, state, metadata and error, never its response (a
# finished StartPlanCell's is megabytes: GetOperation and WaitOperation return it), and a page
# stops short of this size, well inside a client's default 4 MiB receive limit.
MAX_PAGE_BYTES = 1 << 20
REQUEST_ID = re.compile(r"^[A-Za-z0-9_-]{1,100}$")
FILTERS = {"": None, "done=true": True, "done=false": False}
STATES = {
    "queued": pb.OPERATION_STATE_QUEUED,
    "running": pb.OPERATION_STATE_RUNNING,
    "succeeded": pb.OPERATION_STATE_SUCCEEDED,
    "failed": pb.OPERATION_STATE_FAILED,
    "cancelled": pb.OPERATION_STATE_CANCELLED,
}


def checked_silent_limit(limit: timedelta) -> timedelta:
    """``limit``; ValueError where it is below MIN_SILENT_LIMIT."""
    if limit < MIN_SILENT_LIMIT:
        raise ValueError(
            f"silent limit {limit.total_seconds():g} s: at least "
            f"{MIN_SILENT_LIMIT.total_seconds():g} s (records are renewed every "
            f"{RENEW_SECONDS:g} s)"
        )
    return limit


class OperationError(Exception):
    """A call about operations that fails with ``code``."""

    def __init__(self, code: grpc.StatusCode, message: str, field: str = ""):
        super().__init__(message)
        self.code, self.field = code, field


@dataclass(frozen=True)
class Kind:
    """How one RPC runs as an operation: its worker job, and its messages."""

    job: str
    start: type[message.Message]  # the request of the RPC that starts it
    unwrap: Callable[[message.Message], tuple[bytes, str]]  # the job's request, the request id
    progress: Callable[[bytes], pb.Progress]  # a job's progress message as Progress
    result: Callable[[bytes], bytes]  # the job's result as the operation's response
    response: str  # the response's full type name


def _plan_progress(data: bytes) -> pb.Progress:
    return pb.PlanCellResponse.FromString(data).progress


def _plan_result(data: bytes) -> bytes:
    return pb.PlanCellResponse.FromString(data).plan.SerializeToString()


KINDS = {
    "Train": Kind(
        job="Train",
        start=pb.TrainRequest,
        unwrap=lambda r: (r.SerializeToString(), r.request_id),
        progress=pb.Progress.FromString,
        result=lambda data: data,
        response=pb.TrainResponse.DESCRIPTOR.full_name,
    ),
    "PlanCell": Kind(
        job="PlanCell",
        start=pb.StartPlanCellRequest,
        unwrap=lambda r: (r.request.SerializeToString(), r.request_id),
        progress=_plan_progress,
        result=_plan_result,
        response=pb.CellPlan.DESCRIPTOR.full_name,
    ),
}


@dataclass
class _Local:
    """An operation this server runs: how to stop it, and when it ended."""

    cancel: threading.Event = field(default_factory=threading.Event)
    ended: threading.Event = field(default_factory=threading.Event)
    reason: str = "cancelled"  # or "stopping": the server is shutting down


class OperationManager:
    """Starts operations on the pool and answers for every operation in the store."""

    def __init__(
        self,
        pool: WorkerPool,
        runner: str | None = None,
        silent_limit: timedelta = SILENT_LIMIT,
    ):
        self.pool = pool
        self.silent_limit = checked_silent_limit(silent_limit)
        self.runner = runner or f"{socket.gethostname()}:{os.getpid()}"
        self._store: Store | None = None
        self._lock = threading.Lock()
        self._local: dict[str, _Local] = {}
        self._threads: list[threading.Thread] = []
        self._renewing = False
        self._stopping = threading.Event()
        self._waiters = threading.BoundedSemaphore(MAX_WAITERS)

    # -- starting and running

    def start(self, method: str, request: bytes, attempt: int = 0) -> operations_pb2.Operation:
        """A new operation (or the one already started for the request's id); PoolFull when
        the server has no place for it."""
        kind = KINDS[method]
        job_request, request_id = kind.unwrap(kind.start.FromString(request))
        if request_id and not REQUEST_ID.match(request_id):
            raise OperationError(
                grpc.StatusCode.INVALID_ARGUMENT,
                "letters, digits, '-' and '_', at most 100 (a UUID)",
                "request_id",
            )
        if self._stopping.is_set():
            raise OperationError(grpc.StatusCode.UNAVAILABLE, "the server is stopping")
        digest = hashlib.sha256(request).hexdigest()
        if request_id:
            earlier = self._db(records.find, request_id)
            if earlier is not None:
                return self._same_request(earlier, method, digest)
        self.pool.reserve(kind.job, attempt)
        name = PREFIX + uuid.uuid4().hex
        try:
            record, new = self._db(
                records.create, name, method, self.runner, request_id or None, digest
            )
        except BaseException:
            self.pool.unreserve(kind.job)
            raise
        if not new:  # the same request id, started a moment ago through another replica
            self.pool.unreserve(kind.job)
            return self._same_request(record, method, digest)
        local = _Local()
        thread = threading.Thread(
            target=self._execute, args=(name, kind, job_request, local), name=name, daemon=True
        )
        with self._lock:
            self._local[name] = local
            self._threads = [t for t in self._threads if t.is_alive()] + [thread]
            if not self._renewing:
                self._renewing = True
                threading.Thread(target=self._renew, name="operations-renew", daemon=True).start()
        thread.start()
        log.info("operation started", extra={"fields": {"name": name, "method": method}})
        self._tidy()
        return self._operation(record)

    def _same_request(
        self, record: records.OperationRecord, method: str, digest: str
    ) -> operations_pb2.Operation:
        if record.method != method or record.request_hash != digest:
            raise OperationError(
                grpc.StatusCode.INVALID_ARGUMENT,
                f"already used for another request ({record.name})",
                "request_id",
            )
        return self._operation(record)

    def _execute(self, name: str, kind: Kind, request: bytes, local: _Local) -> None:
        """Run the job on a worker; record its progress and its end."""
        deadline = time.monotonic() + MAX_SECONDS
        state, response, error = "failed", None, None
        try:
            events = self.pool.events(
                kind.job,
                request,
                deadline,
                lambda: not local.cancel.is_set(),
                reserved=True,
                started=lambda: self._safely(records.progress, name, "running", None),
            )
            for what, data in events:
                if what == "progress":
                    event = kind.progress(data).SerializeToString()
                    self._safely(records.progress, name, "running", event)
                else:
                    state, response = "succeeded", kind.result(data)
        except Abandoned as e:
            if e.reason == "deadline":
                error = errors.status(
                    grpc.StatusCode.DEADLINE_EXCEEDED,
                    f"stopped after the operation limit of {MAX_SECONDS:.0f} s",
                )
            elif local.reason == "stopping":
                error = errors.status(
                    grpc.StatusCode.ABORTED, "the server stopped before it ended; start it again"
                )
            else:
                state = "cancelled"
                error = errors.status(grpc.StatusCode.CANCELLED, "cancelled by a client")
        except JobFailed as e:
            code = errors.STATUS[e.code]
            error = (
                errors.bad_request(code, str(e), e.violations)
                if e.violations
                else errors.status(code, str(e))
            )
        except Exception:  # a bug: the operation fails, the server goes on
            log.exception("operation failed", extra={"fields": {"name": name}})
            error = errors.status(grpc.StatusCode.INTERNAL, "internal error (see the server log)")
        encoded = None if error is None else error.SerializeToString()
        self._safely(records.finish, name, state, response, encoded)
        with self._lock:
            self._local.pop(name, None)
        local.ended.set()
        log.info("operation ended", extra={"fields": {"name": name, "state": state}})

    def _renew(self) -> None:
        """While this server runs operations: renew their records, pass on cancel requests."""
        while True:
            with self._lock:
                if not self._local:
                    self._renewing = False
                    return
                names = list(self._local)
            cancelled = self._safely(records.renew, names) or set()
            with self._lock:
                for n in cancelled:
                    if n in self._local:
                        self._local[n].cancel.set()
            time.sleep(RENEW_SECONDS)

    def stop(self, grace: float) -> None:
        """Let running operations end within ``grace`` seconds, then stop the rest (ABORTED:
        the client starts them again, on another replica)."""
        self._stopping.set()
        end = time.monotonic() + grace
        with self._lock:
            threads = list(self._threads)
        for t in threads:
            t.join(max(end - time.monotonic(), 0.0))
        with self._lock:
            for local in self._local.values():
                local.reason = "stopping"
                local.cancel.set()
        for t in threads:
            t.join(10.0)

    # -- answering (any replica, from the store)

    def get(self, name: str) -> operations_pb2.Operation:
        return self._operation(self._record(name))

    def wait(self, name: str, timeout: float | None, is_active: Callable[[], bool]):
        """The operation once it is done, or as it is when ``timeout`` (at most
        MAX_WAIT_SECONDS) passes or the caller leaves."""
        record = self._record(name)
        if record.done or not self._waiters.acquire(blocking=False):
            return self._operation(record)
        try:
            wanted = MAX_WAIT_SECONDS if timeout is None else timeout  # 0: answer now
            end = time.monotonic() + min(wanted, MAX_WAIT_SECONDS)
            while not record.done and time.monotonic() < end and is_active():
                local = self._local.get(name)
                pause = min(WAIT_POLL, max(end - time.monotonic(), 0.0))
                if local is not None:
                    local.ended.wait(pause)
                else:
                    time.sleep(pause)
                record = self._record(name)
            return self._operation(record)
        finally:
            self._waiters.release()

    def cancel(self, name: str) -> None:
        self._check_name(name)
        record = self._db(records.request_cancel, name)
        if record is None:
            raise OperationError(grpc.StatusCode.NOT_FOUND, f"no operation {name!r}", "name")
        local = self._local.get(name)
        if local is not None:
            local.cancel.set()
        log.info("operation cancel requested", extra={"fields": {"name": name}})

    def delete(self, name: str) -> None:
        record = self._record(name)
        if not record.done or not self._db(records.remove, name):
            raise OperationError(
                grpc.StatusCode.FAILED_PRECONDITION,
                f"{name} has not ended: cancel it first, or wait",
                "name",
            )

    def list(self, request: operations_pb2.ListOperationsRequest):
        if request.name not in ("", "operations"):
            raise OperationError(
                grpc.StatusCode.NOT_FOUND, "the only collection is 'operations'", "name"
            )
        key = re.sub(r"\s+", "", request.filter).lower()
        if key not in FILTERS:
            raise OperationError(
                grpc.StatusCode.INVALID_ARGUMENT,
                "supported: done=true, done=false, or none",
                "filter",
            )
        token = request.page_token
        if token and not (token.isascii() and token.isdigit() and len(token) <= 9):
            raise OperationError(
                grpc.StatusCode.INVALID_ARGUMENT, "not a token this server gave", "page_token"
            )
        size = min(request.page_size or PAGE_SIZE, MAX_PAGE_SIZE)
        if request.page_size < 0:
            raise OperationError(grpc.StatusCode.INVALID_ARGUMENT, "negative", "page_size")
        self._expire()
        start = int(token or 0)
        found, after = self._db(records.page, start, size, FILTERS[key])
        listed = operations_pb2.ListOperationsResponse()
        for k, record in enumerate(found):
            op = self._operation(record)
            if k and listed.ByteSize() + op.ByteSize() > MAX_PAGE_BYTES:
                after = start + k  # the rest on the next page
                break
            listed.operations.append(op)
        listed.next_page_token = "" if after is None else str(after)
        return listed

    # -- helpers

    def _record(self, name: str) -> records.OperationRecord:
        self._check_name(name)
        self._expire()
        found = self._db(records.get, name)
        if found is None:
            raise OperationError(grpc.StatusCode.NOT_FOUND, f"no operation {name!r}", "name")
        return found

    @staticmethod
    def _check_name(name: str) -> None:
        if not name:
            raise OperationError(grpc.StatusCode.INVALID_ARGUMENT, "required", "name")

    def _expire(self) -> None:
        aborted = errors.status(
            grpc.StatusCode.ABORTED,
            "the server running it stopped (no sign of life for "
            f"{self.silent_limit.total_seconds():g} s); start it again",
        )
        for name in self._db(records.expire, self.silent_limit, aborted.SerializeToString()):
            log.warning("operation expired", extra={"fields": {"name": name}})

    def _tidy(self) -> None:
        self._safely(records.purge, records.now() - RETENTION)

    def _operation(self, record: records.OperationRecord) -> operations_pb2.Operation:
        meta = pb.OperationMetadata(
            method=record.method,
            state=STATES[record.state],
            cancel_requested=record.cancel_requested,
        )
        meta.create_time.FromDatetime(record.created_at)
        meta.update_time.FromDatetime(record.updated_at)
        if record.ended_at is not None:
            meta.end_time.FromDatetime(record.ended_at)
        if record.progress:
            meta.progress.ParseFromString(record.progress)
        op = operations_pb2.Operation(name=record.name, done=record.done)
        op.metadata.Pack(meta)
        if record.state == "succeeded" and record.response is not None:
            url = f"type.googleapis.com/{KINDS[record.method].response}"
            op.response.CopyFrom(any_pb2.Any(type_url=url, value=record.response))
        elif record.error:
            op.error.CopyFrom(status_pb2.Status.FromString(record.error))
        return op

    def _open(self) -> Store:
        with self._lock:
            if self._store is None:
                try:
                    self._store = open_store()
                except (StoreError, SQLAlchemyError) as e:  # the URL stays in the log
                    log.error("store: %s", e)
                    raise OperationError(
                        grpc.StatusCode.UNAVAILABLE, "the store cannot be opened"
                    ) from e
            return self._store

    def _db(self, call, *args):
        """A store call; the store failing is UNAVAILABLE (its detail in the log)."""
        store = self._open()
        try:
            return call(store, *args)
        except SQLAlchemyError as e:
            log.error("store: %s", e)
            raise OperationError(grpc.StatusCode.UNAVAILABLE, "the store is unavailable") from e

    def _safely(self, call, *args):
        """A store call from a background thread: a failure is logged, not raised (the
        operation's record then ages until it is expired)."""
        try:
            return self._db(call, *args)
        except OperationError:
            return None

    def close(self) -> None:
        if self._store is not None:
            self._store.close()
