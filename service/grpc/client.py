"""A small client for the Planner service: the generated stub plus error details."""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable, Iterator

import grpc
from google.longrunning import operations_pb2, operations_pb2_grpc
from google.protobuf import duration_pb2
from google.rpc import error_details_pb2
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_status import rpc_status

from service.grpc.gen import planner_pb2 as pb
from service.grpc.gen import planner_pb2_grpc as pb_grpc

MAX_RECEIVE_BYTES = 256 << 20  # as the server's send limit: whole cell plans fit
RETRY_BUFFER_BYTES = 8 << 20  # as the server's receive limit: every request can be retried

# gRPC's own retries (docs/api.md): a request refused because every worker is busy
# (RESOURCE_EXHAUSTED) or a replica that is going away (UNAVAILABLE) is sent again, after
# the delay the server asks for (grpc-retry-pushback-ms) or else exponential backoff with
# jitter. So is CANCELLED: a replica that drains ends the calls it had received but not yet
# started with it (grpc/grpc#41785). This service sends it for a call it ran only to a
# client that has gone (a call still running when a drain's grace ends reaches the client
# as UNAVAILABLE); a cancel of the client's own is never retried.
# Any gRPC client can use the same service config.
SERVICE_CONFIG = {
    "methodConfig": [
        {
            "name": [
                {"service": "cellseq.v1.PlannerService"},
                {"service": "google.longrunning.Operations"},
            ],
            "retryPolicy": {
                "maxAttempts": 5,
                "initialBackoff": "0.5s",
                "maxBackoff": "10s",
                "backoffMultiplier": 2,
                "retryableStatusCodes": ["RESOURCE_EXHAUSTED", "UNAVAILABLE", "CANCELLED"],
            },
        }
    ]
}


class PlannerClient:
    """``with PlannerClient("127.0.0.1:50051") as c: c.plan_cell(pb.PlanCellRequest(...))``."""

    def __init__(self, address: str, retries: bool = True):
        options = [("grpc.max_receive_message_length", MAX_RECEIVE_BYTES)]
        if retries:
            options += [
                ("grpc.enable_retries", 1),
                ("grpc.service_config", json.dumps(SERVICE_CONFIG)),
                ("grpc.per_rpc_retry_buffer_size", RETRY_BUFFER_BYTES),
            ]
        else:
            options += [("grpc.enable_retries", 0)]
        self.channel = grpc.insecure_channel(address, options=options)
        self.stub = pb_grpc.PlannerServiceStub(self.channel)
        self.operations = operations_pb2_grpc.OperationsStub(self.channel)

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *_) -> None:
        self.channel.close()

    def healthy(self, service: str = "", timeout: float = 5.0) -> bool:
        check = health_pb2_grpc.HealthStub(self.channel).Check
        reply = check(health_pb2.HealthCheckRequest(service=service), timeout=timeout)
        return reply.status == health_pb2.HealthCheckResponse.SERVING

    def plan_sequence(self, request: pb.PlanSequenceRequest, timeout: float | None = None):
        return self.stub.PlanSequence(request, timeout=timeout)

    def plan_motion(self, request: pb.PlanMotionRequest, timeout: float | None = None):
        return self.stub.PlanMotion(request, timeout=timeout)

    def validate(self, request: pb.ValidateRequest, timeout: float | None = None):
        return self.stub.Validate(request, timeout=timeout)

    def plan_cell(
        self, request: pb.PlanCellRequest, timeout: float | None = None
    ) -> Iterator[pb.PlanCellResponse]:
        """The streamed progress events, then the plan; cancel() the result to stop it."""
        return self.stub.PlanCell(request, timeout=timeout)

    def final_plan(self, request: pb.PlanCellRequest, timeout: float | None = None) -> pb.CellPlan:
        """PlanCell without the progress: the plan alone."""
        *_, last = self.plan_cell(request, timeout)
        return last.plan

    def train(self, request: pb.TrainRequest, timeout: float = 30.0) -> operations_pb2.Operation:
        """Start training (a long-running operation); a request id is added when there is
        none, so that a retry of a call whose answer was lost does not train twice."""
        if not request.request_id:
            stamped = pb.TrainRequest()
            stamped.CopyFrom(request)
            stamped.request_id = str(uuid.uuid4())
            request = stamped
        return self.stub.Train(request, timeout=timeout)

    def start_plan_cell(
        self, request: pb.PlanCellRequest, timeout: float = 30.0
    ) -> operations_pb2.Operation:
        """PlanCell as a long-running operation."""
        start = pb.StartPlanCellRequest(request=request, request_id=str(uuid.uuid4()))
        return self.stub.StartPlanCell(start, timeout=timeout)

    def operation(self, name: str, timeout: float = 30.0) -> operations_pb2.Operation:
        return self.operations.GetOperation(
            operations_pb2.GetOperationRequest(name=name), timeout=timeout
        )

    def wait(
        self,
        name: str,
        timeout: float | None = None,
        changed: Callable[[operations_pb2.Operation], None] | None = None,
    ) -> operations_pb2.Operation:
        """The operation once done (or as it is after ``timeout`` seconds), asking the
        server again after each of its waits; ``changed`` sees each new state or progress
        (the server is then asked every 2 s, else every 20 s)."""
        end = None if timeout is None else time.monotonic() + timeout
        seen, longest = None, 20.0 if changed is None else 2.0
        while True:
            left = None if end is None else end - time.monotonic()
            step = longest if left is None else min(left, longest)
            if step < 0.05:  # no time left to wait: as it is now
                op = self.operation(name)
            else:
                wait = duration_pb2.Duration()
                wait.FromNanoseconds(int(step * 1e9))
                request = operations_pb2.WaitOperationRequest(name=name, timeout=wait)
                began = time.monotonic()
                op = self.operations.WaitOperation(request, timeout=step + 10.0)
                if not op.done and time.monotonic() - began < step / 2:
                    time.sleep(min(1.0, step / 2))  # a busy server answers at once: not again
            meta = metadata(op)
            now = (meta.state, meta.progress.SerializeToString())
            if changed is not None and now != seen:
                seen = now
                changed(op)
            if op.done or (end is not None and time.monotonic() >= end):
                return op

    def cancel(self, name: str, timeout: float = 30.0) -> None:
        self.operations.CancelOperation(
            operations_pb2.CancelOperationRequest(name=name), timeout=timeout
        )

    def list_operations(
        self, done: bool | None = None, page_size: int = 0, page_token: str = ""
    ) -> operations_pb2.ListOperationsResponse:
        request = operations_pb2.ListOperationsRequest(
            name="operations",
            filter="" if done is None else f"done={str(done).lower()}",
            page_size=page_size,
            page_token=page_token,
        )
        return self.operations.ListOperations(request, timeout=30.0)


def metadata(op: operations_pb2.Operation) -> pb.OperationMetadata:
    """An operation's OperationMetadata (state, progress, times)."""
    out = pb.OperationMetadata()
    op.metadata.Unpack(out)
    return out


def response(op: operations_pb2.Operation, kind):
    """A done operation's response as ``kind`` (pb.TrainResponse, pb.CellPlan)."""
    out = kind()
    if not op.response.Unpack(out):
        raise ValueError(f"{op.name}: the response is a {op.response.type_url}, not {kind}")
    return out


def retry_delay(error: grpc.RpcError) -> float | None:
    """The seconds a RESOURCE_EXHAUSTED asks the client to wait (google.rpc.RetryInfo)."""
    status = rpc_status.from_call(error)
    for detail in status.details if status else ():
        if detail.Is(error_details_pb2.RetryInfo.DESCRIPTOR):
            info = error_details_pb2.RetryInfo()
            detail.Unpack(info)
            return info.retry_delay.ToTimedelta().total_seconds()
    return None


def field_violations(error: grpc.RpcError) -> list[tuple[str, str]]:
    """The (field, description) pairs of an INVALID_ARGUMENT's google.rpc.BadRequest."""
    status = rpc_status.from_call(error)
    if status is None:
        return []
    out = []
    for detail in status.details:
        if detail.Is(error_details_pb2.BadRequest.DESCRIPTOR):
            bad = error_details_pb2.BadRequest()
            detail.Unpack(bad)
            out += [(v.field, v.description) for v in bad.field_violations]
    return out
