"""Where the store lives, and a quick read-only look into a SQLite store, with the standard
library alone.

Opening a store through SQLAlchemy and Alembic (service.store.db) costs about a second of
imports on a loaded machine; a command given a mistyped id only needs to read a column to
refuse it, so that read must not wait for them (tests/test_cli_fast_failures.py).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Iterator
from contextlib import closing, contextmanager
from pathlib import Path

ENV_VAR = "CELLSEQ_DB"
SQLITE_URL = "sqlite:///"  # then the file's path: sqlite:///rel.db, sqlite:////abs.db
BUSY_TIMEOUT_MS = 120_000  # how long a connection waits for another's write lock


class StoreError(ValueError):
    """Bad store input: an unusable URL, an unknown model or part name, a conflicting part."""


def default_path() -> Path:
    """$XDG_DATA_HOME/cellseq/cellseq.db, else ~/.local/share/cellseq/cellseq.db."""
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "cellseq" / "cellseq.db"


def store_value(db: str | None = None) -> str:
    """What names the store: `db` (--db), else $CELLSEQ_DB, else the default SQLite file."""
    return db or os.environ.get(ENV_VAR) or str(default_path())


def sqlite_file(value: str) -> Path | None:
    """The SQLite file a store value names: a path (no ``://``) or a ``sqlite:///PATH`` URL
    without options; else None (another database, memory, or options for SQLAlchemy)."""
    if value.startswith(SQLITE_URL) and "?" not in value:
        rest = value.removeprefix(SQLITE_URL)
        return Path(rest) if rest not in ("", ":memory:") else None
    return None if "://" in value else Path(value).expanduser()


def missing_store(path: Path) -> StoreError:
    return StoreError(f"no store at {path} (cellseq ingest creates one; or --db)")


@contextmanager
def read_sqlite(path: Path) -> Iterator[sqlite3.Connection]:
    """A read-only connection to the SQLite store at `path`, which must exist: nothing is
    created, migrated or written. A file that is no store raises sqlite3's error, which the
    CLI reports as a store failure (service.store.failure), as it does SQLAlchemy's."""
    if not path.is_file():
        raise missing_store(path)
    uri = f"{path.resolve().as_uri()}?mode=ro"
    with closing(sqlite3.connect(uri, uri=True, timeout=BUSY_TIMEOUT_MS / 1000)) as conn:
        yield conn
