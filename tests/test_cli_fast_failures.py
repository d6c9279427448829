"""A bad path, id or option fails at once (issue 29, item 2): before torch, OMPL, pinocchio,
trimesh or SQLAlchemy is imported, exit 2, the message naming the option and what is wrong.

Each case runs `cellseq` and reads which heavy packages it loaded (in a process forked from
one that imported the CLI's app alone, tests/cliforks.py): what a command never imports
cannot cost it time, whatever the machine's load. The seconds
on an idle machine are in docs/benchmarks/cli-startup.md (tests/bench/bench_cli_startup.py).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cliforks import ForkedCli

from robots import EXAMPLE_CELLS as CELLS
from service.cli import preflight

UR5_CELL = str(CELLS / "ur5-drill-plate.yaml")
PLATE = str(CELLS / "parts" / "plates" / "plate-a.yaml")
# SQLAlchemy and Alembic too: with them, refusing an id the store lacks took 3 s (issue 29).
HEAVY = ("torch", "ompl", "pinocchio", "trimesh", "matplotlib", "sqlalchemy", "alembic", "flask")


def run(
    cli: ForkedCli, args: list[str], env: dict[str, str] | None = None
) -> tuple[subprocess.CompletedProcess, set[str]]:
    return cli.run(args, HEAVY, env)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """A store with the two small plates (no model: a model's id is looked up all the same)."""
    db = tmp_path_factory.mktemp("store") / "cellseq.db"
    demos = CELLS / "demos" / "plates.jsonl"
    parts = CELLS / "parts" / "plates"
    lines = [x for x in demos.read_text().splitlines() if json.loads(x)["part"] == "plate-b"]
    small = db.parent / "demos.jsonl"
    small.write_text(lines[0] + "\n")
    cellseq = Path(sys.executable).with_name("cellseq")
    args = ["ingest", str(small), "--part", str(parts / "plate-b.yaml"), "--db", str(db)]
    made = subprocess.run([str(cellseq), *args], capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    return str(db)


CASES = {
    "plan: no cell": (["plan", "--cell", "/nonexistent.yaml", "--out", "p.json"], "no such file"),
    "plan: no part": (
        ["plan", "--cell", UR5_CELL, "--part", "nope.yaml", "--out", "p.json"],
        "--part: no such file: nope.yaml",
    ),
    "plan: no model": (
        ["plan", "--cell", UR5_CELL, "--order", "learned", "--model", "m.json", "--out", "p.json"],
        "--model: no such file: m.json",
    ),
    "plan: learned without a model": (
        ["plan", "--cell", UR5_CELL, "--order", "learned", "--out", "p.json"],
        "--order learned needs --model",
    ),
    "plan: bad order": (
        ["plan", "--cell", UR5_CELL, "--order", "shortest", "--out", "p.json"],
        "--order: expected",
    ),
    "plan: bad planner": (
        ["plan", "--cell", UR5_CELL, "--planner", "RRTstarr", "--out", "p.json"],
        "--planner: unknown 'RRTstarr'",
    ),
    "plan: no folder for --out": (
        ["plan", "--cell", UR5_CELL, "--out", "/nonexistent/p.json"],
        "--out: no such folder: /nonexistent",
    ),
    "plan: bad time limit": (
        ["plan", "--cell", UR5_CELL, "--time-limit", "-1", "--out", "p.json"],
        "--time-limit: must be a positive number",
    ),
    "sequence: no part file": (
        ["sequence", "--part", "plate-k.yaml", "--model", "m.json"],
        "--part: no such file: plate-k.yaml",
    ),
    "sequence: no model file": (
        ["sequence", "--part", PLATE, "--model", "models/plates.json"],
        "--model: no such file: models/plates.json",
    ),
    "validate: no plan": (["validate", "nope.json", "--cell", UR5_CELL], "no such file: nope"),
    "validate: no cell": (["validate", PLATE, "--cell", "/nope.yaml"], "no such file: /nope"),
    "check: no file": (["check", "/nope.yaml"], "no such file: /nope.yaml"),
    "plan-motion: no scene": (
        ["plan-motion", "/nope.yaml", "--start", "0", "--goal", "0"],
        "no such file: /nope.yaml",
    ),
    "plan-motion: bad joints": (
        ["plan-motion", UR5_CELL, "--start", "0,x", "--goal", "0"],
        "--start: expected comma-separated numbers",
    ),
    "train: no demos": (
        ["train", "--demos", "nope.jsonl", "--parts", ".", "--out", "m.json"],
        "--demos: no such file: nope.jsonl",
    ),
    "train: bad feature": (
        ["train", "--demos", PLATE, "--parts", ".", "--out", "m.json", "--features", "travle"],
        "--features: unknown feature 'travle'",
    ),
    "view: no cell": (["view", "/nope.yaml", "--out", "v.html"], "no such file: /nope.yaml"),
    "ingest: no demos": (["ingest", "nope.jsonl"], "no such file: nope.jsonl"),
    "prefer: no answers": (["prefer", "nope.jsonl"], "PREFERENCES: no such file: nope.jsonl"),
    "correct: no part folder": (
        ["correct", PLATE, "--part", "/nonexistent"],
        "--part: no such file or folder: /nonexistent",
    ),
    "propose: no part file": (
        ["propose", "--part", "plate-k.yaml", "--model", "m.json"],
        "--part: no such file: plate-k.yaml",
    ),
    "review: a part file": (
        ["review", "--part", PLATE, "--model", "plates"],
        "--part: the id of a stored part, not a file",
    ),
    "review: bad strategy": (
        ["review", "--part", "plate-b", "--model", "plates", "--strategy", "best"],
        "--strategy: 'active' or 'random'",
    ),
    "models list: no store": (
        ["models", "list", "--db", "/nonexistent/x.db"],
        "no store at /nonexistent/x.db",
    ),
    "demos coverage: no store": (
        ["demos", "coverage", "--db", "sqlite:////nonexistent/x.db"],
        "no store at /nonexistent/x.db",
    ),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_a_bad_argument_fails_before_anything_heavy(case: str, forked_cli: ForkedCli) -> None:
    args, message = CASES[case]
    proc, heavy = run(forked_cli, args)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert heavy == set(), f"{case} imported {heavy}"


STORED = {  # STORE: the store fixture's file
    "sequence: part not stored": (
        ["sequence", "--part", "plate-bb", "--model", "plates", "--db", "STORE"],
        "part 'plate-bb' is not in the store; nearest stored: plate-b",
    ),
    "sequence: model not stored": (
        ["sequence", "--part", "plate-b", "--model", "plates", "--db", "STORE"],
        "model 'plates' is not in the store (the store has none)",
    ),
    "sequence: no store there": (
        ["sequence", "--part", "plate-b", "--model", "plates", "--db", "/nonexistent/x.db"],
        "no store at /nonexistent/x.db",
    ),
    "plan: model not stored": (  # plan reads the store $CELLSEQ_DB names
        ["plan", "--cell", UR5_CELL, "--order", "learned", "--model", "platez", "--out", "p.json"],
        "--model: model 'platez' is not in the store",
    ),
    "models show: not stored": (["models", "show", "plates@2", "--db", "STORE"], "model 'plates'"),
    "ask: part not stored": (
        ["ask", "--part", "plate-bb", "--model", "plates", "--db", "sqlite:///STORE"],
        "part 'plate-bb' is not in the store; nearest stored: plate-b",
    ),
    "review: model not stored": (
        ["review", "--part", "plate-b", "--model", "plates", "--db", "STORE"],
        "model 'plates' is not in the store",
    ),
    "models export: not stored": (
        ["models", "export", "plates", "--out", "m.json", "--db", "STORE"],
        "model 'plates' is not in the store",
    ),
}


@pytest.mark.parametrize("case", STORED, ids=list(STORED))
def test_an_id_not_stored_names_the_nearest_before_anything_heavy(
    case: str, store: str, forked_cli: ForkedCli
) -> None:
    """Read from the store's tables with the standard library: SQLAlchemy and Alembic alone
    made this 3 s (issue 29)."""
    args, message = STORED[case]
    proc, heavy = run(forked_cli, [a.replace("STORE", store) for a in args], {"CELLSEQ_DB": store})
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert heavy == set(), f"{case} imported {heavy}"


def test_a_file_that_is_no_store_is_a_store_failure_before_anything_heavy(
    forked_cli: ForkedCli,
) -> None:
    """As tests/store/test_store_unreachable.py has it for a store opened in full: exit 1,
    one line."""
    args = ["sequence", "--part", "plate-b", "--model", "plates", "--db", PLATE]
    proc, heavy = run(forked_cli, args)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.strip() == "store failure: DatabaseError: file is not a database"
    assert heavy == set(), heavy


def test_the_planners_spelled_out_are_the_motion_planners() -> None:
    from robots.motion import PLANNERS

    assert tuple(PLANNERS) == preflight.PLANNERS
