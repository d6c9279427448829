"""Helpers for the gRPC tests: a real server on a free loopback port, serving the shipped
cells (robots/cells as its cells folder, robots/cells/parts as its parts folder), requests
on them."""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from service.grpc.client import PlannerClient
from service.grpc.gen import planner_pb2 as pb
from service.grpc.server import PlannerServer

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from smallplates import write_small_plates

CELLS = Path(__file__).resolve().parents[2] / "robots" / "cells"
PARTS = CELLS / "parts"
UR5_CELL = CELLS / "ur5-drill-plate.yaml"
PLATE_A = PARTS / "plates" / "plate-a.yaml"
HOME = [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
GOAL = [0.5, -1.5, 1.5, -1.571, -1.571, 0.0]
IN_TABLE = [0.0, 0.3, 0.0, -1.571, -1.571, 0.0]  # the arm down through the table


@contextmanager
def serving(
    cells: Path | None = CELLS,
    parts: Path | None = PARTS,
    models: Path | None = None,
    data: Path | None = None,
) -> Iterator[None]:
    """The folders a server started within reads files from (its workers inherit them, as
    `cellseq serve --data-dir ... --cells-dir ... --parts-dir ... --models-dir ...` gives
    them)."""
    with pytest.MonkeyPatch.context() as mp:
        for variable, folder in (
            ("CELLSEQ_DATA_DIR", data),
            ("CELLSEQ_CELLS_DIR", cells),
            ("CELLSEQ_PARTS_DIR", parts),
            ("CELLSEQ_MODELS_DIR", models),
        ):
            if folder is None:
                mp.delenv(variable, raising=False)
            else:
                mp.setenv(variable, str(folder))
        yield


@contextmanager
def running(
    workers: int = 2,
    queue_size: int = 4,
    cells: Path | None = CELLS,
    parts: Path | None = PARTS,
    models: Path | None = None,
    data: Path | None = None,
) -> Iterator[tuple[PlannerServer, PlannerClient]]:
    """A server serving ``cells``, ``parts``, ``models`` and ``data``'s subfolders (by
    default the shipped cells)."""
    with serving(cells, parts, models, data):
        server = PlannerServer("127.0.0.1", 0, workers, queue_size)
        port = server.start()
        try:
            with PlannerClient(f"127.0.0.1:{port}") as client:
                yield server, client
        finally:
            server.stop(grace=2.0)


def ur5() -> pb.CellSource:
    return pb.CellSource(path=UR5_CELL.name)


def part_path(part_file: Path = PLATE_A) -> pb.PartSource:
    """A shipped part as a request names it: relative to the server's parts folder."""
    return pb.PartSource(path=str(part_file.relative_to(PARTS)))


def small_part(tasks: int = 3) -> dict:
    """plate-a cut to its first tasks (no neighbours, no precedence): a plan in a few seconds."""
    doc = yaml.safe_load(PLATE_A.read_text())
    kept = [
        {k: v for k, v in t.items() if k not in ("neighbors", "after")}
        for t in doc["tasks"][:tasks]
    ]
    return {**doc, "id": "plate-a-cut", "tasks": kept}


def inline_cell(part: dict) -> pb.CellSource:
    """The UR5 cell as text, with ``part`` inline in its place."""
    doc = yaml.safe_load(UR5_CELL.read_text())
    doc["part"] = {**part, "pose": doc["part"]["pose"]}
    return pb.CellSource(yaml=yaml.safe_dump(doc))


def full_cell_request() -> pb.PlanCellRequest:
    """All 24 tasks of plate-a on the CAD model: several seconds of work."""
    return pb.PlanCellRequest(cell=ur5(), world=pb.WORLD_MODEL_CAD)


def long_cell_request() -> pb.PlanCellRequest:
    """All 60 tasks of plate-f on the CAD model: a job still running when a test cancels it
    or stops its server from another replica, seconds later (plate-a's may be done by then)."""
    part = part_path(PARTS / "plates" / "plate-f.yaml")
    return pb.PlanCellRequest(cell=ur5(), part=part, world=pb.WORLD_MODEL_CAD)


def eventually(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


SMALL_PLATES = ("plate-b", "plate-h")  # 16 holes each


def store_small_plates(client: PlannerClient, tasks: int | None = 10) -> None:
    """Store plate-b and plate-h with their shipped demos through IngestDemos, cut to their
    first ``tasks`` tasks and the demos alike (tests/bench/smallplates.py; None: as shipped).
    The 10-task cuts are for tests of operations and the CLI against a server, not of the
    learner: their exact lattice trains in a third of the time."""
    if tasks is None:
        lines = (CELLS / "demos" / "plates.jsonl").read_text().splitlines()
        demos = "\n".join(x for x in lines if json.loads(x)["part"] in SMALL_PLATES) + "\n"
        yamls = [(PARTS / "plates" / f"{p}.yaml").read_text() for p in SMALL_PLATES]
    else:
        every = len((CELLS / "demos" / "plates.jsonl").read_text().splitlines())
        with tempfile.TemporaryDirectory() as folder:
            parts = write_small_plates(Path(folder), tasks=tasks, demos_each=every)
            demos = (Path(folder) / "demos.jsonl").read_text()
            yamls = [p.read_text() for p in parts]
    request = pb.IngestDemosRequest(demos_jsonl=demos, part_yamls=yamls)
    client.stub.IngestDemos(request, timeout=120)
