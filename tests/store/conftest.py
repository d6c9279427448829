"""Store fixtures: a fresh SQLite file per test, and a real PostgreSQL server for the session.

PostgreSQL refuses to run as root, so when the tests run as root (here and in CI) the
cluster is made and started as the `postgres` system user, in a temporary directory it owns.
Where no server can be started the PostgreSQL cases are skipped with the reason.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from storetest import new_database


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """An empty store URL: a SQLite file, then a database on the session's PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'cellseq.db'}"
    return new_database(request.getfixturevalue("postgres_server"))


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'cellseq.db'}"
