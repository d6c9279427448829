"""Preferences in the store: `cellseq prefer` (all or nothing, idempotent), training on them,
`cellseq propose` and `cellseq ask` against stored parts and models."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sqlalchemy as sa
from storetest import PLATES, demo_lines, plates, sample_orders, write_jsonl
from typer.testing import CliRunner

from sequencing.questions import MAX_RANKED
from service.cli.app import app
from service.store import load_training_data, open_store
from service.store.preferences import add_preference, load_preferences

runner = CliRunner()
PLATE_A, PLATE_B = PLATES[0], PLATES[1]


def cellseq(*args: str | Path):
    return runner.invoke(app, [str(a) for a in args])


def preference_lines(count: int, part_index: int = 1) -> list[dict]:
    """`count` pairs of distinct sampled orders of a plate, the first preferred."""
    part = plates(part_index + 1)[part_index]
    orders = sample_orders(part, 2 * count, seed=7)
    return [
        {
            "part": part.id,
            "orders": [orders[2 * k], orders[2 * k + 1]],
            "preferred": 0,
            "reviewer": "eng-1",
            "recorded_at": f"2026-12-16T10:{k:02d}:00Z",
            "comment": "big holes first" if k == 0 else None,
        }
        for k in range(count)
        if orders[2 * k] != orders[2 * k + 1]
    ]


def stored_count(url: str) -> int:
    engine = sa.create_engine(url)
    with engine.connect() as conn:
        count = conn.execute(sa.text("SELECT count(*) FROM preferences")).scalar_one()
    engine.dispose()
    return count


def test_prefer_stores_each_preference_once(db_url: str, tmp_path: Path) -> None:
    lines = [{k: v for k, v in r.items() if v is not None} for r in preference_lines(5)]
    path = write_jsonl(tmp_path / "answers.jsonl", lines)
    first = cellseq("prefer", path, "--part", PLATE_B, "--db", db_url, "--json")
    assert first.exit_code == 0, first.output
    assert json.loads(first.stdout)["stored"] == len(lines)
    again = cellseq("prefer", path, "--db", db_url, "--json")
    assert again.exit_code == 0, again.output
    report = json.loads(again.stdout)
    assert report["stored"] == 0 and report["duplicates"] == len(lines)
    stored = load_preferences(open_store(db_url), ["plate-b"])
    assert len(stored) == len(lines) and stored[0].comment == "big holes first"
    assert stored[0].orders == lines[0]["orders"] and stored[0].ranking == [0]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r["orders"][1].__setitem__(0, "x"), "orders[1][0]: unknown task id 'x'"),
        (lambda r: r["orders"][0].pop(), "orders[0]: missing 1 of"),
        (lambda r: r["orders"].__setitem__(1, r["orders"][0][:]), "orders[1]: the same order as"),
        (lambda r: r.__setitem__("part", "plate-zz"), "part: unknown part 'plate-zz'"),
        (lambda r: r.__setitem__("preferred", 2), "preferred: indices must lie in 0..1"),
        (lambda r: r.__setitem__("ranking", [0]), "preferred: give exactly one of 'preferred'"),
        (lambda r: r.pop("reviewer"), "reviewer: missing"),
        (lambda r: r.__setitem__("reviewer", "e" * 201), "reviewer: 201 characters; at most 200"),
    ],
    ids=["unknown-task", "not-a-permutation", "self-comparison", "unknown-part", "index", "both",
         "reviewer", "long-reviewer"],
)  # fmt: skip
def test_a_bad_preference_stores_nothing_and_names_the_field(
    sqlite_url: str, tmp_path: Path, change, message: str
) -> None:
    lines = [{k: v for k, v in r.items() if v is not None} for r in preference_lines(3)]
    change(lines[2])
    path = write_jsonl(tmp_path / "answers.jsonl", lines)
    result = cellseq("prefer", path, "--part", PLATE_B, "--db", sqlite_url)
    assert result.exit_code == 2
    assert f"answers.jsonl:3: {message}" in result.stderr, result.stderr
    store = open_store(sqlite_url)
    assert load_preferences(store) == []  # all or nothing: the good lines are not stored
    refused = r"unknown task|missing|same order|unknown part|indices|exactly|at most"
    with pytest.raises(Exception, match=refused):
        add_preference(store, lines[2] | {"part": lines[2]["part"]}, "test")


def test_training_from_the_store_uses_preferences_even_without_demos(
    sqlite_url: str, tmp_path: Path
) -> None:
    demos = write_jsonl(tmp_path / "demos.jsonl", demo_lines(plates(1), 3))  # plate-a only
    assert cellseq("ingest", demos, "--part", PLATE_A, "--db", sqlite_url).exit_code == 0
    answers = [{k: v for k, v in r.items() if v is not None} for r in preference_lines(6)]
    path = write_jsonl(tmp_path / "answers.jsonl", answers)
    assert cellseq("prefer", path, "--part", PLATE_B, "--db", sqlite_url).exit_code == 0
    data = load_training_data(open_store(sqlite_url))
    assert {ts.part_id for ts in data.tasksets} == {"plate-a", "plate-b"}
    assert data.summary["preferences"] == len(answers) and len(data.preferences) == len(answers)
    result = cellseq(
        "train", "--db", sqlite_url, "--name", "plates", "--features", "travel,tool_change",
        "--no-cv", "--json",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["preferences"]["count"] == len(answers) and report["stored"] == "plates@1"
    proposed = cellseq("propose", "--part", "plate-b", "--model", "plates", "--db", sqlite_url,
                       "-k", "3", "--json")  # fmt: skip
    assert proposed.exit_code == 0, proposed.output
    orders = json.loads(proposed.stdout)["orders"]
    assert len(orders) == 3 and len({tuple(o["order"]) for o in orders}) == 3
    assert set(orders[0]["contributions"]) <= {"travel", "tool_change"}
    asked = cellseq("ask", "--part", "plate-b", "--model", "plates", "--db", sqlite_url, "--json")
    assert asked.exit_code == 0, asked.output
    question = json.loads(asked.stdout)
    assert question["strategy"] == "active" and len(question["orders"]) == 2
    assert 0 <= question["information"] <= 0.6932  # at most ln 2 nats for a yes/no answer
    ranked = cellseq("ask", "--part", "plate-b", "--model", "plates", "--db", sqlite_url,
                     "--orders", "3", "--json")  # fmt: skip
    assert ranked.exit_code == 0, ranked.output
    question = json.loads(ranked.stdout)
    assert len({tuple(o["order"]) for o in question["orders"]}) == 3
    assert 0 <= question["information"] <= 1.7918  # at most ln 3! nats for a ranking of three
    shown = cellseq("ask", "--part", "plate-b", "--model", "plates", "--db", sqlite_url,
                    "--orders", "3")  # fmt: skip
    assert shown.exit_code == 0 and "rank these 3 orders, best first" in shown.stdout


def test_ask_takes_as_many_orders_as_a_ranking_question_can_have(tmp_path: Path) -> None:
    """The CLI's bound is written out (importing the questions would load torch at start-up):
    it must stay the questions' own."""
    store = tmp_path / "absent.db"
    asked = {k: cellseq("ask", "--part", "p", "--model", "m", "--orders", k, "--db", store)
             for k in (MAX_RANKED, MAX_RANKED + 1)}  # fmt: skip
    assert "no store at" in asked[MAX_RANKED].output  # past the option's check
    assert asked[MAX_RANKED + 1].exit_code == 2 and "'--orders'" in asked[MAX_RANKED + 1].output
