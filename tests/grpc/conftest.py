"""The server the gRPC tests that need nothing but the shipped cells share (one a test
session: tests/conftest.py's SHARED runs their files on one xdist worker)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from grpctest import running

from service.grpc.client import PlannerClient
from service.grpc.server import PlannerServer


@pytest.fixture(scope="session")
def shipped_server() -> Iterator[tuple[PlannerServer, PlannerClient]]:
    """A server on the shipped cells and parts (one worker, a queue of four), no models
    folder, and its client; for tests whose calls leave nothing behind that another sees."""
    with running(workers=1, queue_size=4) as served:
        yield served
