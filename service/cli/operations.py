"""``cellseq train --server`` and ``cellseq operations``: long-running work on a planning
server (docs/api.md, "Long-running operations"): start it, follow its progress, detach,
and attach again from anywhere with the operation's name.

gRPC is imported inside the commands: ``cellseq --help`` should not pay for it.
"""

from __future__ import annotations

import json
import sys
from typing import Annotated

import typer

from service.cli import render
from service.cli.errors import fail_input

ServerOption = Annotated[
    str, typer.Option("--server", help="The planning server, HOST:PORT (cellseq serve).")
]
JsonFlag = Annotated[bool, typer.Option("--json", help="Print the operation as JSON.")]

operations_app = typer.Typer(
    help="Long-running operations on a planning server: list, get, wait, cancel, delete.",
    no_args_is_help=True,
)


def remote_train(
    server: str,
    name: str | None,
    part_ids: list[str] | None,
    features: str | None,
    reward: str,
    seed: int,
    cv: bool,
    detach: bool,
    as_json: bool,
) -> None:
    """Train on the server's store as an operation: its progress, then the report that
    ``cellseq train`` prints; with ``detach`` only the operation's name."""
    from service.grpc.gen import planner_pb2 as pb

    if not name:
        fail_input(ValueError("--server trains into the server's store: give --name NAME"), as_json)
    named = [f.strip() for f in features.split(",") if f.strip()] if features else []
    request = pb.TrainRequest(
        name=name,
        part_ids=part_ids or [],
        reward=reward,
        features=named,
        seed=seed,
        cross_validation=cv,
    )
    with _client(server) as client:
        op = _call(lambda: client.train(request))
        if detach:
            print(json.dumps({"operation": op.name}) if as_json else op.name)
            return
        _follow(client, op.name, as_json)


@operations_app.command("list")
def list_operations(
    server: ServerOption,
    done: Annotated[
        bool | None, typer.Option("--done/--running", help="Only ended, or only running ones.")
    ] = None,
    limit: Annotated[int, typer.Option(help="At most this many, newest first.", min=1)] = 50,
    as_json: JsonFlag = False,
) -> None:
    """The server's operations, newest first (every replica's: they are in the store)."""
    with _client(server) as client:
        found = _call(lambda: client.list_operations(done=done, page_size=limit)).operations
    if as_json:
        print(json.dumps([_as_dict(op) for op in found], indent=2))
        return
    for op in found:
        print(_line(op))


@operations_app.command("get")
def get_operation(
    name: Annotated[str, typer.Argument(metavar="NAME", help="operations/...")],
    server: ServerOption,
    as_json: JsonFlag = False,
) -> None:
    """One operation as it is now."""
    with _client(server) as client:
        op = _call(lambda: client.operation(name))
    if as_json:
        print(json.dumps(_as_dict(op), indent=2))
    else:
        print(_line(op))


@operations_app.command("wait")
def wait_operation(
    name: Annotated[str, typer.Argument(metavar="NAME", help="operations/...")],
    server: ServerOption,
    as_json: JsonFlag = False,
) -> None:
    """Attach to an operation: its progress until it ends, then its result (exit 0), or its
    error (exit 1). Ctrl-C detaches; the operation goes on."""
    with _client(server) as client:
        _follow(client, name, as_json)


@operations_app.command("cancel")
def cancel_operation(
    name: Annotated[str, typer.Argument(metavar="NAME", help="operations/...")],
    server: ServerOption,
) -> None:
    """Stop an operation (its worker is stopped; it ends CANCELLED)."""
    with _client(server) as client:
        _call(lambda: client.cancel(name))
    print(f"cancel requested: {name}", file=sys.stderr)


@operations_app.command("delete")
def delete_operation(
    name: Annotated[str, typer.Argument(metavar="NAME", help="operations/...")],
    server: ServerOption,
) -> None:
    """Forget an operation that has ended."""
    from google.longrunning import operations_pb2

    with _client(server) as client:
        request = operations_pb2.DeleteOperationRequest(name=name)
        _call(lambda: client.operations.DeleteOperation(request, timeout=30))
    print(f"deleted: {name}", file=sys.stderr)


def register(app: typer.Typer) -> None:
    """Add ``operations`` to ``app``."""
    app.add_typer(operations_app, name="operations")


def _follow(client, name: str, as_json: bool) -> None:
    """Progress to stderr until the operation ends; its outcome; Ctrl-C detaches."""
    from service.grpc.client import metadata

    def show(op) -> None:
        if not as_json:
            print(_line(op, named=False), file=sys.stderr, flush=True)

    try:
        op = _call(lambda: client.wait(name, changed=show))
    except KeyboardInterrupt:
        print(f"detached; it goes on: cellseq operations wait {name}", file=sys.stderr)
        raise typer.Exit(130) from None
    if as_json:
        print(json.dumps(_as_dict(op, result=True), indent=2, default=str))
    elif op.WhichOneof("result") == "response":
        _print_result(op, metadata(op).method)
    if op.WhichOneof("result") != "response":
        if not as_json:
            print(f"{name}: {_error(op)}", file=sys.stderr)
        raise typer.Exit(1)


def _print_result(op, method: str) -> None:
    from service.grpc.client import response
    from service.grpc.gen import planner_pb2 as pb

    if method == "Train":
        render.print_training(json.loads(response(op, pb.TrainResponse).training_json))
        return
    plan = response(op, pb.CellPlan)
    print(
        f"{pb.ResultCode.Name(plan.result_code)}: {render.plural(len(plan.order), 'task')}, cycle "
        f"{plan.cycle_time:.2f} s {plan.message}".rstrip()
    )


def _line(op, named: bool = True) -> str:
    """NAME METHOD STATE and the latest progress (without the name: STATE and progress)."""
    from service.grpc.client import metadata
    from service.grpc.gen import planner_pb2 as pb

    meta = metadata(op)
    state = pb.OperationState.Name(meta.state).removeprefix("OPERATION_STATE_").lower()
    progress = meta.progress
    stage = pb.Stage.Name(progress.stage).removeprefix("STAGE_").lower()
    what = f"{stage}: {progress.message}" if progress.stage else ""
    if op.WhichOneof("result") == "error":
        what = _error(op)
    return (f"{op.name} {meta.method} {state} {what}" if named else f"{state} {what}").rstrip()


def _error(op) -> str:
    import grpc

    codes = {c.value[0]: c.name for c in grpc.StatusCode}
    return f"{codes.get(op.error.code, op.error.code)}: {op.error.message}"


def _as_dict(op, result: bool = False) -> dict:
    """The operation as JSON (google.protobuf's mapping), the response left out unless
    ``result`` (a cell plan runs to megabytes)."""
    from google.protobuf.json_format import MessageToDict

    from service.grpc.client import metadata

    found = {
        "name": op.name,
        "done": op.done,
        "metadata": MessageToDict(metadata(op)),
    }
    kind = op.WhichOneof("result")
    if kind == "error":
        found["error"] = MessageToDict(op.error)
    elif kind == "response" and result:
        found["response"] = _response_dict(op)
    return found


def _response_dict(op) -> dict:
    from google.protobuf.json_format import MessageToDict

    from service.grpc.client import metadata, response
    from service.grpc.gen import planner_pb2 as pb

    if metadata(op).method == "Train":
        trained = response(op, pb.TrainResponse)
        return {**MessageToDict(trained), "trainingJson": json.loads(trained.training_json)}
    return MessageToDict(response(op, pb.CellPlan))


def _client(server: str):
    from service.grpc.client import PlannerClient

    return PlannerClient(server)


def _call(call):
    """The call's answer; a failed call is a clear message and exit 2 (the request) or 1."""
    import grpc

    try:
        return call()
    except grpc.RpcError as e:
        bad = e.code() in (grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.NOT_FOUND)
        print(f"error: {e.code().name}: {e.details()}", file=sys.stderr)
        raise typer.Exit(2 if bad else 1) from None
