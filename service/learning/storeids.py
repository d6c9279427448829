"""Whether the store has a part or model id, and the nearest stored ids where it has not.

Reads the store's tables alone (SQLAlchemy, no learner, no geometry), so that a command
given a mistyped id fails in a moment, before it imports what the id's use needs.
"""

from __future__ import annotations

import difflib

from sqlalchemy import select

from service.store.db import Store, StoreError, open_store
from service.store.tables import ModelRow, PartRow

NEAREST = 5  # stored ids named where an id is not in the store

__all__ = ["StoreError", "check_ids", "check_model", "check_part"]


def check_ids(db: str | None, part_id: str | None, model_ref: str | None) -> None:
    """StoreError when the store at ``db`` lacks the part or the model named (None: not an
    id; nothing is opened when neither is)."""
    if part_id is None and model_ref is None:
        return
    store = open_store(db, must_exist=True, upgrade=False)  # reading two columns: no migration
    try:
        if part_id is not None:
            check_part(store, part_id)
        if model_ref is not None:
            check_model(store, model_ref)
    finally:
        store.close()


def check_part(store: Store, part_id: str) -> None:
    """StoreError naming the nearest stored part ids when ``part_id`` is not stored."""
    with store.read() as conn:
        known = list(conn.scalars(select(PartRow.part_id)))
    if part_id not in known:
        raise StoreError(f"part {part_id!r} is not in the store{_nearest(part_id, known)}")


def check_model(store: Store, ref: str) -> None:
    """StoreError when no stored model is ``NAME`` or ``NAME@VERSION``: the name's versions
    where the name is stored, else the nearest stored names."""
    name, _, version = ref.partition("@")
    table = ModelRow.__table__
    with store.read() as conn:
        rows = conn.execute(select(table.c.name, table.c.version)).all()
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
