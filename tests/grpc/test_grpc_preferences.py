"""ProposeOrders, AskPreference and SubmitPreference against a real server on a store of two
cut shipped plates with a trained model: proposals are permutations, best first, as far
apart as asked (Kendall distance checked with scipy); an answer is stored, the model refitted
and stored as its next version, the next question asked; every bad answer is refused with
the right status and field, and stores nothing."""

from __future__ import annotations

import shutil
from datetime import UTC, datetime

import grpc
import pytest
from grpctest import running
from scipy.stats import kendalltau

from sequencing.model import Model
from sequencing.simulate.synthetic import HIDDEN_WEIGHTS
from service.grpc.client import field_violations, response
from service.grpc.gen import planner_pb2 as pb
from service.store import get_part, list_models, load_model, open_store
from service.store.corrections import load_corrections
from service.store.preferences import load_preferences

PLATE_B = pb.PartSource(stored_id="plate-b")
MODEL = pb.ModelSource(ref="plates")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    return tmp_path_factory.mktemp("models")


def _serving(tmp_path_factory, feedback_store, models):
    path = tmp_path_factory.mktemp("store") / "cellseq.db"
    shutil.copy(feedback_store, path)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CELLSEQ_DB", str(path))  # the workers inherit it
        with running(workers=1, queue_size=2, models=models) as (_, client):
            yield client, f"sqlite:///{path}"


@pytest.fixture(scope="module")
def server(tmp_path_factory, feedback_store, models):
    yield from _serving(tmp_path_factory, feedback_store, models)


def _stored(db: str) -> list:
    store = open_store(db)
    try:
        return load_preferences(store, ["plate-b", "plate-h"])
    finally:
        store.close()


def _tasks(db: str, part_id: str) -> list[str]:
    store = open_store(db)
    try:
        return [t.id for t in get_part(store, part_id).tasks]
    finally:
        store.close()


def _kendall_distance(a: list[str], b: list[str]) -> float:
    """Share of task pairs ordered differently: (1 − τ) / 2 for permutations (no ties)."""
    tau = kendalltau([a.index(t) for t in a], [b.index(t) for t in a]).statistic
    return (1 - tau) / 2


def test_proposals_are_different_orders_best_first(server):
    client, db = server
    reply = client.stub.ProposeOrders(
        pb.ProposeOrdersRequest(part=PLATE_B, model=MODEL, count=3, min_distance=0.2), timeout=60
    )
    tasks = sorted(_tasks(db, "plate-b"))
    orders = [list(o.task_ids) for o in reply.orders]
    assert reply.part_id == "plate-b" and len(orders) == 3
    assert all(sorted(o) == tasks for o in orders)
    rewards = [o.reward for o in reply.orders]
    assert rewards == sorted(rewards, reverse=True)
    for i in range(3):
        for j in range(i):
            assert _kendall_distance(orders[i], orders[j]) >= 0.2
    for o in reply.orders:
        shares = [abs(c.value) for c in o.contributions]
        assert 0 < len(shares) <= 5 and shares == sorted(shares, reverse=True)
    again = client.stub.ProposeOrders(
        pb.ProposeOrdersRequest(part=PLATE_B, model=MODEL, count=3, min_distance=0.2), timeout=60
    )
    assert [list(o.task_ids) for o in again.orders] == orders  # seeded: the same orders


def test_an_active_question_is_a_pair_of_proposals(server):
    client, _ = server
    q = client.stub.AskPreference(pb.AskPreferenceRequest(part=PLATE_B, model=MODEL), timeout=60)
    question = q.question
    assert question.part_id == "plate-b" and len(question.orders) == 2
    assert question.orders[0].task_ids != question.orders[1].task_ids
    assert question.information > 0 and 0 < question.p_first < 1
    assert question.strategy == pb.QUESTION_STRATEGY_ACTIVE
    # the same seed: the same proposals and posterior samples, so the information of every
    # pair is the same estimate and the random pick is one of the pairs active chose among
    request = pb.AskPreferenceRequest(
        part=PLATE_B, model=MODEL, strategy=pb.QUESTION_STRATEGY_RANDOM
    )
    random = client.stub.AskPreference(request, timeout=60).question
    assert random.strategy == pb.QUESTION_STRATEGY_RANDOM
    assert random.information <= question.information + 1e-9  # active takes the best pair
    ranking = client.stub.AskPreference(
        pb.AskPreferenceRequest(part=PLATE_B, model=MODEL, orders=4), timeout=60
    ).question
    assert len({tuple(o.task_ids) for o in ranking.orders}) == 4 and ranking.p_first == 0
    rewards = [o.reward for o in ranking.orders]
    assert rewards == sorted(rewards, reverse=True)
    assert ranking.information > question.information  # a ranking of four says more than a pick


def test_an_answer_is_stored_refits_the_model_and_asks_again(server):
    client, db = server
    asked = client.stub.AskPreference(
        pb.AskPreferenceRequest(part=PLATE_B, model=MODEL), timeout=60
    ).question
    before = len(_stored(db))
    request = pb.SubmitPreferenceRequest(
        part_id="plate-b",
        orders=[pb.TaskOrder(task_ids=o.task_ids) for o in asked.orders],
        ranking=[1],
        reviewer="ada",
        comment="corners last",
        model_ref="plates",
    )
    request.record_time.FromDatetime(datetime(2026, 12, 16, 12, 0, tzinfo=UTC))
    reply = client.stub.SubmitPreference(request, timeout=120)
    assert not reply.duplicate and len(reply.content_hash) == 64
    stored = _stored(db)
    assert len(stored) == before + 1
    last = stored[-1]
    assert last.content_hash == reply.content_hash and last.ranking == [1]
    assert last.orders == [list(o.task_ids) for o in asked.orders]
    assert (last.reviewer, last.comment) == ("ada", "corners last")
    assert reply.model.ref.startswith("plates@") and reply.model.version >= 2
    store = open_store(db)
    try:
        refit = load_model(store, reply.model.ref)
    finally:
        store.close()
    assert refit.training["preferences"]["count"] == len(stored)
    assert len(reply.next_question.orders) == 2
    assert {t.stage for t in reply.timings} == {"storing", "updating", "asking"}

    versions = _versions(db)
    again = client.stub.SubmitPreference(request, timeout=120)  # a retry: stored once,
    assert again.duplicate and again.content_hash == reply.content_hash  # refitted once
    assert len(_stored(db)) == len(stored) and _versions(db) == versions
    assert again.model.ref == reply.model.ref
    assert [o.task_ids for o in again.next_question.orders] == [
        o.task_ids for o in reply.next_question.orders
    ]
    assert {tuple(o.task_ids) for o in reply.next_question.orders} != {
        tuple(o.task_ids) for o in asked.orders
    }  # the next question is not the one answered
    request.model_ref = ""  # without a model: stored once, nothing refitted
    alone = client.stub.SubmitPreference(request, timeout=60)
    assert alone.duplicate and alone.content_hash == reply.content_hash
    assert not alone.HasField("model") and not alone.HasField("next_question")

    trained = response(
        client.wait(client.train(pb.TrainRequest(name="judged")).name, 300), pb.TrainResponse
    )
    store = open_store(db)
    try:
        learned = load_model(store, trained.model.ref)
    finally:
        store.close()
    assert learned.training["preferences"]["count"] == len(stored)  # Train reads them too


def test_the_next_question_after_an_answer_can_be_a_ranking(server):
    client, db = server
    asked = client.stub.AskPreference(
        pb.AskPreferenceRequest(part=PLATE_B, model=MODEL, orders=3), timeout=60
    ).question
    request = pb.SubmitPreferenceRequest(
        part_id="plate-b",
        orders=[pb.TaskOrder(task_ids=o.task_ids) for o in asked.orders],
        ranking=[2, 0, 1],
        reviewer="ada",
        model_ref="plates",
        next_orders=4,
    )
    request.record_time.FromDatetime(datetime(2026, 12, 22, 12, 0, tzinfo=UTC))
    reply = client.stub.SubmitPreference(request, timeout=120)
    assert _stored(db)[-1].ranking == [2, 0, 1]
    ranked = [tuple(o.task_ids) for o in reply.next_question.orders]
    assert len(set(ranked)) == 4 and reply.next_question.p_first == 0
    rewards = [o.reward for o in reply.next_question.orders]
    assert rewards == sorted(rewards, reverse=True)


def test_a_correction_is_stored_as_a_demo_once_and_refits_once(server):
    """After the other tests' answers (a refit there once ran for ever: a cross-validated
    preference weight of 0 was raised ×4 at a time)."""
    client, db = server
    asked = client.stub.AskPreference(
        pb.AskPreferenceRequest(part=PLATE_B, model=MODEL), timeout=60
    ).question
    proposed = list(asked.orders[0].task_ids)
    mine = _swapped(proposed, 0, 1)
    request = pb.SubmitPreferenceRequest(
        part_id="plate-b",
        correction=pb.Correction(
            order=pb.TaskOrder(task_ids=mine),
            proposed=pb.TaskOrder(task_ids=proposed),
            proposed_by="plates@1",
        ),
        reviewer="ada",
        comment="start at the clamp",
        model_ref="plates",
    )
    request.record_time.FromDatetime(datetime(2026, 12, 23, 12, 0, tzinfo=UTC))
    reply = client.stub.SubmitPreference(request, timeout=120)
    assert not reply.duplicate and reply.model.ref.startswith("plates@")
    versions = _versions(db)
    again = client.stub.SubmitPreference(request, timeout=120)
    assert again.duplicate and again.content_hash == reply.content_hash
    assert again.model.ref == reply.model.ref and _versions(db) == versions
    store = open_store(db)
    try:
        (stored,) = load_corrections(store, ["plate-b"])
    finally:
        store.close()
    assert (stored.sequence, stored.proposed, stored.model) == (mine, proposed, "plates@1")
    assert (stored.reviewer, stored.comment, stored.content_hash) == (
        "ada",
        "start at the clamp",
        reply.content_hash,
    )

    def refused(change: pb.SubmitPreferenceRequest) -> dict[str, str]:
        with pytest.raises(grpc.RpcError) as caught:
            client.stub.SubmitPreference(change, timeout=60)
        assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        return dict(field_violations(caught.value))

    unknown = pb.SubmitPreferenceRequest()
    unknown.CopyFrom(request)
    unknown.correction.order.task_ids[9] = "x9"
    assert "unknown task id 'x9'" in refused(unknown)["correction.order.task_ids[9]"]
    unchanged = pb.SubmitPreferenceRequest()
    unchanged.CopyFrom(request)
    unchanged.correction.order.CopyFrom(unchanged.correction.proposed)
    assert "correction.proposed.task_ids" in refused(unchanged)["correction.order.task_ids"]
    both = pb.SubmitPreferenceRequest()
    both.CopyFrom(request)
    both.ranking.append(0)
    assert "correction" in refused(both)
    store = open_store(db)
    try:
        assert len(load_corrections(store, ["plate-b"])) == 1
    finally:
        store.close()


def _versions(db: str) -> list[str]:
    store = open_store(db)
    try:
        return [m.ref for m in list_models(store)]
    finally:
        store.close()


def _answer(db: str, **change) -> pb.SubmitPreferenceRequest:
    tasks = _tasks(db, "plate-b")
    fields = {
        "part_id": "plate-b",
        "orders": [pb.TaskOrder(task_ids=tasks), pb.TaskOrder(task_ids=tasks[::-1])],
        "ranking": [0],
        "reviewer": "ada",
    }
    return pb.SubmitPreferenceRequest(**(fields | change))


def _swapped(tasks: list[str], i: int, j: int) -> list[str]:
    out = list(tasks)
    out[i], out[j] = out[j], out[i]
    return out


def _bad_answers(db: str) -> list[tuple[str, pb.SubmitPreferenceRequest, grpc.StatusCode, str]]:
    tasks = _tasks(db, "plate-b")
    h = _tasks(db, "plate-h")
    # plate-h's drill-8 holes come after its four corner holes t0..t3 (its `after` lists)
    late = next(k for k, t in enumerate(h) if t.startswith("c"))
    early = h.index("t0")
    invalid, not_found = grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.NOT_FOUND
    return [
        (
            "unknown task",
            _answer(
                db,
                orders=[pb.TaskOrder(task_ids=tasks), pb.TaskOrder(task_ids=[*tasks[:-1], "x9"])],
            ),
            invalid,
            f"orders[1].task_ids[{len(tasks) - 1}]",
        ),
        (
            "repeated task",
            _answer(
                db,
                orders=[
                    pb.TaskOrder(task_ids=[tasks[0], *tasks[:-1]]),
                    pb.TaskOrder(task_ids=tasks),
                ],
            ),
            invalid,
            "orders[0].task_ids[1]",
        ),
        (
            "missing tasks",
            _answer(db, orders=[pb.TaskOrder(task_ids=tasks[:-2]), pb.TaskOrder(task_ids=tasks)]),
            invalid,
            "orders[0].task_ids",
        ),
        (
            "precedence broken",
            _answer(
                db,
                part_id="plate-h",
                orders=[pb.TaskOrder(task_ids=h), pb.TaskOrder(task_ids=_swapped(h, early, late))],
            ),
            invalid,
            f"orders[1].task_ids[{late}]",
        ),
        (
            "an order against itself",
            _answer(db, orders=[pb.TaskOrder(task_ids=tasks), pb.TaskOrder(task_ids=tasks)]),
            invalid,
            "orders[1].task_ids",
        ),
        ("one order", _answer(db, orders=[pb.TaskOrder(task_ids=tasks)]), invalid, "orders"),
        ("ranking out of range", _answer(db, ranking=[2]), invalid, "ranking"),
        ("ranked twice", _answer(db, ranking=[0, 0]), invalid, "ranking"),
        ("no ranking", _answer(db, ranking=[]), invalid, "ranking"),
        ("no reviewer", _answer(db, reviewer=" "), invalid, "reviewer"),
        ("unknown part", _answer(db, part_id="plate-z"), not_found, ""),
        ("no part", _answer(db, part_id=""), invalid, "part_id"),
        ("unknown model", _answer(db, model_ref="molds@1"), not_found, ""),
        ("bad model ref", _answer(db, model_ref="a@b"), invalid, "model_ref"),
        ("unknown strategy", _answer(db, strategy=99), invalid, "strategy"),
        ("six next orders", _answer(db, model_ref="plates", next_orders=6), invalid, "next_orders"),
        ("one next order", _answer(db, model_ref="plates", next_orders=1), invalid, "next_orders"),
    ]


def test_bad_answers_are_refused_and_store_nothing(server):
    client, db = server
    before = _stored(db)
    for name, request, code, field in _bad_answers(db):
        with pytest.raises(grpc.RpcError) as caught:
            client.stub.SubmitPreference(request, timeout=60)
        error = caught.value
        assert error.code() == code, f"{name}: {error.code()} {error.details()}"
        if field:
            fields = [f for f, _ in field_violations(error)]
            assert field in fields, f"{name}: {fields}"
        else:
            assert "not in the store" in error.details(), name
    assert _stored(db) == before


def test_bad_proposal_and_question_requests(server, models):
    client, _ = server
    Model.linear(HIDDEN_WEIGHTS).save(models / "hidden.model.json")
    cases = [
        (
            client.stub.ProposeOrders,
            pb.ProposeOrdersRequest(part=PLATE_B, model=MODEL, count=21),
            grpc.StatusCode.INVALID_ARGUMENT,
            "count",
        ),
        (
            client.stub.ProposeOrders,
            pb.ProposeOrdersRequest(part=PLATE_B, model=MODEL, min_distance=1.5),
            grpc.StatusCode.INVALID_ARGUMENT,
            "min_distance",
        ),
        (
            client.stub.ProposeOrders,
            pb.ProposeOrdersRequest(part=pb.PartSource(stored_id="plate-z"), model=MODEL),
            grpc.StatusCode.NOT_FOUND,
            "",
        ),
        (
            client.stub.ProposeOrders,
            pb.ProposeOrdersRequest(model=MODEL),
            grpc.StatusCode.INVALID_ARGUMENT,
            "part",
        ),
        (
            client.stub.AskPreference,
            pb.AskPreferenceRequest(part=PLATE_B, model=pb.ModelSource(path="hidden.model.json")),
            grpc.StatusCode.FAILED_PRECONDITION,
            "",
        ),
        (
            client.stub.AskPreference,
            pb.AskPreferenceRequest(part=PLATE_B, model=pb.ModelSource(ref="nope")),
            grpc.StatusCode.NOT_FOUND,
            "",
        ),
        (
            client.stub.AskPreference,
            pb.AskPreferenceRequest(part=PLATE_B, model=MODEL, orders=6),
            grpc.StatusCode.INVALID_ARGUMENT,
            "orders",
        ),
    ]
    for call, request, code, field in cases:
        with pytest.raises(grpc.RpcError) as caught:
            call(request, timeout=60)
        assert caught.value.code() == code, caught.value.details()
        if field:
            assert field in [f for f, _ in field_violations(caught.value)]


def test_train_learns_from_preferences_alone(tmp_path, monkeypatch, feedback_store):
    """A part nobody demonstrated, six answers about it: Train's job fits a reward on them."""
    import json

    from service.grpc.storejobs import train
    from service.store.preferences import ingest_preferences

    db = f"sqlite:///{feedback_store}"  # read only: plate-b as stored
    tasks = _tasks(db, "plate-b")
    part = tmp_path / "plate-b.yaml"
    store = open_store(db)
    try:
        part.write_text(json.dumps(get_part(store, "plate-b").model_dump(mode="json")))
    finally:
        store.close()
    lines = []
    for k in range(6):  # the file's order preferred to a rotation of it
        turned = tasks[k + 1 :] + tasks[: k + 1]
        record = {"part": "plate-b", "orders": [tasks, turned], "preferred": 0, "reviewer": "ada"}
        lines.append(json.dumps({**record, "recorded_at": f"2026-12-16T10:0{k}:00Z"}))
    answers = tmp_path / "answers.jsonl"
    answers.write_text("\n".join(lines) + "\n")
    monkeypatch.setenv("CELLSEQ_DB", f"sqlite:///{tmp_path / 'judged.db'}")
    store = open_store(None)
    try:
        assert ingest_preferences(store, answers, [part]).stored == 6
    finally:
        store.close()
    events: list[str] = []
    request = pb.TrainRequest(name="judged", features=["travel", "axis_sweep"])
    reply = pb.TrainResponse.FromString(
        train(
            request.SerializeToString(),
            None,
            lambda e: events.append(pb.Progress.FromString(e).message),
        )
    )
    assert events[0] == "0 demos and 6 preferences of 1 parts"
    assert reply.model.ref == "judged@1" and set(reply.weights) == {"travel", "axis_sweep"}
