"""The statuses a call (or a long-running operation) ends with, sized to fit the trailers."""

from __future__ import annotations

import grpc
from google.protobuf import any_pb2
from google.rpc import error_details_pb2, status_pb2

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


def bad_request(
    code: grpc.StatusCode, message: str, violations: list[tuple[str, str]]
) -> status_pb2.Status:
    """The status with its google.rpc.BadRequest: every violation that fits the trailer
    budget, and if some do not, a last one saying how many more there are."""
    details = error_details_pb2.BadRequest()
    for k, (f, d) in enumerate(violations):
        violation = error_details_pb2.BadRequest.FieldViolation(
            field=shortened(f, MAX_DESCRIPTION_CHARS),
            description=shortened(d, MAX_DESCRIPTION_CHARS),
        )
        if details.ByteSize() + violation.ByteSize() > MAX_DETAILS_BYTES - 100:
            rest = len(violations) - k
            details.field_violations.add(field="", description=f"{rest} more problems not listed")
            break
        details.field_violations.append(violation)
    packed = any_pb2.Any()
    packed.Pack(details)
    return status_pb2.Status(
        code=code.value[0], message=shortened(message, MAX_MESSAGE_CHARS), details=[packed]
    )


def status(code: grpc.StatusCode, message: str) -> status_pb2.Status:
    return status_pb2.Status(code=code.value[0], message=shortened(message, MAX_MESSAGE_CHARS))


def shortened(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 14] + " … (truncated)"
