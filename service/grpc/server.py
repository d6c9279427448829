"""The gRPC server: pool first, then Planner, health and reflection; graceful shutdown."""

from __future__ import annotations

import logging
import signal
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from service.grpc.operations import MAX_WAITERS, SILENT_LIMIT, OperationManager
from service.grpc.pool import WorkerPool
from service.grpc.servicer import OPERATIONS, SERVICE, Operations, Planner
from service.grpc.undecodable import RefuseUndecodable

log = logging.getLogger("cellseq.grpc")
MAX_RECEIVE_BYTES = 8 << 20  # transport limit; inline documents have their own (1 MiB)
MAX_SEND_BYTES = 256 << 20  # a long cell plan at 4 ms samples runs to tens of MB
SPARE_THREADS = 8  # beyond the admitted jobs: health checks, reflection, rejections


class PlannerServer:
    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 50051,
        workers: int = 2,
        queue_size: int = 8,
        silent_limit: timedelta = SILENT_LIMIT,
    ):
        self.host, self.port = host, port
        self.pool = WorkerPool(workers, queue_size)
        self.operations = OperationManager(self.pool, silent_limit=silent_limit)
        self.health = health.HealthServicer()
        self._server: grpc.Server | None = None
        self._stopped = threading.Event()

    def start(self) -> int:
        """Start the workers, then serve; the bound port (a free one when port is 0)."""
        self.pool.start()
        # admitted jobs and retries, waiting WaitOperation calls, and health checks, ...
        threads = self.pool.workers + 2 * self.pool.queue_size + MAX_WAITERS + SPARE_THREADS
        server = grpc.server(
            ThreadPoolExecutor(max_workers=threads, thread_name_prefix="rpc"),
            interceptors=[RefuseUndecodable()],
            options=[
                ("grpc.max_receive_message_length", MAX_RECEIVE_BYTES),
                ("grpc.max_send_message_length", MAX_SEND_BYTES),
            ],
        )
        Planner(self.pool, self.operations).add_to(server)
        Operations(self.operations).add_to(server)
        health_pb2_grpc.add_HealthServicer_to_server(self.health, server)
        reflection.enable_server_reflection(
            (SERVICE, OPERATIONS, health.SERVICE_NAME, reflection.SERVICE_NAME), server
        )
        self.port = server.add_insecure_port(f"{self.host}:{self.port}")
        if self.port == 0:
            raise RuntimeError(f"cannot bind {self.host}")
        server.start()
        self._server = server
        for name in ("", SERVICE):
            self.health.set(name, health_pb2.HealthCheckResponse.SERVING)
        fields = {"address": f"{self.host}:{self.port}", "pids": self.pool.stats().pids}
        fields["silent_limit_seconds"] = self.operations.silent_limit.total_seconds()
        log.info("serving", extra={"fields": {**fields, "store": _store_shown()}})
        return self.port

    def stop(self, grace: float = 30.0) -> None:
        """Health to NOT_SERVING, refuse new calls, let in-flight ones and running operations
        finish (those still running after ``grace`` end ABORTED), stop the workers."""
        if self._server is None or self._stopped.is_set():
            return
        self._stopped.set()
        self.health.enter_graceful_shutdown()
        log.info("draining", extra={"fields": {"grace_seconds": grace}})
        drained = self._server.stop(grace)
        self.operations.stop(grace)
        drained.wait()
        self.pool.close()
        self.operations.close()
        log.info("stopped")

    def serve_forever(self, grace: float = 30.0) -> None:
        """Block until SIGTERM or SIGINT, then stop gracefully."""
        done = threading.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: done.set())
        done.wait()
        self.stop(grace)


def _store_shown() -> str:
    """The store the server uses ($CELLSEQ_DB, else the default file), its password hidden."""
    from service.store.db import StoreError, resolve_url

    try:
        return resolve_url().render_as_string(hide_password=True)
    except StoreError as e:
        return f"unusable: {e}"
