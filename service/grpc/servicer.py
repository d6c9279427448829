"""The Planner servicer: admission, deadlines and cancellation here; the work in the pool."""

from __future__ import annotations

import datetime as dt
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass

import grpc
from google.longrunning import operations_pb2
from google.protobuf import any_pb2, empty_pb2
from google.protobuf.message import DecodeError
from google.rpc import error_details_pb2, status_pb2
from grpc_status import rpc_status

from service.grpc.errors import MAX_MESSAGE_CHARS, STATUS, bad_request, shortened
from service.grpc.gen import planner_pb2 as pb
from service.grpc.operations import OperationError, OperationManager
from service.grpc.pool import Abandoned, JobFailed, PoolFull, WorkerPool, gone_reason

log = logging.getLogger("cellseq.grpc")
SERVICE = pb.DESCRIPTOR.services_by_name["PlannerService"].full_name
OPERATIONS = operations_pb2.DESCRIPTOR.services_by_name["Operations"].full_name

# The service's methods: the request type each must parse as, and how it answers: "unary",
# "stream", or "operation" (a google.longrunning.Operation at once, the work in background).
METHODS = {
    "IngestDemos": (pb.IngestDemosRequest, "unary"),
    "Train": (pb.TrainRequest, "operation"),
    "ListModels": (pb.ListModelsRequest, "unary"),
    "PlanSequence": (pb.PlanSequenceRequest, "unary"),
    "ProposeOrders": (pb.ProposeOrdersRequest, "unary"),
    "AskPreference": (pb.AskPreferenceRequest, "unary"),
    "SubmitPreference": (pb.SubmitPreferenceRequest, "unary"),
    "PlanMotion": (pb.PlanMotionRequest, "unary"),
    "PlanCell": (pb.PlanCellRequest, "stream"),
    "StartPlanCell": (pb.StartPlanCellRequest, "operation"),
    "Validate": (pb.ValidateRequest, "unary"),
}
OPERATION_KINDS = {"Train": "Train", "StartPlanCell": "PlanCell"}  # RPC: operations.KINDS key
INTERNAL_MESSAGE = "internal error; the server's log has its traceback"


class Planner:
    """PlannerService on raw bytes: requests go to the workers as they came and responses
    come back serialized by the workers, so nothing is parsed twice; a request that is no
    valid message is INVALID_ARGUMENT here, not gRPC's INTERNAL "Exception deserializing"."""

    def __init__(self, pool: WorkerPool, operations: OperationManager):
        self.pool, self.operations = pool, operations

    def add_to(self, server: grpc.Server) -> None:
        handlers = {}
        for name, (_, answers) in METHODS.items():
            if answers == "stream":
                handlers[name] = grpc.unary_stream_rpc_method_handler(self._streaming(name))
            elif answers == "operation":
                handlers[name] = grpc.unary_unary_rpc_method_handler(self._operation(name))
            else:
                handlers[name] = grpc.unary_unary_rpc_method_handler(self._unary(name))
        server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(SERVICE, handlers),))
        server.add_registered_method_handlers(SERVICE, handlers)

    def _unary(self, job: str):
        def call(request: bytes, context: grpc.ServicerContext) -> bytes:
            *_, response = self._run(job, request, context)
            return response

        return call

    def _streaming(self, job: str):
        def call(request: bytes, context: grpc.ServicerContext) -> Iterator[bytes]:
            yield from self._run(job, request, context)

        return call

    def _operation(self, method: str):
        def call(request: bytes, context: grpc.ServicerContext) -> bytes:
            began, outcome, detail = time.monotonic(), grpc.StatusCode.OK, ""
            try:
                _parsed(METHODS[method][0], request, context)
                kind = OPERATION_KINDS[method]
                return self.operations.start(kind, request, _attempt(context)).SerializeToString()
            except PoolFull as e:
                outcome, detail = grpc.StatusCode.RESOURCE_EXHAUSTED, str(e)
                context.abort_with_status(_retry_later(detail, e.retry_after))
            except OperationError as e:
                outcome, detail = e.code, str(e)
                _abort(context, e)
            finally:
                _log(method, outcome, began, context, detail)

        return call

    def _run(self, job: str, request, context: grpc.ServicerContext) -> Iterator[bytes]:
        """The job's messages; every failure ends the call with its status code."""
        began = time.monotonic()
        remaining = context.time_remaining()
        deadline = None if remaining is None else began + remaining
        outcome, detail = grpc.StatusCode.OK, ""
        try:
            _parsed(METHODS[job][0], request, context)
            yield from self.pool.run(job, request, deadline, context.is_active, _attempt(context))
            if deadline is not None and time.monotonic() > deadline:
                # done, but after the client stopped waiting: log what the client saw
                outcome, detail = grpc.StatusCode.DEADLINE_EXCEEDED, "deadline exceeded"
        except PoolFull as e:
            outcome, detail = grpc.StatusCode.RESOURCE_EXHAUSTED, str(e)
            context.abort_with_status(_retry_later(detail, e.retry_after))
        except Abandoned as e:
            outcome, detail = _gone(e.reason)
            context.abort(outcome, detail)
        except GeneratorExit:  # gRPC dropped the stream while a message waited: caller gone
            outcome, detail = _gone(gone_reason(deadline))
            raise
        except JobFailed as e:
            outcome, detail = STATUS[e.code], str(e)
            if e.violations:
                status = bad_request(outcome, str(e), e.violations)
                context.abort_with_status(rpc_status.to_status(status))
            if outcome == grpc.StatusCode.INTERNAL:  # a bug's message may name server paths
                context.abort(outcome, INTERNAL_MESSAGE)
            context.abort(outcome, shortened(detail, MAX_MESSAGE_CHARS))
        finally:
            _log(job, outcome, began, context, detail)


class Operations:
    """google.longrunning.Operations for every operation in the store (any replica's)."""

    CALLS = {
        "GetOperation": operations_pb2.GetOperationRequest,
        "WaitOperation": operations_pb2.WaitOperationRequest,
        "CancelOperation": operations_pb2.CancelOperationRequest,
        "DeleteOperation": operations_pb2.DeleteOperationRequest,
        "ListOperations": operations_pb2.ListOperationsRequest,
    }

    def __init__(self, manager: OperationManager):
        self.manager = manager

    def add_to(self, server: grpc.Server) -> None:
        handlers = {
            name: grpc.unary_unary_rpc_method_handler(self._handler(name)) for name in self.CALLS
        }
        server.add_generic_rpc_handlers(
            (grpc.method_handlers_generic_handler(OPERATIONS, handlers),)
        )
        server.add_registered_method_handlers(OPERATIONS, handlers)

    def _handler(self, name: str):
        kind = self.CALLS[name]

        def call(request: bytes, context: grpc.ServicerContext) -> bytes:
            began, outcome, detail = time.monotonic(), grpc.StatusCode.OK, ""
            try:
                parsed = _parsed(kind, request, context)
                return self._answer(name, parsed, context).SerializeToString()
            except OperationError as e:
                outcome, detail = e.code, str(e)
                _abort(context, e)
            finally:
                _log(name, outcome, began, context, detail)

        return call

    def _answer(self, name: str, request, context: grpc.ServicerContext):
        m = self.manager
        if name == "GetOperation":
            return m.get(request.name)
        if name == "WaitOperation":
            timeout = request.timeout.ToTimedelta().total_seconds() or None
            remaining = context.time_remaining()
            if remaining is not None:  # answer before the caller's deadline, not after it
                timeout = min(timeout or remaining, max(remaining - 0.5, 0.0))
            return m.wait(request.name, timeout, context.is_active)
        if name == "CancelOperation":
            m.cancel(request.name)
            return empty_pb2.Empty()
        if name == "DeleteOperation":
            m.delete(request.name)
            return empty_pb2.Empty()
        return m.list(request)


def _gone(reason: str) -> tuple[grpc.StatusCode, str]:
    """The status a caller that went away saw, and its log detail, by the pool's reason."""
    if reason == "deadline":
        return grpc.StatusCode.DEADLINE_EXCEEDED, "deadline exceeded"
    return grpc.StatusCode.CANCELLED, "cancelled by the client"


def _abort(context: grpc.ServicerContext, error: OperationError) -> None:
    """The error's status; a request field at fault is named, in a BadRequest where the
    request was malformed."""
    message = f"{error.field}: {error}" if error.field else str(error)
    if error.field and error.code == grpc.StatusCode.INVALID_ARGUMENT:
        status = bad_request(error.code, message, [(error.field, str(error))])
        context.abort_with_status(rpc_status.to_status(status))
    context.abort(error.code, shortened(message, MAX_MESSAGE_CHARS))


def _log(
    method: str, outcome: grpc.StatusCode, began: float, context: grpc.ServicerContext, detail: str
) -> None:
    log.info(
        "rpc",
        extra={
            "fields": {
                "method": method,
                "code": outcome.name,
                "seconds": round(time.monotonic() - began, 4),
                "peer": context.peer(),
                **({"detail": detail} if detail else {}),
            }
        },
    )


def _attempt(context: grpc.ServicerContext) -> int:
    """How many attempts of this call came before (gRPC's retries send the count)."""
    sent = dict(context.invocation_metadata()).get("grpc-previous-rpc-attempts", "0")
    return int(sent) if sent.isascii() and sent.isdigit() and len(sent) <= 9 else 0


def _parsed(kind, request: bytes, context: grpc.ServicerContext):
    """The request as a ``kind`` message, or the call ends INVALID_ARGUMENT."""
    try:
        return kind.FromString(request)
    except DecodeError:
        name = kind.DESCRIPTOR.full_name
        status = bad_request(
            grpc.StatusCode.INVALID_ARGUMENT,
            f"request: not a valid {name} message",
            [("request", f"not a valid {name} message")],
        )
        context.abort_with_status(rpc_status.to_status(status))


@dataclass(frozen=True)
class _Status(grpc.Status):
    code: grpc.StatusCode
    details: str
    trailing_metadata: tuple[tuple[str, str | bytes], ...]


def _retry_later(message: str, seconds: float) -> grpc.Status:
    """RESOURCE_EXHAUSTED telling the client when to retry twice over: google.rpc.RetryInfo
    for clients that read details, and grpc-retry-pushback-ms, which gRPC's own retry
    policy (the service config in docs/api.md) obeys."""
    info = error_details_pb2.RetryInfo()
    info.retry_delay.FromTimedelta(dt.timedelta(seconds=seconds))
    packed = any_pb2.Any()
    packed.Pack(info)
    status = status_pb2.Status(
        code=grpc.StatusCode.RESOURCE_EXHAUSTED.value[0], message=message, details=[packed]
    )
    encoded = rpc_status.to_status(status)
    pushback = ("grpc-retry-pushback-ms", str(round(seconds * 1000)))
    return _Status(encoded.code, encoded.details, (*encoded.trailing_metadata, pushback))
