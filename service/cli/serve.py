"""``cellseq serve``: the gRPC planning service (docs/api.md)."""

from __future__ import annotations

import os
from datetime import timedelta
from pathlib import Path
from typing import Annotated

import typer

from service.cli.options import DbOption

SILENT_LIMIT_HINT = "'--silent-limit' ($CELLSEQ_SILENT_LIMIT)"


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
    silent_limit: Annotated[
        float | None,
        typer.Option(
            help="Seconds an operation's record may go without renewal (its server was killed) "
            "before any replica ends it ABORTED; the same on every replica sharing the store. "
            "Default 30, at least 6 (a running operation's record is renewed every 2 s).",
            envvar="CELLSEQ_SILENT_LIMIT",
            show_default=False,
        ),
    ] = None,
    data_dir: Annotated[
        Path | None,
        typer.Option(
            help="A folder whose cells/, parts/ and models/ subfolders (those it has) hold the "
            "files requests may name by path (else $CELLSEQ_DATA_DIR). Without any folder, "
            "requests send their documents inline.",
            exists=True,
            file_okay=False,
            resolve_path=True,
        ),
    ] = None,
    cells_dir: Annotated[
        Path | None,
        typer.Option(
            help="Cell files and their robots' URDF and SRDF, instead of DATA_DIR/cells "
            "(else $CELLSEQ_CELLS_DIR).",
            exists=True,
            file_okay=False,
            resolve_path=True,
        ),
    ] = None,
    parts_dir: Annotated[
        Path | None,
        typer.Option(
            help="Part files and meshes, instead of DATA_DIR/parts (else $CELLSEQ_PARTS_DIR).",
            exists=True,
            file_okay=False,
            resolve_path=True,
        ),
    ] = None,
    models_dir: Annotated[
        Path | None,
        typer.Option(
            help="Model files (cellseq train), instead of DATA_DIR/models "
            "(else $CELLSEQ_MODELS_DIR).",
            exists=True,
            file_okay=False,
            resolve_path=True,
        ),
    ] = None,
    db: DbOption = None,
) -> None:
    """Serve the Planner API over gRPC, with health checking and reflection, until SIGTERM.

    The server reads files only inside the folders given here (docs/api.md, "Files on the
    server").

    Example: cellseq serve --port 50051 --workers 2 --data-dir /srv/cellseq
    """
    from service.grpc import logs
    from service.grpc.operations import checked_silent_limit
    from service.grpc.server import PlannerServer

    # For service.grpc.inputs.Roots in the workers, which inherit the environment (its names
    # are not imported from there: that module loads the planning stack, a gigabyte the
    # server process does without).
    folders = {
        "CELLSEQ_DB": db,  # the store: demos, models, operations (the start-up log names it)
        "CELLSEQ_DATA_DIR": data_dir,
        "CELLSEQ_CELLS_DIR": cells_dir,
        "CELLSEQ_PARTS_DIR": parts_dir,
        "CELLSEQ_MODELS_DIR": models_dir,
    }
    os.environ.update({var: str(path) for var, path in folders.items() if path is not None})
    limit = {}
    if silent_limit is not None:
        try:
            limit["silent_limit"] = checked_silent_limit(_seconds(silent_limit))
        except ValueError as e:
            raise typer.BadParameter(str(e), param_hint=SILENT_LIMIT_HINT) from e
    logs.configure()
    server = PlannerServer(host, port, workers, queue, **limit)
    server.start()
    server.serve_forever(grace)


def _seconds(value: float) -> timedelta:
    """``--silent-limit`` as a timedelta; ValueError where it is no number of seconds."""
    try:
        return timedelta(seconds=value)
    except (ValueError, OverflowError) as e:  # NaN, infinite, past timedelta's range
        raise ValueError(f"{value}: not a number of seconds") from e


def register(app: typer.Typer) -> None:
    """Add ``serve`` to ``app``."""
    app.command("serve")(serve)
