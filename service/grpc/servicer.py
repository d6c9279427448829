"""The Planner servicer: admission, deadlines and cancellation here; the work in the pool."""

from __future__ import annotations

import datetime as dt
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass

import grpc
from google.protobuf import any_pb2
from google.protobuf.message import DecodeError
from google.rpc import error_details_pb2, status_pb2
from grpc_status import rpc_status

from service.grpc.gen import planner_pb2 as pb
from service.grpc.pool import Abandoned, JobFailed, PoolFull, WorkerPool

log = logging.getLogger("cellseq.grpc")
SERVICE = pb.DESCRIPTOR.services_by_name["PlannerService"].full_name

STATUS = {
    "invalid_argument": grpc.StatusCode.INVALID_ARGUMENT,
    "not_found": grpc.StatusCode.NOT_FOUND,
    "failed_precondition": grpc.StatusCode.FAILED_PRECONDITION,
    "unavailable": grpc.StatusCode.UNAVAILABLE,
    "internal": grpc.StatusCode.INTERNAL,
}
# Status message and details travel in the trailers, which clients cap (gRPC's default
# metadata limit is 8 KiB): past these sizes a long error would reach the client as
# RESOURCE_EXHAUSTED instead of itself.
MAX_MESSAGE_CHARS = 500
MAX_DETAILS_BYTES = 4096
MAX_DESCRIPTION_CHARS = 300


# The service's methods: the request type each must parse as, and whether it streams.
METHODS = {
    "IngestDemos": (pb.IngestDemosRequest, False),
    "Train": (pb.TrainRequest, False),
    "ListModels": (pb.ListModelsRequest, False),
    "PlanSequence": (pb.PlanSequenceRequest, False),
    "PlanMotion": (pb.PlanMotionRequest, False),
    "PlanCell": (pb.PlanCellRequest, True),
    "Validate": (pb.ValidateRequest, False),
}


class Planner:
    """PlannerService on raw bytes: requests go to the workers as they came and responses
    come back serialized by the workers, so nothing is parsed twice; a request that is no
    valid message is INVALID_ARGUMENT here, not gRPC's INTERNAL "Exception deserializing"."""

    def __init__(self, pool: WorkerPool):
        self.pool = pool

    def add_to(self, server: grpc.Server) -> None:
        handlers = {}
        for name, (_, streams) in METHODS.items():
            if streams:
                handlers[name] = grpc.unary_stream_rpc_method_handler(self._streaming(name))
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

    def _run(self, job: str, request, context: grpc.ServicerContext) -> Iterator[bytes]:
        """The job's messages; every failure ends the call with its status code."""
        began = time.monotonic()
        remaining = context.time_remaining()
        deadline = None if remaining is None else began + remaining
        outcome, detail = grpc.StatusCode.OK, ""
        try:
            _parsed(job, request, context)
            yield from self.pool.run(job, request, deadline, context.is_active, _attempt(context))
        except PoolFull as e:
            outcome, detail = grpc.StatusCode.RESOURCE_EXHAUSTED, str(e)
            context.abort_with_status(_retry_later(detail, e.retry_after))
        except Abandoned as e:
            if e.reason == "deadline":
                outcome, detail = grpc.StatusCode.DEADLINE_EXCEEDED, "deadline exceeded"
            else:
                outcome, detail = grpc.StatusCode.CANCELLED, "cancelled by the client"
            context.abort(outcome, detail)
        except JobFailed as e:
            outcome, detail = STATUS[e.code], str(e)
            if e.violations:
                status = _bad_request(outcome, str(e), e.violations)
                context.abort_with_status(rpc_status.to_status(status))
            context.abort(outcome, _shortened(detail, MAX_MESSAGE_CHARS))
        finally:
            log.info(
                "rpc",
                extra={
                    "fields": {
                        "method": job,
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
    return int(sent) if sent.isdigit() else 0


def _parsed(job: str, request: bytes, context: grpc.ServicerContext) -> None:
    kind = METHODS[job][0]
    try:
        kind.FromString(request)
    except DecodeError:
        name = kind.DESCRIPTOR.full_name
        status = _bad_request(
            grpc.StatusCode.INVALID_ARGUMENT,
            f"request: not a valid {name} message",
            [("request", f"not a valid {name} message")],
        )
        context.abort_with_status(rpc_status.to_status(status))


def _bad_request(
    code: grpc.StatusCode, message: str, violations: list[tuple[str, str]]
) -> status_pb2.Status:
    """The status with its google.rpc.BadRequest: every violation that fits the trailer
    budget, and if some do not, a last one saying how many more there are."""
    details = error_details_pb2.BadRequest()
    for k, (f, d) in enumerate(violations):
        violation = error_details_pb2.BadRequest.FieldViolation(
            field=_shortened(f, MAX_DESCRIPTION_CHARS),
            description=_shortened(d, MAX_DESCRIPTION_CHARS),
        )
        if details.ByteSize() + violation.ByteSize() > MAX_DETAILS_BYTES - 100:
            rest = len(violations) - k
            details.field_violations.add(field="", description=f"{rest} more problems not listed")
            break
        details.field_violations.append(violation)
    packed = any_pb2.Any()
    packed.Pack(details)
    return status_pb2.Status(
        code=code.value[0], message=_shortened(message, MAX_MESSAGE_CHARS), details=[packed]
    )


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


def _shortened(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 14] + " … (truncated)"
