"""Shared fixtures: the shipped example cells, their robots and collision worlds, an
independent collision oracle (pinocchio + coal) on the same geometry, and a PostgreSQL
server for the session."""

from __future__ import annotations

import shutil
import socket
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from systempkgs import missing

from robots import EXAMPLE_CELLS as CELLS

if TYPE_CHECKING:
    from robots.cell import Cell
    from robots.collision import CollisionWorld
    from robots.robot import Robot

# The fixtures import the robot stack (pinocchio, coal, trimesh, scipy) when a test first asks
# for them: `make test`'s controller process loads this file too, before it starts the
# workers, and runs no test (2 s of imports there delayed every worker's start).
TESTS = Path(__file__).parent

# `make test` runs the suite on both cores with pytest-xdist's loadgroup: a unit runs on one
# worker, so that the servers and stores its fixtures start are started once. A unit is a
# test file, or the files of a SHARED group, whose session fixtures they share. Units are
# handed out longest first (the slowest of the durations table of the whole run), so that no
# minute-long unit starts last while the other worker has nothing left to do.
SHARED = {
    # tests/grpc/conftest.py's shipped_server
    "grpc-shipped-server": (
        "grpc/test_grpc_plan_size.py",
        "grpc/test_grpc_motion.py",
        "grpc/test_grpc_view.py",
        "grpc/test_grpc_grpcurl.py",
    ),
}
# The units longest first: seconds estimated from the idle full run at 9bf0ccc (its 30
# slowest durations), then the slow units of the table of 23 Dec (loaded) without a figure
# there; the rest follow in collection order. The deployment first of all: one test of 43 s,
# much of it waiting on its replicas and nginx, which must not start late.
LONGEST_FIRST = (
    "deploy/test_scaled_deployment.py",  # 44
    "test_learning_cli.py",  # 62
    "test_observation.py",  # 25
    "store/test_store_processes.py",  # 25
    "sequencing/test_decoding.py",  # 21
    "grpc/test_api_snippets.py",  # 20
    "sequencing/test_preferences.py",  # 18
    "grpc/test_grpc_soak.py",  # 17
    "store/test_store_corrections.py",  # 16
    "grpc/test_grpc_admission.py",
    "test_review_page.py",
    "grpc-shipped-server",
    "grpc/test_grpc_operations.py",
    "test_views.py",
    "grpc/test_grpc_store_down.py",
    "grpc/test_grpc_limits.py",
    "grpc/test_grpc_serve.py",
    "grpc/test_grpc_store.py",
    "test_demo.py",
    "test_view_browser.py",
)


def _unit(item: pytest.Item) -> str:
    """The file of ``item`` (relative to tests/), or the SHARED group it belongs to."""
    path = item.path.relative_to(TESTS).as_posix()
    return next((group for group, files in SHARED.items() if path in files), path)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under xdist: each test marked with its unit's group, and the longest units first."""
    if not hasattr(config, "workerinput"):
        return
    rank = {unit: k for k, unit in enumerate(LONGEST_FIRST)}
    units = {item.nodeid: _unit(item) for item in items}
    items.sort(key=lambda item: rank.get(units[item.nodeid], len(rank)))  # stable: files stay
    for item in items:
        item.add_marker(pytest.mark.xdist_group(units[item.nodeid]))


@pytest.fixture(scope="session")
def ur5_cell() -> Cell:
    from robots.cell import load_cell

    return load_cell(CELLS / "ur5-drill-plate.yaml")


@pytest.fixture(scope="session")
def panda_cell() -> Cell:
    from robots.cell import load_cell

    return load_cell(CELLS / "panda-layup-mold.yaml")


@pytest.fixture(scope="session")
def ur5(ur5_cell: Cell) -> Robot:
    from robots.robot import load_robot

    return load_robot(ur5_cell)


@pytest.fixture(scope="session")
def panda(panda_cell: Cell) -> Robot:
    from robots.robot import load_robot

    return load_robot(panda_cell)


@pytest.fixture(scope="session")
def ur5_world(ur5: Robot, ur5_cell: Cell) -> CollisionWorld:
    from robots.collision import CollisionWorld

    return CollisionWorld.for_cell(ur5, ur5_cell, "drill-5")


@pytest.fixture(scope="session")
def coal_oracle():
    """build(robot, cell, tool, include_hidden) -> a pinocchio GeometryModel with pairs."""
    from coaloracle import build_coal_oracle

    return build_coal_oracle


@pytest.fixture(scope="session")
def coal_free():
    """free(robot, geometry_model, qs) -> bool mask from the oracle."""
    from coaloracle import oracle_free

    return oracle_free


@pytest.fixture(scope="session")
def forked_cli():
    """`cellseq` runs forked from an interpreter that imported the CLI alone
    (tests/cliforks.py), for the tests of what each command imports."""
    from cliforks import ForkedCli

    cli = ForkedCli()
    yield cli
    cli.close()


@pytest.fixture(scope="session")
def feedback_store(tmp_path_factory):
    """A SQLite store for the expert-in-the-loop tests to copy: the shipped 16-hole plates
    plate-b and plate-h cut to their first 10 tasks, two shipped demos of each (their orders
    of those tasks) and a linear model trained on them, stored as plates@1 (a 10-task exact
    lattice trains in seconds; 16 tasks take half a minute)."""
    sys.path.insert(0, str(TESTS / "bench"))
    from smallplates import write_small_plates

    from sequencing import TrainConfig
    from sequencing.threads import set_torch_threads
    from service.learning.training import train_model
    from service.store import load_training_data, open_store, save_model
    from service.store.ingest import ingest

    set_torch_threads()
    folder = tmp_path_factory.mktemp("feedback")
    parts = write_small_plates(folder)
    path = folder / "cellseq.db"
    store = open_store(f"sqlite:///{path}")
    try:
        ingest(store, folder / "demos.jsonl", parts)
        data = load_training_data(store)
        save_model(store, train_model(data, TrainConfig(), False), "plates", data.summary)
    finally:
        store.close()
    return path


# Browser tests: Debian's chromium driven by Playwright (its own browser download does not
# work here). No GPU, no network of its own: what a headless CI machine has; WebGL runs in
# software.
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-quic",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="session")
def browser():
    """A headless chromium; the test skips with the reason where there is none."""
    executable = str(CHROMIUM) if CHROMIUM.exists() else shutil.which("chromium")
    if executable is None:
        missing("no chromium at /usr/bin/chromium (Debian's chromium; `make test` installs it)")
    try:
        from playwright import sync_api
    except ImportError:
        missing("playwright is not installed (make test installs it: pyproject's dev extra)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[str]:
    """URL of a PostgreSQL server started for this test session (its `postgres` database),
    for the store tests and the gRPC ones that need one; where none can be started, the test
    is skipped with the reason."""
    sys.path.insert(0, str(Path(__file__).parent / "store"))
    from storetest import PostgresUnavailable, postgres_cluster

    try:
        with postgres_cluster() as url:
            yield url
    except PostgresUnavailable as e:
        missing(f"PostgreSQL tests skipped: {e}")


@pytest.fixture(scope="module", params=["refused", "garbage"])
def unusable_store(request, tmp_path_factory) -> str:
    """A store URL nothing can use: a PostgreSQL port nobody listens on (the URL carries a
    password, "secret", that no answer may show), or an SQLite file that is not a database."""
    if request.param == "refused":
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]  # nothing listens once it is closed
        return f"postgresql://cellseq:secret@127.0.0.1:{port}/cellseq"
    path = tmp_path_factory.mktemp("store") / "cellseq.db"
    path.write_bytes(b"these are not the pages of an SQLite database\n" * 100)
    return str(path)
