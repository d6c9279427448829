"""Train and StartPlanCell as long-running operations (google.longrunning.Operations): progress
and result, cancel, errors, unknown names, and answers from any replica on the same store."""

from __future__ import annotations

import json
import time
from datetime import timedelta

import grpc
import pytest
from google.longrunning import operations_pb2
from google.rpc import code_pb2
from grpctest import (
    eventually,
    full_cell_request,
    long_cell_request,
    running,
    store_small_plates,
)
from sqlalchemy import update
from typer.testing import CliRunner

from service.cli.app import app
from service.grpc.client import PlannerClient, field_violations, metadata, response
from service.grpc.gen import planner_pb2 as pb
from service.grpc.operations import MIN_SILENT_LIMIT, RENEW_SECONDS, SILENT_LIMIT
from service.grpc.server import PlannerServer
from service.store import operations as records
from service.store.db import open_store


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(tmp_path_factory.mktemp("store") / "cellseq.db"))
        with running(workers=1, queue_size=4) as (server, client):
            store_small_plates(client)
            yield server, client


def _code(call) -> grpc.StatusCode:
    with pytest.raises(grpc.RpcError) as caught:
        call()
    return caught.value.code()


def _state(client: PlannerClient, name: str) -> int:
    return metadata(client.operation(name)).state


def test_train_is_an_operation_with_progress_and_the_model_as_its_response(served):
    _, client = served
    started = client.train(pb.TrainRequest(name="plates", cross_validation=True))
    assert started.name.startswith("operations/") and not started.done
    assert metadata(started).method == "Train"
    stages, seen, began = [], [], time.monotonic()
    done = started
    while not done.done and time.monotonic() - began < 300:  # asked often: a short fit is seen
        time.sleep(0.05)
        done = client.operation(started.name)
        progress = metadata(done).progress
        if not seen or progress != seen[-1][1]:
            stages.append(progress.stage)
            seen.append((time.monotonic() - began, progress))
    ended = time.monotonic() - began
    assert done.done and done.WhichOneof("result") == "response", done.error
    # the learner's steps as they went (issue 29, item 1), well before the end
    steps = [(t, p) for t, p in seen if p.stage == pb.STAGE_TRAINING and p.total]
    shown = [(round(t, 2), p.step, p.done, p.total) for t, p in seen]
    # Each entry is a poll that saw a change: four steps seen at four polls, the first well
    # before the end, were reported as they went, not at the end. (Not a share of the call:
    # the last step, MaxEnt, is one long step and storing follows; on an idle machine the
    # steps before it are a fifth of the call or less.)
    assert len(steps) >= 4 and steps[0][0] < 0.8 * ended, shown
    assert {p.step for _, p in steps} <= {"L1 path", "fold", "MaxEnt"}
    trained = response(done, pb.TrainResponse)
    assert trained.model.ref.startswith("plates@") and trained.model.train_demos > 0
    report = json.loads(trained.training_json)  # as `cellseq train --json` prints it
    assert report["stored"] == trained.model.ref and report["cross_validation"]["folds"] == 2
    final = metadata(done)
    assert final.state == pb.OPERATION_STATE_SUCCEEDED
    assert final.progress.stage == pb.STAGE_STORING and final.end_time.seconds > 0
    assert stages[-1] == pb.STAGE_STORING
    # listed among the done ones, not among the running ones
    assert started.name in [op.name for op in client.list_operations(done=True).operations]
    assert started.name not in [op.name for op in client.list_operations(done=False).operations]


def test_plan_cell_as_an_operation_reports_its_steps_as_they_happen(served):
    """Issue 29, item 1: StartPlanCell's progress, read by polling the operation, shows the
    tasks planned one by one over the call, as the PlanCell stream does, not all at its end.
    Plate-f's 60 tasks: with the lazy compiled search plate-a's 24 plan in about 0.25 s on
    an idle machine, five polls, which can see as few as two counts."""
    _, client = served
    op = client.start_plan_cell(long_cell_request())
    seen, began, done = [], time.monotonic(), op
    while not done.done and time.monotonic() - began < 600:
        time.sleep(0.05)
        done = client.operation(op.name)
        progress = metadata(done).progress
        if not seen or progress != seen[-1][1]:
            seen.append((time.monotonic() - began, progress))
    ended = time.monotonic() - began
    assert done.done and done.WhichOneof("result") == "response", done.error
    # a plan of every task; its ground-truth verdict is not this test's: the CAD world does
    # not know the cell's hidden cable, which a transit of plate-f's may meet
    plan = response(done, pb.CellPlan)
    valid_or_not = (pb.RESULT_CODE_SUCCESS, pb.RESULT_CODE_INVALID_MOTION_PLAN)
    assert plan.part == "plate-f" and plan.result_code in valid_or_not, plan.message
    shown = [(round(t, 2), p.step, p.done, p.total) for t, p in seen]
    planned = [(t, p.done) for t, p in seen if p.step == "planning"]
    assert len({d for _, d in planned}) >= 3, shown  # several counts, not only the last
    # Over the planning stage, not the call (timing and the replay follow it): its messages
    # span most of the time from its first to the next stage's first, as they would not if
    # they were sent at its end.
    after = next((t for t, p in seen if t > planned[-1][0] and p.step != "planning"), ended)
    assert planned[0][0] < 0.8 * ended, shown
    assert planned[-1][0] - planned[0][0] > 0.5 * (after - planned[0][0]), shown
    assert [d for _, d in planned] == sorted(d for _, d in planned), shown


def test_a_retry_with_the_same_request_id_gets_the_same_operation(served):
    _, client = served
    request = pb.TrainRequest(name="again", part_ids=["plate-b"], request_id="retry-7")
    first = client.train(request)
    second = client.train(request)
    assert second.name == first.name
    other = pb.TrainRequest(name="other", request_id="retry-7")
    with pytest.raises(grpc.RpcError) as caught:
        client.train(other)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert field_violations(caught.value)[0][0] == "request_id"
    assert client.wait(first.name, timeout=300).done


def test_unknown_names_are_not_found_and_bad_requests_invalid(served):
    _, client = served
    name = "operations/0123456789abcdef0123456789abcdef"
    ops = client.operations
    assert _code(lambda: client.operation(name)) == grpc.StatusCode.NOT_FOUND
    assert _code(lambda: client.wait(name, timeout=1)) == grpc.StatusCode.NOT_FOUND
    assert _code(lambda: client.cancel(name)) == grpc.StatusCode.NOT_FOUND
    delete = operations_pb2.DeleteOperationRequest(name=name)
    assert _code(lambda: ops.DeleteOperation(delete, timeout=10)) == grpc.StatusCode.NOT_FOUND
    assert _code(lambda: client.operation("")) == grpc.StatusCode.INVALID_ARGUMENT
    bad = operations_pb2.ListOperationsRequest(filter="method=Train")
    assert _code(lambda: ops.ListOperations(bad, timeout=10)) == grpc.StatusCode.INVALID_ARGUMENT
    token = operations_pb2.ListOperationsRequest(page_token="zz")
    assert _code(lambda: ops.ListOperations(token, timeout=10)) == grpc.StatusCode.INVALID_ARGUMENT


def test_cancel_stops_the_work_and_frees_the_worker(served):
    server, client = served
    before = server.pool.stats().terminated
    op = client.start_plan_cell(long_cell_request())
    assert eventually(lambda: _state(client, op.name) == pb.OPERATION_STATE_RUNNING, 60)
    delete = operations_pb2.DeleteOperationRequest(name=op.name)
    code = _code(lambda: client.operations.DeleteOperation(delete, timeout=10))
    assert code == grpc.StatusCode.FAILED_PRECONDITION  # still running
    client.cancel(op.name)
    done = client.wait(op.name, timeout=30)
    assert done.done and done.error.code == code_pb2.CANCELLED
    assert metadata(done).state == pb.OPERATION_STATE_CANCELLED
    assert metadata(done).cancel_requested
    assert server.pool.stats().terminated == before + 1  # its worker was stopped
    client.operations.DeleteOperation(delete, timeout=10)
    assert _code(lambda: client.operation(op.name)) == grpc.StatusCode.NOT_FOUND


def test_a_refused_plan_is_the_operations_error_with_its_field_violations(served):
    _, client = served
    request = pb.PlanCellRequest(cell=full_cell_request().cell, order="given:nope")
    done = client.wait(client.start_plan_cell(request).name, timeout=120)
    assert done.done and done.error.code == code_pb2.INVALID_ARGUMENT
    assert metadata(done).state == pb.OPERATION_STATE_FAILED
    assert "order" in done.error.message and done.error.details


def test_pages_of_operations(served):
    _, client = served
    first = client.list_operations(page_size=1)
    assert len(first.operations) == 1 and first.next_page_token
    second = client.list_operations(page_size=1, page_token=first.next_page_token)
    assert second.operations[0].name != first.operations[0].name


def _silent(name: str, seconds: float) -> None:
    """A running operation of a server elsewhere, last renewed ``seconds`` ago."""
    store = open_store()
    try:
        records.create(store, name, "Train", "elsewhere:1", None, "x")
        with store.write() as conn:
            conn.execute(
                update(records.TABLE)
                .where(records.TABLE.c.name == name)
                .values(state="running", updated_at=records.now() - timedelta(seconds=seconds))
            )
    finally:
        store.close()


def test_an_operation_whose_server_stopped_renewing_is_aborted(served):
    _, client = served
    _silent("operations/gone", SILENT_LIMIT.total_seconds() + 1)
    op = client.operation("operations/gone")
    assert op.done and op.error.code == code_pb2.ABORTED
    assert "no sign of life for 30 s" in op.error.message
    assert metadata(op).state == pb.OPERATION_STATE_FAILED


def test_the_silent_limit_is_a_server_option_with_a_floor(served):
    _, client = served
    _silent("operations/quiet", 8.0)
    assert not client.operation("operations/quiet").done  # 8 s: within the default limit
    shorter = PlannerServer("127.0.0.1", 0, 1, 0, silent_limit=timedelta(seconds=7))
    port = shorter.start()
    try:
        with PlannerClient(f"127.0.0.1:{port}") as other:
            op = other.operation("operations/quiet")
    finally:
        shorter.stop(grace=0.5)
    assert op.done and op.error.code == code_pb2.ABORTED
    assert "no sign of life for 7 s" in op.error.message
    floor = f"at least {MIN_SILENT_LIMIT.total_seconds():g} s"
    with pytest.raises(ValueError, match=floor):
        PlannerServer(silent_limit=MIN_SILENT_LIMIT - timedelta(milliseconds=1))
    cli = CliRunner()
    for args, env, reason in (
        (["--silent-limit", "5"], {}, floor),
        ([], {"CELLSEQ_SILENT_LIMIT": "2"}, floor),
        (["--silent-limit", "nan"], {}, "nan: not a number of seconds"),
    ):
        refused = cli.invoke(app, ["serve", "--port", "0", *args], env=env)
        assert refused.exit_code == 2, refused.output
        shown = " ".join(refused.output.split())
        assert "'--silent-limit' ($CELLSEQ_SILENT_LIMIT)" in shown and reason in shown, shown


def test_another_replica_answers_cancels_and_a_stopping_one_aborts(served):
    _, first = served
    other = PlannerServer("127.0.0.1", 0, 1, 2)  # the same store ($CELLSEQ_DB)
    port = other.start()
    try:
        with PlannerClient(f"127.0.0.1:{port}") as second:
            op = first.start_plan_cell(long_cell_request())
            assert eventually(lambda: _state(second, op.name) == pb.OPERATION_STATE_RUNNING, 60)
            began = time.monotonic()
            second.cancel(op.name)  # asked of the replica that does not run it
            done = second.wait(op.name, timeout=30)
            assert done.error.code == code_pb2.CANCELLED
            assert time.monotonic() - began < RENEW_SECONDS + 5
            # a replica stopped with an operation running: the operation ends ABORTED
            running_there = second.start_plan_cell(long_cell_request())
            assert eventually(
                lambda: _state(first, running_there.name) == pb.OPERATION_STATE_RUNNING, 60
            )
    finally:
        other.stop(grace=0.5)
    aborted = first.operation(running_there.name)
    assert aborted.done and aborted.error.code == code_pb2.ABORTED


def test_cellseq_train_server_detaches_and_operations_wait_attaches(served):
    server, _ = served
    address = f"127.0.0.1:{server.port}"
    cli = CliRunner()
    train = ["train", "--server", address, "--name", "cli", "--part", "plate-b", "--no-cv"]
    started = cli.invoke(app, [*train, "--detach"])
    assert started.exit_code == 0, started.output
    name = started.stdout.strip()
    assert name.startswith("operations/")
    listed = cli.invoke(app, ["operations", "list", "--server", address, "--json"])
    assert name in [op["name"] for op in json.loads(listed.stdout)]
    attached = cli.invoke(app, ["operations", "wait", name, "--server", address, "--json"])
    assert attached.exit_code == 0, attached.output
    done = json.loads(attached.stdout)
    assert done["response"]["trainingJson"]["stored"] == "cli@1"
    # attached from the start: progress on stderr, then the report `cellseq train` prints
    followed = cli.invoke(app, train)
    assert followed.exit_code == 0, followed.output
    assert "stored cli@2" in followed.stderr and "cli@2" in followed.stdout
    assert "feature" in followed.stdout and "weight" in followed.stdout


def test_cellseq_operations_cancel_and_unknown_names(served):
    server, client = served
    address = f"127.0.0.1:{server.port}"
    cli = CliRunner()
    unknown = "operations/0123456789abcdef0123456789abcdef"
    missing = cli.invoke(app, ["operations", "get", unknown, "--server", address])
    assert missing.exit_code == 2 and "NOT_FOUND" in missing.stderr
    op = client.start_plan_cell(long_cell_request())
    cancelled = cli.invoke(app, ["operations", "cancel", op.name, "--server", address])
    assert cancelled.exit_code == 0, cancelled.output
    waited = cli.invoke(app, ["operations", "wait", op.name, "--server", address])
    assert waited.exit_code == 1 and "CANCELLED" in waited.stderr
    no_name = cli.invoke(app, ["train", "--server", address])
    assert no_name.exit_code == 2 and "--name" in no_name.stderr


def test_an_id_not_stored_names_the_nearest_stored_ones(served):
    """Issue 29, item 3, over gRPC: a mistyped part id or model name is NOT_FOUND with the
    ids the store has that are nearest to it."""
    _, client = served
    request = pb.PlanSequenceRequest(
        part=pb.PartSource(stored_id="plate-bb"), model=pb.ModelSource(ref="plates")
    )
    with pytest.raises(grpc.RpcError) as part:
        client.plan_sequence(request, timeout=60)
    assert part.value.code() == grpc.StatusCode.NOT_FOUND
    assert "nearest stored: plate-b" in part.value.details()
    request.part.stored_id = "plate-b"
    request.model.ref = "platez"
    with pytest.raises(grpc.RpcError) as model:
        client.plan_sequence(request, timeout=60)
    assert model.value.code() == grpc.StatusCode.NOT_FOUND
    assert "model 'platez' is not in the store" in model.value.details()
