"""Whether the store has a part or model id, and the nearest stored ids where it has not.

Reads two columns of the store's tables and nothing else (no learner, no geometry), so that
a command given a mistyped id fails in a moment, before it imports what the id's use needs.
`check_ids` reads a SQLite store with the standard library alone, without SQLAlchemy and
Alembic (a second of imports); an open `Store` is read through its own connection.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from service.store.location import StoreError, read_sqlite, sqlite_file, store_value

if TYPE_CHECKING:
    from sqlalchemy import Connection

    from service.store.db import Store

NEAREST = 5  # stored ids named where an id is not in the store
PART_IDS = "SELECT part_id FROM parts"
MODEL_VERSIONS = "SELECT name, version FROM models"

Query = Callable[[str], list[tuple]]

__all__ = ["StoreError", "check_ids", "check_model", "check_part"]


def check_ids(db: str | None, part_id: str | None, model_ref: str | None) -> None:
    """StoreError when the store at ``db`` lacks the part or the model named (None: not an
    id; nothing is opened when neither is)."""
    if part_id is None and model_ref is None:
        return
    with _reader(db) as query:
        if part_id is not None:
            _refuse_part(part_id, query)
        if model_ref is not None:
            _refuse_model(model_ref, query)


def check_part(store: Store, part_id: str) -> None:
    """StoreError naming the nearest stored part ids when ``part_id`` is not stored."""
    with store.read() as conn:
        _refuse_part(part_id, _through(conn))


def check_model(store: Store, ref: str) -> None:
    """StoreError when no stored model is ``NAME`` or ``NAME@VERSION``: the name's versions
    where the name is stored, else the nearest stored names."""
    with store.read() as conn:
        _refuse_model(ref, _through(conn))


@contextmanager
def _reader(db: str | None) -> Iterator[Query]:
    """Queries on the store ``db`` names, which must exist: a SQLite file read-only with the
    standard library; a database URL through SQLAlchemy, unmigrated."""
    path = sqlite_file(store_value(db))
    if path is not None:
        with read_sqlite(path) as conn:
            yield lambda sql: conn.execute(sql).fetchall()
        return
    from service.store.db import open_store

    store = open_store(db, must_exist=True, upgrade=False)  # reading two columns: no migration
    try:
        with store.read() as conn:
            yield _through(conn)
    finally:
        store.close()


def _through(conn: Connection) -> Query:
    """Queries on a SQLAlchemy connection, in the driver's SQL as the standard library's."""
    return lambda sql: list(conn.exec_driver_sql(sql).all())


def _refuse_part(part_id: str, query: Query) -> None:
    known = [p for (p,) in query(PART_IDS)]
    if part_id not in known:
        raise StoreError(f"part {part_id!r} is not in the store{_nearest(part_id, known)}")


def _refuse_model(ref: str, query: Query) -> None:
    name, _, version = ref.partition("@")
    rows = query(MODEL_VERSIONS)
    versions = sorted(v for n, v in rows if n == name)
    if not versions:
        names = sorted({n for n, _ in rows})
        raise StoreError(f"model {name!r} is not in the store{_nearest(name, names)}")
    if version and not (version.isdigit() and int(version) in versions):
        listed = ", ".join(f"{name}@{v}" for v in versions)
        raise StoreError(f"model {ref!r} is not in the store; stored: {listed}")


def _nearest(wanted: str, known: list[str]) -> str:
    """ "; nearest stored: A, B" (the closest spellings first), or what the store has."""
    if not known:
        return " (the store has none)"
    close = difflib.get_close_matches(wanted, known, n=NEAREST, cutoff=0.4)
    if close:
        return f"; nearest stored: {', '.join(close)}"
    shown = sorted(known)[:NEAREST]
    more = f" and {len(known) - NEAREST} more" if len(known) > NEAREST else ""
    return f"; stored: {', '.join(shown)}{more}"
