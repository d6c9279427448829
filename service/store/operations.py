"""Long-running operations' records: what any replica needs to answer for an operation that
another one runs (its state, latest progress, result, and whether a client asked to cancel).

The service's messages (progress, response, error) are stored as bytes it serialized; this
module knows only states and times. A running operation's server renews ``updated_at``;
``expire`` ends those whose server stopped renewing, so they do not stay "running" forever.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import Row, delete, null, select, update
from sqlalchemy.exc import IntegrityError

from service.store.db import Store
from service.store.tables import OperationRow

TABLE = OperationRow.__table__
ACTIVE = ("queued", "running")
ENDED = ("succeeded", "failed", "cancelled")


@dataclass(frozen=True)
class OperationRecord:
    name: str
    method: str
    request_id: str | None
    request_hash: str
    state: str
    runner: str
    cancel_requested: bool
    progress: bytes | None
    response: bytes | None
    error: bytes | None
    created_at: datetime
    updated_at: datetime
    ended_at: datetime | None

    @property
    def done(self) -> bool:
        return self.state in ENDED


def now() -> datetime:
    return datetime.now(UTC)


def create(
    store: Store, name: str, method: str, runner: str, request_id: str | None, request_hash: str
) -> tuple[OperationRecord, bool]:
    """A new queued operation, or the one already made for ``request_id``; whether it is new."""
    at = now()
    row = {
        "name": name,
        "method": method,
        "request_id": request_id,
        "request_hash": request_hash,
        "state": "queued",
        "runner": runner,
        "cancel_requested": False,
        "created_at": at,
        "updated_at": at,
    }
    try:
        with store.write() as conn:
            conn.execute(TABLE.insert().values(**row))
    except IntegrityError:  # another call with this request id (or, never, this name) came first
        found = find(store, request_id) if request_id else None
        if found is None:
            raise
        return found, False
    return _record(row), True


def get(store: Store, name: str) -> OperationRecord | None:
    with store.read() as conn:
        row = conn.execute(select(TABLE).where(TABLE.c.name == name)).first()
    return None if row is None else _from_row(row)


def find(store: Store, request_id: str) -> OperationRecord | None:
    with store.read() as conn:
        row = conn.execute(select(TABLE).where(TABLE.c.request_id == request_id)).first()
    return None if row is None else _from_row(row)


def page(
    store: Store, after: int, limit: int, done: bool | None = None
) -> tuple[list[OperationRecord], int | None]:
    """Operations newest first, from the ``after``-th on, without their responses (a finished
    plan's is megabytes: a listing reads only what it shows); and where the next page starts."""
    columns = [c for c in TABLE.c if c.name != "response"]
    query = select(*columns, null().label("response")).order_by(TABLE.c.id.desc())
    if done is not None:
        query = query.where(OperationRow.state.in_(ENDED if done else ACTIVE))
    with store.read() as conn:
        rows = conn.execute(query.offset(after).limit(limit + 1)).all()
    records = [_from_row(r) for r in rows[:limit]]
    return records, (after + limit if len(rows) > limit else None)


def progress(store: Store, name: str, state: str, data: bytes | None) -> None:
    """Record the latest progress (and the state: running once a worker took it)."""
    values: dict = {"state": state, "updated_at": now()}
    if data is not None:
        values["progress"] = data
    with store.write() as conn:
        conn.execute(
            update(OperationRow)
            .where(OperationRow.name == name, OperationRow.state.in_(ACTIVE))
            .values(**values)
        )


def renew(store: Store, names: list[str]) -> set[str]:
    """Mark these running operations alive; the names of those a client asked to cancel."""
    if not names:
        return set()
    with store.write() as conn:
        conn.execute(
            update(OperationRow)
            .where(OperationRow.name.in_(names), OperationRow.state.in_(ACTIVE))
            .values(updated_at=now())
        )
        query = select(OperationRow.name).where(
            OperationRow.name.in_(names), OperationRow.cancel_requested.is_(True)
        )
        return set(conn.scalars(query))


def finish(
    store: Store, name: str, state: str, response: bytes | None = None, error: bytes | None = None
) -> None:
    """End an operation (once: an operation already ended keeps its outcome)."""
    if state not in ENDED:
        raise ValueError(f"not an end state: {state}")
    at = now()
    with store.write() as conn:
        conn.execute(
            update(OperationRow)
            .where(OperationRow.name == name, OperationRow.state.in_(ACTIVE))
            .values(state=state, response=response, error=error, updated_at=at, ended_at=at)
        )


def request_cancel(store: Store, name: str) -> OperationRecord | None:
    """Ask the server running it to stop it; None when there is no such operation."""
    with store.write() as conn:
        conn.execute(
            update(OperationRow)
            .where(OperationRow.name == name, OperationRow.state.in_(ACTIVE))
            .values(cancel_requested=True)
        )
    return get(store, name)


def remove(store: Store, name: str) -> bool:
    """Forget an ended operation; False when there is none of that name that has ended."""
    with store.write() as conn:
        gone = conn.execute(
            delete(OperationRow).where(OperationRow.name == name, OperationRow.state.in_(ENDED))
        )
        return gone.rowcount > 0


def expire(store: Store, silent_for: timedelta, error: bytes) -> list[str]:
    """End, as failed with ``error``, the operations whose server has not renewed them for
    ``silent_for`` (it was killed, or lost the store); their names."""
    cutoff = now() - silent_for
    active = (OperationRow.state.in_(ACTIVE), OperationRow.updated_at < cutoff)
    with store.read() as conn:  # most calls find none: no write lock taken for them
        stale = list(conn.scalars(select(OperationRow.name).where(*active)))
    if stale:
        at = now()
        with store.write() as conn:
            conn.execute(
                update(OperationRow)
                .where(OperationRow.name.in_(stale), *active)
                .values(state="failed", error=error, updated_at=at, ended_at=at)
            )
    return stale


def purge(store: Store, ended_before: datetime) -> int:
    """Delete the operations that ended before then; how many."""
    with store.write() as conn:
        gone = conn.execute(delete(OperationRow).where(OperationRow.ended_at < ended_before))
        return gone.rowcount


def _utc(at: datetime) -> datetime:
    """SQLite returns the stored UTC times without their zone."""
    return at if at.tzinfo else at.replace(tzinfo=UTC)


def _record(values: dict) -> OperationRecord:
    defaults = {"progress": None, "response": None, "error": None, "ended_at": None}
    merged = {**defaults, **values}
    for key in ("created_at", "updated_at", "ended_at"):
        if merged[key] is not None:
            merged[key] = _utc(merged[key])
    return OperationRecord(**merged)


def _from_row(row: Row) -> OperationRecord:
    return _record({f: row._mapping[f] for f in OperationRecord.__dataclass_fields__})
