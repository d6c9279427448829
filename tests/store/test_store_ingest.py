"""cellseq ingest against a real SQLite file and a real PostgreSQL server."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import sqlalchemy as sa
from storetest import PLATES, counts, demo_lines, plates, write_csv, write_jsonl
from typer.testing import CliRunner

from service.cli.app import app
from service.store import get_part, open_store

runner = CliRunner()
PLATE_A, PLATE_B, PLATE_H = PLATES[0], PLATES[1], PLATES[7]  # plate-a and -h have precedence


def cellseq(*args: str | Path):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def records() -> list[dict]:
    return demo_lines(plates(2), 6)  # plate-a, plate-b; two demonstrators


def test_ingest_stores_every_demo_once(db_url: str, tmp_path: Path, records: list[dict]):
    demos = write_jsonl(tmp_path / "demos.jsonl", records)
    first = cellseq("ingest", demos, "--part", PLATE_A, "--part", PLATE_B, "--db", db_url, "--json")
    assert first.exit_code == 0, first.output
    report = json.loads(first.stdout)
    assert report["stored"] == 12 and report["parts_added"] == ["plate-a", "plate-b"]
    assert counts(db_url)["demos"] == 12
    again = cellseq("ingest", demos, "--db", db_url, "--json")  # parts now come from the store
    assert again.exit_code == 0, again.output
    report = json.loads(again.stdout)
    assert report["stored"] == 0 and report["duplicates"] == {"in_file": 0, "in_store": 12}
    assert counts(db_url) == {"parts": 2, "demos": 12, "models": 0, "plans": 0}


def test_part_folder_and_shipped_demo_sets(sqlite_url: str):
    shipped = PLATE_A.parents[2] / "demos" / "plates.jsonl"
    if not shipped.exists():
        pytest.skip(f"no shipped demo set at {shipped}")
    result = cellseq("ingest", shipped, "--part", PLATE_A.parent, "--db", sqlite_url, "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["stored"] == report["records"] > 0 and len(report["parts_added"]) == 10


def test_csv_is_the_same_demos_as_jsonl(sqlite_url: str, tmp_path: Path, records: list[dict]):
    write_jsonl(tmp_path / "d.jsonl", records)
    csv = write_csv(tmp_path / "d.csv", records[:8] + records[:2])
    result = cellseq("ingest", csv, "--part", PLATE_A, "--part", PLATE_B, "--db", sqlite_url)
    assert result.exit_code == 0, result.output
    assert "stored 8 new, 2 duplicates (2 repeated in the file" in result.stdout
    result = cellseq("ingest", tmp_path / "d.jsonl", "--db", sqlite_url, "--json")
    assert json.loads(result.stdout)["stored"] == 4  # the 8 from the CSV are the same demos
    assert counts(sqlite_url)["demos"] == 12


def _mutate(kind: str, r: dict) -> dict | str:
    """One bad line of each class a user can produce."""
    seq = list(r["sequence"])
    if kind == "unknown part":
        return {**r, "part": "plate-zz"}
    if kind == "unknown task":
        return {**r, "sequence": [*seq[:-1], "h99"]}
    if kind == "repeated task":
        return {**r, "sequence": [*seq, seq[0]]}
    if kind == "missing tasks":
        return {**r, "sequence": seq[:-2]}
    if kind == "wrong type":
        return {**r, "recorded_at": 20261102}
    if kind == "no time zone":
        return {**r, "recorded_at": "2026-11-02T10:00:00"}
    if kind == "not a list":
        return {**r, "sequence": " ".join(seq)}
    if kind == "unknown field":
        return {**r, "operator": "op-1"}
    if kind == "control character":
        return {**r, "demonstrator": "op\u001f1"}
    if kind == "long name":
        return {**r, "demonstrator": "o" * 201}
    if kind == "missing field":
        return {k: v for k, v in r.items() if k != "demonstrator"}
    if kind == "malformed JSON":
        return json.dumps(r)[:-5]
    raise AssertionError(kind)


BAD = {
    "unknown part": "bad.jsonl:2: part: unknown part 'plate-zz': neither stored nor among the "
    "part files given",
    "unknown task": "bad.jsonl:2: sequence[23]: unknown task id 'h99' for part 'plate-a'",
    "repeated task": "bad.jsonl:2: sequence[24]: task '{first}' repeated (first at sequence[0])",
    "missing tasks": "bad.jsonl:2: sequence: missing 2 of 24 tasks: ",
    "wrong type": "bad.jsonl:2: recorded_at: expected an ISO-8601 time with a time zone (e.g. "
    "2026-11-02T10:00:00Z), got 20261102",
    "no time zone": "bad.jsonl:2: recorded_at: expected an ISO-8601 time with a time zone",
    "not a list": "bad.jsonl:2: sequence: expected a list of task ids, got '",
    "unknown field": "bad.jsonl:2: operator: unknown field",
    "missing field": "bad.jsonl:2: demonstrator: missing",
    "control character": "bad.jsonl:2: demonstrator: must not contain control characters",
    "long name": "bad.jsonl:2: demonstrator: 201 characters; at most 200",
    "malformed JSON": "bad.jsonl:2: not valid JSON: ",
}


@pytest.mark.parametrize("kind", list(BAD))
def test_each_bad_line_is_reported_and_nothing_is_stored(
    kind: str, sqlite_url: str, tmp_path: Path, records: list[dict]
):
    bad = _mutate(kind, records[1])
    lines = [json.dumps(records[0]), bad if isinstance(bad, str) else json.dumps(bad)]
    lines += [json.dumps(r) for r in records[2:6]]
    path = tmp_path / "bad.jsonl"
    path.write_text("\n".join(lines) + "\n")
    result = cellseq("ingest", path, "--part", PLATE_A, "--db", sqlite_url)
    assert result.exit_code == 2
    expected = BAD[kind].format(first=records[1]["sequence"][0])
    errors = result.stderr.splitlines()
    assert errors[0].startswith(str(tmp_path / expected)), result.stderr
    assert all(e.startswith(f"{path}:2: ") for e in errors)  # the good lines are not blamed
    assert counts(sqlite_url) == {"parts": 0, "demos": 0, "models": 0, "plans": 0}


def test_precedence_violation_names_both_tasks(db_url: str, tmp_path: Path):
    part = plates(8)[7]  # plate-h: 8 mm holes after the 5 mm tack holes
    record = demo_lines([part], 1)[0]
    seq = record["sequence"]
    late = next(t.id for t in part.tasks if t.after)
    before = next(t for t in part.tasks if t.id == late).after[0]
    i, j = seq.index(before), seq.index(late)
    seq[i], seq[j] = seq[j], seq[i]  # `late` now comes before `before`
    path = write_jsonl(tmp_path / "prec.jsonl", [record])
    result = cellseq("ingest", path, "--part", PLATE_H, "--db", db_url)
    assert result.exit_code == 2
    assert f"prec.jsonl:1: sequence[{j}]: task {before!r} must come before" in result.stderr
    assert f"{late!r} (sequence[{i}]): precedence of part 'plate-h'" in result.stderr
    assert counts(db_url)["demos"] == 0


def test_csv_problems(sqlite_url: str, tmp_path: Path, records: list[dict]):
    path = write_csv(tmp_path / "d.csv", records[:3])
    text = path.read_text().splitlines()
    text[2] = text[2] + ",extra"
    path.write_text("\n".join(text) + '\nplate-a,op-1,"2026-11-02T10:00:00Z,h01\n')
    result = cellseq("ingest", path, "--part", PLATE_A, "--db", sqlite_url)
    assert result.exit_code == 2
    assert f"{path}:3: expected 4 fields (part,demonstrator,recorded_at,sequence), got 5" in (
        result.stderr
    )
    assert f"{path}:5: malformed CSV" in result.stderr
    header = tmp_path / "h.csv"
    header.write_text("part,who,recorded_at,sequence\n")
    result = cellseq("ingest", header, "--db", sqlite_url)
    assert result.exit_code == 2
    assert f"{header}:1: header: missing column 'demonstrator'; unknown column 'who'" in (
        result.stderr
    )
    assert counts(sqlite_url)["demos"] == 0


def test_skip_invalid_stores_the_good_lines(db_url: str, tmp_path: Path, records: list[dict]):
    lines = [json.dumps(r) for r in records[:6]]
    lines[3] = "[1, 2]"
    path = tmp_path / "some.jsonl"
    path.write_text("\n".join(lines) + "\n")
    result = cellseq("ingest", path, "--part", PLATE_A, "--skip-invalid", "--db", db_url, "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["stored"] == 5 and report["invalid_lines"] == 1
    assert report["errors"] == [f"{path}:4: expected a JSON object, got list"]
    assert counts(db_url)["demos"] == 5


def test_dry_run_and_bad_parts_store_nothing(sqlite_url: str, tmp_path: Path, records: list[dict]):
    demos = write_jsonl(tmp_path / "d.jsonl", records)
    result = cellseq("ingest", demos, "--part", PLATE_A, "--part", PLATE_B, "--dry-run",
                     "--db", sqlite_url, "--json")  # fmt: skip
    assert result.exit_code == 0 and json.loads(result.stdout)["new"] == 12
    assert counts(sqlite_url)["demos"] == 0 and counts(sqlite_url)["parts"] == 0
    broken = tmp_path / "broken.yaml"
    broken.write_text(PLATE_A.read_text().replace("normal: [0.0, 0.0, 1.0]", "normal: [0, 0]", 1))
    result = cellseq("ingest", demos, "--part", broken, "--db", sqlite_url)
    assert result.exit_code == 2 and "broken.yaml:" in result.stderr and "normal" in result.stderr
    assert counts(sqlite_url)["parts"] == 0


def test_a_stored_part_cannot_change(sqlite_url: str, tmp_path: Path, records: list[dict]):
    demos = write_jsonl(tmp_path / "d.jsonl", records[:6])
    assert cellseq("ingest", demos, "--part", PLATE_A, "--db", sqlite_url).exit_code == 0
    moved = tmp_path / "plate-a.yaml"
    text = PLATE_A.read_text()
    moved.write_text(text.replace("diameter: 5.0", "diameter: 5.5", 1))
    assert moved.read_text() != text
    result = cellseq("ingest", demos, "--part", moved, "--db", sqlite_url)
    assert result.exit_code == 2
    assert f"{moved}: tasks: part 'plate-a' is stored with other tasks" in result.stderr


def test_unreadable_input_and_bad_store_url(tmp_path: Path, sqlite_url: str):
    result = cellseq("ingest", tmp_path / "none.jsonl", "--db", sqlite_url)
    missing = tmp_path / "none.jsonl"
    assert result.exit_code == 2 and f"DEMOS: no such file: {missing}" in result.stderr
    wrong = tmp_path / "demos.txt"
    wrong.write_text("{}\n")
    result = cellseq("ingest", wrong, "--db", sqlite_url)
    assert result.exit_code == 2 and "unsupported demo file type '.txt'" in result.stderr
    result = cellseq("ingest", wrong, "--db", "nosuchdb://x")
    assert result.exit_code == 2 and "--db" in result.stderr
    result = cellseq("demos", "coverage", "--db", "postgresql://nobody@127.0.0.1:1/none")
    assert result.exit_code == 1 and "store failure" in result.stderr


def test_demo_and_part_meta_are_stored_and_returned(sqlite_url: str, tmp_path: Path, records):
    meta = {"operator": "op-17", "cell": "B2", "notes": ["second shift"]}
    lines = [{**records[0], "meta": meta}, records[1]]
    part = tmp_path / "plate-a.yaml"
    part.write_text(PLATE_A.read_text() + "meta: {cad_revision: C, source: plate-a.step}\n")
    stored = cellseq(
        "ingest", write_jsonl(tmp_path / "d.jsonl", lines), "--part", part, "--db", sqlite_url
    )
    assert stored.exit_code == 0, stored.output
    engine = sa.create_engine(sqlite_url)
    with engine.connect() as conn:
        kept = [r[0] for r in conn.execute(sa.text("SELECT meta FROM demos ORDER BY id"))]
    assert [json.loads(m) if m else None for m in kept] == [meta, None]
    back = get_part(open_store(sqlite_url, must_exist=True), "plate-a")
    assert back.meta == {"cad_revision": "C", "source": "plate-a.step"}
    bad = cellseq(
        "ingest",
        write_jsonl(tmp_path / "bad.jsonl", [{**records[2], "meta": ["not", "a", "map"]}]),
        "--db",
        sqlite_url,
    )
    assert bad.exit_code == 2 and "bad.jsonl:1: meta: expected a mapping" in bad.output
