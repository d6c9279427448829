"""Requests that do not decode end INVALID_ARGUMENT, for every service the server hosts.

The Planner and Operations servicers take raw bytes and parse them themselves. Health and
reflection are grpcio's own servicers, whose handlers decode the request before any code of
ours runs; on bytes that are not their message gRPC answers INTERNAL ("Exception
deserializing request!"), which says the server is at fault for what a client sent. This
interceptor decodes for them instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import grpc
from grpc_status import rpc_status

from service.grpc.errors import bad_request


class RefuseUndecodable(grpc.ServerInterceptor):
    """Wraps each handler that decodes its own requests so that a request that fails to
    decode ends the call INVALID_ARGUMENT (``google.rpc.BadRequest`` naming ``request``)."""

    def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], grpc.RpcMethodHandler | None],
        handler_call_details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler | None:
        handler = continuation(handler_call_details)
        if handler is None or handler.request_deserializer is None:
            return handler
        method = handler_call_details.method
        decode = _decoder(handler.request_deserializer, method)
        if handler.unary_unary:
            behavior = handler.unary_unary
            return grpc.unary_unary_rpc_method_handler(
                lambda data, context: behavior(decode(data, context), context),
                response_serializer=handler.response_serializer,
            )
        if handler.unary_stream:
            behavior = handler.unary_stream
            return grpc.unary_stream_rpc_method_handler(
                lambda data, context: behavior(decode(data, context), context),
                response_serializer=handler.response_serializer,
            )
        if handler.stream_unary:
            behavior = handler.stream_unary
            return grpc.stream_unary_rpc_method_handler(
                lambda stream, context: behavior(_decoded(stream, decode, context), context),
                response_serializer=handler.response_serializer,
            )
        behavior = handler.stream_stream
        return grpc.stream_stream_rpc_method_handler(
            lambda stream, context: behavior(_decoded(stream, decode, context), context),
            response_serializer=handler.response_serializer,
        )


Decode = Callable[[bytes, grpc.ServicerContext], Any]


def _decoder(deserialize: Callable[[bytes], Any], method: str) -> Decode:
    """``deserialize``, ending the call INVALID_ARGUMENT where it fails."""

    def decode(data: bytes, context: grpc.ServicerContext) -> Any:
        try:
            return deserialize(data)
        except Exception:  # protobuf's DecodeError, or whatever a custom deserializer raises
            reason = f"not a valid request message of {method}"
            status = bad_request(
                grpc.StatusCode.INVALID_ARGUMENT, f"request: {reason}", [("request", reason)]
            )
            context.abort_with_status(rpc_status.to_status(status))

    return decode


def _decoded(stream: Iterator[bytes], decode: Decode, context: grpc.ServicerContext) -> Iterator:
    for data in stream:
        yield decode(data, context)
