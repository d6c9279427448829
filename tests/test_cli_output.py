"""What `cellseq` prints at 80 columns and into a pipe (issue 29, item 7): whole timestamps and
names, no ANSI codes, help re-flowed by paragraph, plural forms."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from robots import EXAMPLE_CELLS as CELLS

CELLSEQ = str(Path(sys.executable).with_name("cellseq"))
LONG_NAME = "plates-with-a-rather-long-name"
FEATURES = ("travel", "tool_change", "frontier_rank:@outline", "rank:diameter")


def cellseq(*args: str) -> subprocess.CompletedProcess:
    """The installed script at 80 columns, its output in pipes."""
    env = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_INTERACTIVE")}
    return subprocess.run(
        [CELLSEQ, *args], capture_output=True, text=True, timeout=300, env={**env, "COLUMNS": "80"}
    )


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """Two versions of a long-named model and a short one."""
    from sequencing import Model
    from service.store import open_store, save_model

    db = str(tmp_path_factory.mktemp("store") / "cellseq.db")
    store = open_store(db)
    model = Model.linear(dict.fromkeys(FEATURES, 1.0))
    for name in (LONG_NAME, LONG_NAME, "plates"):
        save_model(store, model, name)
    store.close()
    return db


def test_models_list_keeps_timestamps_and_names_whole(store: str) -> None:
    listed = cellseq("models", "list", "--db", store)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.splitlines()
    assert all(len(x) <= 80 for x in lines)
    stamps = re.findall(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d", listed.stdout)
    assert len(stamps) == 3 and "…" not in listed.stdout
    for ref in (f"{LONG_NAME}@1", f"{LONG_NAME}@2", "plates@1"):
        assert re.search(rf"^ ?{re.escape(ref)} ", listed.stdout, re.M), listed.stdout
    words = set(re.split(r"[\s,]+", listed.stdout))
    assert set(FEATURES) <= words  # each feature name whole, wrapped between names


def test_check_table_fits_80_columns_without_ansi() -> None:
    checked = cellseq("check", str(CELLS / "ur5-drill-plate.yaml"))
    assert checked.returncode == 0, checked.stderr
    rows = [x for x in checked.stdout.splitlines() if re.match(r"\s+(t|g|c)\d", x)]
    assert len(rows) == 24  # one line a task: nothing wrapped
    assert all(len(x) <= 80 for x in checked.stdout.splitlines())
    assert "\x1b[" not in checked.stdout + checked.stderr


def test_help_is_reflowed_by_paragraph() -> None:
    """The docstring's line breaks are not kept: each paragraph fills the 80 columns."""
    shown = cellseq("plan", "--help")
    assert shown.returncode == 0 and "\x1b[" not in shown.stdout
    lines = shown.stdout.splitlines()
    assert all(len(x) <= 80 for x in lines)
    start = next(k for k, x in enumerate(lines) if x.strip().startswith("Home, each task"))
    end = next(k for k in range(start, len(lines)) if not lines[k].strip())
    paragraph = lines[start:end]
    assert len(paragraph) >= 3 and all(len(x) > 60 for x in paragraph[:-1]), paragraph
    assert "Usage: cellseq check [OPTIONS] {CELL}" in cellseq("check", "--help").stdout


def test_one_of_a_thing_is_said_in_the_singular(tmp_path: Path) -> None:
    """Through the commands that count: ingest, demos coverage, prefer, check."""
    task = {"kind": "drill", "tool": "drill-5", "normal": [0, 0, 1]}
    tasks = [{**task, "id": i, "position": [x, 0, 0]} for i, x in (("a", 0.0), ("b", 0.1))]
    two = tmp_path / "two.yaml"
    two.write_text(json.dumps({"id": "two", "tasks": tasks}))
    one = tmp_path / "one.yaml"
    one.write_text(json.dumps({"id": "one", "tasks": tasks[:1]}))
    when = {"recorded_at": "2026-12-23T10:00:00Z"}
    demo = tmp_path / "demo.jsonl"
    demo.write_text(
        json.dumps({"part": "two", "sequence": ["a", "b"], "demonstrator": "x", **when})
    )
    answer = tmp_path / "answer.jsonl"
    orders = [["a", "b"], ["b", "a"]]
    answer.write_text(
        json.dumps({"part": "two", "orders": orders, "preferred": 0, "reviewer": "x", **when})
    )
    db = str(tmp_path / "cellseq.db")

    def said(*args: str) -> str:
        from typer.testing import CliRunner

        from service.cli.app import app

        done = CliRunner().invoke(app, list(args))
        assert done.exit_code == 0, done.output
        return " ".join(done.stdout.split())

    assert "1 demo read, 1 valid" in said("ingest", str(demo), "--part", str(two), "--db", db)
    again = said("ingest", str(demo), "--db", db)
    assert "stored 0 new, 1 duplicate (0 repeated in the file, 1 stored)" in again
    assert "1 demo of 1 part" in said("demos", "coverage", "--db", db)
    preferred = said("prefer", str(answer), "--db", db)
    assert "1 preference read, 1 valid; stored 1 new, 0 duplicates" in preferred
    assert "valid part one: 1 task" in said("check", str(one))


def test_counts_take_the_plural_they_need() -> None:
    from service.cli.render import plural

    assert [plural(1, "answer"), plural(2, "answer"), plural(0, "task")] == [
        "1 answer",
        "2 answers",
        "0 tasks",
    ]
