"""A store database that cannot be used is one line naming the failure and exit 1 from
every command that reads or writes the store, never a traceback: a PostgreSQL server that
refuses the connection, and an SQLite file that is not a database."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from robots import EXAMPLE_CELLS as CELLS
from service.cli.app import app

DEMOS = CELLS / "demos" / "plates.jsonl"
PARTS = CELLS / "parts" / "plates"
COMMANDS = {
    "ingest": ["ingest", DEMOS, "--part", PARTS],
    "prefer": ["prefer", DEMOS],
    "train": ["train", "--name", "plates"],
    "models list": ["models", "list"],
    "sequence": ["sequence", "--part", "plate-b", "--model", "plates"],
    "propose": ["propose", "--part", "plate-b", "--model", "plates"],
    "ask": ["ask", "--part", "plate-b", "--model", "plates"],
    "demos coverage": ["demos", "coverage"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_store_that_cannot_be_used_is_one_line_and_exit_1(unusable_store, command):
    args = [*map(str, COMMANDS[command]), "--db", unusable_store]
    result = CliRunner().invoke(app, args)
    assert isinstance(result.exception, SystemExit), result.exception  # not a traceback
    assert result.exit_code == 1 and "store failure: " in result.stderr, result.output
    as_json = CliRunner().invoke(app, [*args, "--json"])
    assert as_json.exit_code == 1 and isinstance(as_json.exception, SystemExit)
    report = json.loads(as_json.stdout)
    assert report["ok"] is False and report["errors"][0].startswith("store failure: ")
