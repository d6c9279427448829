"""Corrections count (issue 27, item 3): `cellseq correct` stores an engineer's corrected
order as a demo of the part with the reviewer and what it corrected, validated as a demo is;
and an answer weighs enough against 180 demos that the refitted model prefers the chosen
order on the pair it compared."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sqlalchemy as sa
import yaml
from storetest import write_jsonl
from typer.testing import CliRunner

from sequencing import TrainConfig
from sequencing.proposals import propose, returns
from service.cli.app import app
from service.learning.feedback import (
    answer,
    answered_orders,
    correct,
    question_json,
    updated_model,
)
from service.learning.training import train_model
from service.store import load_training_data, open_store
from service.store.corrections import load_corrections
from service.store.ingest import ingest
from service.tasksets import part_taskset

CELLS = Path(__file__).resolve().parents[2] / "robots" / "cells"
TASKS = 10  # each plate cut to its first 10 tasks: a 10-task exact lattice refits in seconds
runner = CliRunner()


def cellseq(*args: str | Path):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def plates_store(tmp_path_factory) -> tuple[Path, Path]:
    """(a store of every shipped plate cut to 10 tasks with all 180 shipped demos, each as
    its order of those tasks, and a model trained on them; the cut part files' folder)."""
    folder = tmp_path_factory.mktemp("plates")
    kept: dict[str, list[str]] = {}
    for path in sorted((CELLS / "parts" / "plates").glob("*.yaml")):
        doc = yaml.safe_load(path.read_text())
        tasks = doc["tasks"][:TASKS]
        kept[doc["id"]] = [t["id"] for t in tasks]
        for t in tasks:
            for relation in ("neighbors", "after"):
                t[relation] = [n for n in t.get(relation, []) if n in kept[doc["id"]]]
        (folder / path.name).write_text(yaml.safe_dump({**doc, "tasks": tasks}))
    lines = [json.loads(x) for x in (CELLS / "demos" / "plates.jsonl").read_text().splitlines()]
    demos = [{**d, "sequence": [t for t in d["sequence"] if t in kept[d["part"]]]} for d in lines]
    write_jsonl(folder / "demos.jsonl", demos)
    path = folder / "cellseq.db"
    store = open_store(f"sqlite:///{path}")
    try:
        ingest(store, folder / "demos.jsonl", [folder])
        data = load_training_data(store)
        assert data.summary["demos"] == 180
        model = train_model(data, TrainConfig(), False)
        model.save(folder / "plates.model.json")
    finally:
        store.close()
    return path, folder


@pytest.fixture
def store_copy(plates_store, tmp_path):
    import shutil

    path = tmp_path / "cellseq.db"
    shutil.copy(plates_store[0], path)
    store = open_store(f"sqlite:///{path}")
    yield store, plates_store[1]
    store.close()


def _model(folder: Path):
    from sequencing import Model

    return Model.load(folder / "plates.model.json")


def _returns(model, part, orders: list[list[str]]) -> np.ndarray:
    ts = part_taskset(part)
    return returns(model, model.compile(ts), np.stack([ts.index_of(o) for o in orders]))[0]


def test_one_answer_against_180_demos_makes_the_refit_prefer_the_chosen_order(store_copy):
    """The engineer prefers the worst of the part's six proposals to the best: the refit
    turns the model round on that pair (a preference worth 8 demos among 180 once moved the
    review page's 67 % for the best to 68 %), the reward's fit and the step model's both
    honour it; and the next question is not the pair just answered."""
    from service.store import get_part

    store, folder = store_copy
    model, part = _model(folder), get_part(store, "plate-b")
    offered = propose(model, part_taskset(part), k=6)
    ids = [[part.tasks[i].id for i in p.order] for p in (offered[0], offered[-1])]
    before = _returns(model, part, ids)
    assert before[0] > before[1]
    new, _ = answer(store, "plate-b", ids, [1], "ada", None, "test")
    assert new
    refitted = updated_model(model, store)
    after = _returns(refitted, part, ids)
    assert after[1] > after[0], (before, after)
    record = refitted.training["preferences"]
    assert record["honoured"] == {"factors": 1, "decidable": 1}
    kept = refitted.training["decoding"]["refit"]["preference_weight"]
    (fit,) = [e for e in record["escalation"] if e["weight"] == kept]
    assert fit["step_model"] == {"honoured": 1, "decidable": 1}
    following = question_json(refitted, part, answered=answered_orders(store, "plate-b"))
    assert {tuple(o["order"]) for o in following["orders"]} != {tuple(o) for o in ids}


def _answer_questions(store, model, count: int) -> None:
    """`count` answers, round the parts: each the part's next question (not one answered
    before), the second order preferred."""
    from service.store import get_part

    for k in range(count):
        part_id = ("plate-b", "plate-h", "plate-c", "plate-d")[k % 4]
        part = get_part(store, part_id)
        asked = question_json(model, part, answered=answered_orders(store, part_id), seed=k)
        answer(store, part_id, [o["order"] for o in asked["orders"]], [1], "ada", None, "test")


def test_a_refit_keeps_the_start_model_and_the_history_weights(store_copy):
    """The family training chose survives an answer: its policy, its start model and the
    step model's history weights, with the answered part's offset fitted so that the step
    model honours the answer;
    with the answer worth nothing the refit orders every part as the model did."""
    from sequencing import sequence_part
    from sequencing.refit import update

    store, folder = store_copy
    model = _model(folder)
    trained = model.training["decoding"]
    history = sorted(set(trained["step_weights"]) - set(model.spec.layout))
    assert trained["start"] and history  # what the refit must keep
    _answer_questions(store, model, 1)
    refitted = updated_model(model, store)
    decoding = refitted.training["decoding"]
    assert decoding["policy"] == trained["policy"] and decoding["start"] == trained["start"]
    assert sorted(set(decoding["step_weights"]) - set(refitted.spec.layout)) == history
    # the shared weights stay the demos' fit; the answer moves its own part's offset only
    assert decoding["step_weights"] == trained["step_weights"]
    (answered,) = decoding["step_offsets"]
    assert answered == "plate-b" and any(decoding["step_offsets"][answered]["weights"].values())
    kept = decoding["refit"]["preference_weight"]  # the step model's fit kept
    (fit,) = [
        e
        for e in refitted.training["preferences"]["escalation"]
        if (e["weight"], e["fit"]) == (kept, "step model")
    ]
    assert fit["step_model"] == {"honoured": 1, "decidable": 1}
    data = load_training_data(store)
    alone = update(
        model, data.tasksets, data.demos, data.preferences, TrainConfig(preference_weight=0.0)
    )
    for ts in data.tasksets:
        before, after = (sequence_part(m, ts).orders[0].order for m in (model, alone))
        assert np.array_equal(before, after), ts.part_id


def test_a_refit_after_ten_answers_costs_about_what_one_does(store_copy, monkeypatch):
    """The refit's slowness (issue 27, item 3): each step of the weight escalation was a
    MaxEnt training run, and a cross-validated weight of 0 was raised for ever. Now a step
    family's refit runs no MaxEnt at all (its reward is the step model's fit, `refit`), and
    from the model refitted at nine answers the tenth costs at most five seconds of CPU
    time (3.0 s measured at load 10, where a one-answer refit took 0.45 s: the ten answers'
    weight is cross-validated, one answer's is not). CPU time, not wall: it counts this
    process alone, whatever else the machine runs."""
    import time

    from sequencing import refit

    store, folder = store_copy
    model = _model(folder)
    _answer_questions(store, model, 10)
    data = load_training_data(store)

    def timed(start, count):
        t = time.process_time()
        out = refit.update(start, data.tasksets, data.demos, data.preferences[:count])
        return out, time.process_time() - t

    # first, untimed: the first refit in a process imports what the fits use
    nine, _ = timed(model, 9)
    fits = []
    real = refit.train
    monkeypatch.setattr(refit, "train", lambda *a, **k: fits.append(k) or real(*a, **k))
    ten, cost = timed(nine, 10)
    assert not fits, fits
    assert cost <= 5.0, cost
    record = ten.training["preferences"]
    assert record["count"] == 10 and record["honoured"]["factors"] >= 1
    raised = [e["weight"] for e in record["escalation"]]
    assert raised == sorted(set(raised))  # each fit of the escalation at a higher weight


def test_a_correction_is_a_demo_with_its_reviewer_and_what_it_corrected(store_copy, tmp_path):
    store, folder = store_copy
    db = store.url
    proposed = json.loads((folder / "demos.jsonl").read_text().splitlines()[0])["sequence"]
    fixed = [*proposed[1:], proposed[0]]
    line = {
        "part": "plate-b",
        "sequence": fixed,
        "reviewer": "ada",
        "recorded_at": "2026-12-23T10:00:00Z",
        "corrects": {"order": proposed, "model": "plates@1"},
        "comment": "start at the datum",
    }
    path = write_jsonl(tmp_path / "corrections.jsonl", [line])
    first = cellseq("correct", path, "--db", db, "--json")
    assert first.exit_code == 0, first.output
    assert json.loads(first.stdout)["stored"] == 1
    again = cellseq("correct", path, "--db", db, "--json")
    assert again.exit_code == 0 and json.loads(again.stdout)["duplicates"] == 1
    (stored,) = load_corrections(store, ["plate-b"])
    assert (stored.sequence, stored.proposed, stored.model) == (fixed, proposed, "plates@1")
    assert (stored.reviewer, stored.comment) == ("ada", "start at the datum")
    data = load_training_data(store)
    assert data.summary["demos"] == 181 and data.summary["corrections"] == 1
    assert data.summary["demonstrators"]["ada"] == 1
    (implied,) = data.preferences  # the corrected order over the proposed one
    ts = next(t for t in data.tasksets if t.part_id == "plate-b")
    assert implied.orders == (tuple(ts.index_of(fixed)), tuple(ts.index_of(proposed)))
    assert implied.ranking == (0,)
    assert answered_orders(store, "plate-b") == [[fixed, proposed]]


def test_a_bad_correction_names_file_line_and_field_and_stores_nothing(store_copy, tmp_path):
    store, folder = store_copy
    proposed = json.loads((folder / "demos.jsonl").read_text().splitlines()[0])["sequence"]
    good = {
        "part": "plate-b",
        "sequence": [*proposed[1:], proposed[0]],
        "reviewer": "ada",
        "recorded_at": "2026-12-23T10:00:00Z",
        "corrects": {"order": proposed},
    }
    bad = [
        good,
        {**good, "sequence": [*proposed[:-1], "x9"]},
        {**good, "sequence": proposed[1:]},
        {**good, "sequence": proposed},
        {**good, "part": "plate-z"},
        {**good, "reviewer": ""},
        {**good, "corrects": {"order": [*proposed, proposed[0]], "by": "me"}},
        {k: v for k, v in good.items() if k != "corrects"},
    ]
    path = write_jsonl(tmp_path / "corrections.jsonl", bad)
    result = cellseq("correct", path, "--db", store.url)
    assert result.exit_code == 2
    expected = [
        f"{path}:2: sequence[9]: unknown task id 'x9' for part 'plate-b'",
        f"{path}:3: sequence: missing 1 of 10 tasks",
        f"{path}:4: sequence: the same order as corrects.order",
        f"{path}:5: part: unknown part 'plate-z'",
        f"{path}:6: reviewer: expected a non-empty string",
        f"{path}:7: corrects.by: unknown field",
        f"{path}:7: corrects.order[10]: task '{proposed[0]}' repeated",
        f"{path}:8: corrects: missing",
    ]
    for message in expected:
        assert message in result.stderr, (message, result.stderr)
    assert f"{path}:1:" not in result.stderr
    assert load_corrections(store) == []
    engine = sa.create_engine(store.url)
    with engine.connect() as conn:
        assert conn.execute(sa.text("SELECT count(*) FROM demos")).scalar_one() == 180
    engine.dispose()


def test_a_correction_through_the_service_is_stored_once(store_copy):
    from datetime import UTC, datetime

    store, folder = store_copy
    proposed = json.loads((folder / "demos.jsonl").read_text().splitlines()[0])["sequence"]
    fixed = list(reversed(proposed))
    when = datetime(2026, 12, 23, 10, tzinfo=UTC)
    first = correct(store, "plate-b", fixed, proposed, "plates@1", "ada", None, "test", when)
    again = correct(store, "plate-b", fixed, proposed, "plates@1", "ada", None, "test", when)
    assert first[0] and not again[0] and first[1] == again[1]
    assert len(load_corrections(store)) == 1
