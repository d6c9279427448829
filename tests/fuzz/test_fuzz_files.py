"""Every file parser, fed broken documents: each returns its result or raises its documented
error (whose message names the file), never anything else, and within its stated time.

The documented errors are what the CLI turns into exit 2 with ``FILE:LINE: field: ...``:
CellError for cell and part files, FileError for demo and preference files, ModelFileError
for model files, PlanFileError for plans. ``make fuzz`` runs 10,000 cases of each parser and 500
plan replays (docs/benchmarks/fuzz.md); the default run a derandomized few.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from fuzzdocs import MOLD_A, PLATE_A
from hypothesis import given
from hypothesis import strategies as st
from mutations import fuzz_settings, json_documents, yaml_documents

from robots.cell import CellError, load_cell, load_part
from robots.issues import FileError
from robots.robot import load_robot
from robots.validation import validate_plan
from sequencing.model import Model, ModelFileError
from service.planning.planfile import PlanFileError, plan_segments, read_plan
from service.store.db import open_store
from service.store.ingest import ingest
from service.store.preferences import ingest_preferences

PARSE_SECONDS = 2.0  # stated CPU bound for reading any one document (they take milliseconds)
REPLAY_SECONDS = 10.0  # stated CPU bound for replaying the small cell's plan (about 1 s)
DEMOS = PLATE_A.parents[2] / "demos" / "plates.jsonl"


def _within(began: float, bound: float) -> None:
    """CPU seconds, not wall time: the machine is shared, and what is bounded is the work."""
    took = time.process_time() - began
    assert took < bound, f"took {took:.2f} CPU s, stated bound {bound} s"


@pytest.fixture(scope="module")
def plate_doc() -> dict:
    return yaml.safe_load(PLATE_A.read_text())


@pytest.fixture(scope="module")
def mold_doc() -> dict:
    return yaml.safe_load(MOLD_A.read_text())


@given(data=st.data())
@fuzz_settings(short=40)
def test_cell_files(data, small_cell_doc, work_dir) -> None:
    path = work_dir / "cell.yaml"
    path.write_text(data.draw(yaml_documents(small_cell_doc)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        load_robot(load_cell(path))  # what `cellseq check` and `plan` do first
    except CellError as e:
        assert str(e).startswith(("cell.yaml", str(path))), str(e)
    _within(began, PARSE_SECONDS)


@pytest.mark.parametrize("which", ["plate", "mold"])
@given(data=st.data())
@fuzz_settings(short=30)
def test_part_files(which, data, plate_doc, mold_doc, work_dir) -> None:
    path = work_dir / f"{which}.yaml"
    doc = plate_doc if which == "plate" else mold_doc
    path.write_text(data.draw(yaml_documents(doc)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        load_part(path)
    except CellError as e:
        assert str(e).startswith((path.name, str(path))), str(e)
    _within(began, PARSE_SECONDS)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    store = open_store(f"sqlite:///{tmp_path_factory.mktemp('store') / 'store.db'}")
    yield store
    store.close()


@pytest.fixture(scope="module")
def demo_lines() -> list[dict]:
    return [json.loads(line) for line in DEMOS.read_text().splitlines()[:3]]


@given(data=st.data())
@fuzz_settings(short=40)
def test_demo_jsonl(data, demo_lines, store, work_dir) -> None:
    _ingest_dry(store, _fuzzed_jsonl(data, demo_lines, work_dir / "demos.jsonl"))


@given(data=st.data())
@fuzz_settings(short=40)
def test_demo_csv(data, demo_lines, store, work_dir) -> None:
    path = work_dir / "demos.csv"
    path.write_text(data.draw(st.just(_csv(demo_lines)).flatmap(_mutated_csv)), errors="replace")
    _ingest_dry(store, path)


@pytest.fixture(scope="module")
def preference_lines() -> list[dict]:
    """Three answers about plate-b over its demonstrated orders: a pick, a ranking of three
    with a comment, and a pick with provenance."""
    seqs = [json.loads(line)["sequence"] for line in DEMOS.read_text().splitlines()[:3]]
    base = {"part": "plate-b", "reviewer": "eng-1"}
    return [
        base | {"orders": seqs[:2], "preferred": 1, "recorded_at": "2026-12-16T10:00:00Z"},
        base
        | {
            "orders": seqs,
            "ranking": [2, 0],
            "comment": "big holes first",
            "recorded_at": "2026-12-16T10:01:00+01:00",
        },
        base
        | {"orders": seqs[1:], "preferred": 0, "recorded_at": "2026-12-16T10:02:00Z"}
        | {"meta": {"page": "review", "seed": 3}},
    ]


def test_the_preference_document_fuzzed_is_valid(preference_lines, store, work_dir) -> None:
    path = work_dir / "answers.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in preference_lines), encoding="utf-8")
    report = ingest_preferences(store, path, [PLATE_A.parent / "plate-b.yaml"], dry_run=True)
    assert (report.valid, report.stored) == (3, 0)


@given(data=st.data())
@fuzz_settings(short=40)
def test_preference_jsonl(data, preference_lines, store, work_dir) -> None:
    path = _fuzzed_jsonl(data, preference_lines, work_dir / "answers.jsonl")
    _ingest_dry(store, path, ingest_preferences)


def _fuzzed_jsonl(data, records: list[dict], path: Path) -> Path:
    """The records, mutated, written as JSONL at `path`."""
    lines = data.draw(json_documents(records).map(_as_lines))
    path.write_text(lines, encoding="utf-8", errors="replace")
    return path


def _ingest_dry(store, path: Path, read: Callable = ingest) -> None:
    """A dry-run ingest (demos, or `ingest_preferences`) against plate-b: its report or a
    FileError naming the file, within the stated time."""
    began = time.process_time()
    try:
        read(store, path, [PLATE_A.parent / "plate-b.yaml"], dry_run=True)
    except FileError as e:
        assert str(e).startswith((path.name, str(path), "plate-b.yaml")), str(e)
    _within(began, PARSE_SECONDS)


def _as_lines(text: str) -> str:
    """A mutated list of records as JSONL: one line per item where it is still a list."""
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return text
    if isinstance(value, list):
        return "\n".join(_dumps(v) for v in value) + "\n"
    return text


def _dumps(value) -> str:
    try:
        return json.dumps(value)
    except (ValueError, RecursionError):
        return "[" * 3000


def _csv(records: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["part", "sequence", "demonstrator", "recorded_at", "simulated"])
    for r in records:
        seq = ";".join(r["sequence"])
        writer.writerow([r["part"], seq, r["demonstrator"], r["recorded_at"], r["simulated"]])
    return out.getvalue()


def _mutated_csv(text: str) -> st.SearchStrategy[str]:
    from mutations import mutated_text

    return mutated_text(text)


@pytest.fixture(scope="module")
def model_doc() -> dict:
    from sequencing.simulate.synthetic import HIDDEN_WEIGHTS

    return Model.linear(HIDDEN_WEIGHTS).to_dict()


@given(data=st.data())
@fuzz_settings(short=40)
def test_model_files(data, model_doc, work_dir) -> None:
    from service.learning.training import load_model

    path = work_dir / "model.json"
    path.write_text(data.draw(json_documents(model_doc)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        load_model(path)
    except (FileError, ModelFileError) as e:
        assert str(path) in str(e) or path.name in str(e), str(e)
    _within(began, PARSE_SECONDS)


@given(data=st.data())
@fuzz_settings(short=40)
def test_plan_files(data, small_plan_doc, small_cell, small_robot, work_dir) -> None:
    """Read and fitted to the cell: what `cellseq validate` does before the replay."""
    path = work_dir / "plan.json"
    path.write_text(data.draw(json_documents(small_plan_doc)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        plan_segments(read_plan(path), small_robot, small_cell, path.name)
    except PlanFileError as e:
        assert str(e).startswith((path.name, str(path))), str(e)
    _within(began, PARSE_SECONDS)


@given(data=st.data())
@fuzz_settings(short=10, long_share=0.05)
def test_plan_replays(data, small_plan_doc, small_cell, small_robot, work_dir) -> None:
    """Read, fitted and replayed, as `cellseq validate` does: fewer cases in the long run,
    since a plan that reads is replayed for about a second."""
    path = work_dir / "replayed.json"
    path.write_text(data.draw(json_documents(small_plan_doc)), encoding="utf-8", errors="replace")
    began = time.process_time()
    try:
        record = read_plan(path)
        segments = plan_segments(record, small_robot, small_cell, path.name)
    except PlanFileError:
        return
    validate_plan(small_robot, small_cell, segments, order=record.order)
    _within(began, REPLAY_SECONDS)
