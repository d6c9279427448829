"""``cellseq serve``: the gRPC planning service (docs/api.md)."""

from __future__ import annotations

from typing import Annotated

import typer


def serve(
    port: Annotated[int, typer.Option(help="TCP port to listen on (0: any free port).")] = 50051,
    workers: Annotated[int, typer.Option(help="Planning worker processes.", min=1)] = 2,
    queue: Annotated[
        int, typer.Option(help="Requests that may wait for a worker; more get RESOURCE_EXHAUSTED.")
    ] = 8,
    host: Annotated[
        str, typer.Option(help="Address to bind: 127.0.0.1 (default) or 0.0.0.0 in a container.")
    ] = "127.0.0.1",
    grace: Annotated[
        float, typer.Option(help="Seconds in-flight requests get to finish on SIGTERM.")
    ] = 30.0,
) -> None:
    """Serve the Planner API over gRPC, with health checking and reflection, until SIGTERM.

    Example: cellseq serve --port 50051 --workers 2
    """
    from service.grpc import logs
    from service.grpc.server import PlannerServer

    logs.configure()
    server = PlannerServer(host, port, workers, queue)
    server.start()
    server.serve_forever(grace)


def register(app: typer.Typer) -> None:
    """Add ``serve`` to ``app``."""
    app.command("serve")(serve)
