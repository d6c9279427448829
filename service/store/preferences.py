"""Preferences in the store: ingest a file of them (all or nothing), add one, read them back.

As with demos: every line is validated against the given and stored parts before anything
is written, any bad line stores nothing, and a preference already stored (same content
hash) is a duplicate, never stored twice (INSERT ... ON CONFLICT DO NOTHING).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, select

from robots.issues import FileError, Issue
from service.store.db import Store, StoreError
from service.store.demofile import PartRules
from service.store.filereport import FileReport, feedback_records
from service.store.parts import put_parts, read_part_files, rules_of_given, stored_parts
from service.store.preffile import PreferenceRecord, check_preference
from service.store.sql import insert_ignore
from service.store.tables import PartRow, PreferenceRow


@dataclass(frozen=True)
class StoredPreference:
    """A preference as read back: task-id orders, indices best first."""

    part_id: str
    orders: list[list[str]]
    ranking: list[int]
    reviewer: str
    recorded_at: datetime
    comment: str | None
    source: str
    content_hash: str


def ingest_preferences(
    store: Store, path: Path, part_files: Sequence[Path] = (), dry_run: bool = False
) -> FileReport:
    """Validate every line of `path` and store the new preferences in one transaction."""
    start = time.perf_counter()
    if path.suffix.lower() != ".jsonl":
        msg = f"unsupported preference file type {path.suffix!r} (expected .jsonl)"
        raise FileError([Issue(str(path), None, "", msg)])
    given = read_part_files(list(part_files))
    report = FileReport(file=str(path), dry_run=dry_run)
    with store.read() as conn:
        rules = rules_of_given(conn, given)
        records = feedback_records(conn, path, "preference record", rules, check_preference, report)
    if report.invalid:
        raise FileError(report.invalid)
    unique = {r.content_hash: r for r in records}
    report.duplicates = len(records) - len(unique)
    if dry_run:
        with store.read() as conn:
            report.duplicates += len(_stored_hashes(conn, list(unique)))
    else:
        with store.write() as conn:
            part_pks, report.parts_added = put_parts(conn, given)
            parts = {r.part for r in unique.values()}
            part_pks |= {p: sp.pk for p, sp in stored_parts(conn, list(parts)).items()}
            for record in unique.values():
                source = f"{path.name}:{record.line}"
                report.stored += _insert(conn, record, part_pks[record.part], source)
        report.duplicates += len(unique) - report.stored
    report.seconds = time.perf_counter() - start
    return report


def add_preference(store: Store, record: dict[str, Any], source: str) -> tuple[bool, str]:
    """Validate one preference (fields as in a file line) against the stored part and store
    it; (whether it was new, its content hash). Problems raise FileError naming `source`."""
    with store.write() as conn:

        def rules_for(part_id: str) -> PartRules | None:
            found = stored_parts(conn, [part_id]).get(part_id)
            return found.rules() if found else None

        result = check_preference(record, source, 1, rules_for)
        if not isinstance(result, PreferenceRecord):
            raise FileError(result)
        pk = stored_parts(conn, [result.part])[result.part].pk
        return bool(_insert(conn, result, pk, source)), result.content_hash


def _insert(conn: Connection, r: PreferenceRecord, part_pk: int, source: str) -> int:
    row = {
        "part": part_pk,
        "orders": r.orders_json,
        "ranking": r.ranking_json,
        "reviewer": r.reviewer,
        "recorded_at": r.recorded_at,
        "comment": r.comment,
        "source": source[:1000],
        "content_hash": r.content_hash,
        "stored_at": datetime.now(UTC),
        "meta": r.meta,
    }
    table = PreferenceRow.__table__
    statement = insert_ignore(conn, table, ["content_hash"]).values(row).returning(table.c.id)
    return len(conn.execute(statement).all())  # PostgreSQL's rowcount is -1 here


def _stored_hashes(conn: Connection, hashes: list[str]) -> set[str]:
    found: set[str] = set()
    for i in range(0, len(hashes), 500):
        query = select(PreferenceRow.content_hash).where(
            PreferenceRow.content_hash.in_(hashes[i : i + 500])
        )
        found.update(conn.scalars(query))
    return found


def load_preferences(store: Store, part_ids: Sequence[str] | None = None) -> list[StoredPreference]:
    """Stored preferences (of `part_ids`, else all), oldest first."""
    with store.read() as conn:
        query = (
            select(*PreferenceRow.__table__.c, PartRow.part_id)
            .join(PartRow, PreferenceRow.part == PartRow.id)
            .order_by(PreferenceRow.id)
        )
        if part_ids is not None:
            missing = sorted(set(part_ids) - set(stored_parts(conn, list(part_ids))))
            if missing:
                raise StoreError(f"parts not in the store: {', '.join(missing)}")
            query = query.where(PartRow.part_id.in_(list(part_ids)))
        return [
            StoredPreference(
                part_id=row.part_id,
                orders=json.loads(row.orders),
                ranking=json.loads(row.ranking),
                reviewer=row.reviewer,
                recorded_at=row.recorded_at,
                comment=row.comment,
                source=row.source,
                content_hash=row.content_hash,
            )
            for row in conn.execute(query).all()
        ]
