"""Corrections in the store: ingest a file of them (all or nothing), add one, read them back.

A correction is stored as a demo of its part (`demos` row, the reviewer as demonstrator)
whose `corrects` column says what it corrected (service.store.correctfile), so `cellseq
train` and every refit learn from it as from any demo, and from the preference it implies
(the corrected order over the proposed one: `service.store.training`). As with demos, every
line is validated before anything is written, and a correction already stored (the same
demo's content hash) is a duplicate, never stored twice.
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
from service.store.correctfile import CorrectionRecord, check_correction
from service.store.db import Store, StoreError
from service.store.demofile import PartRules
from service.store.filereport import FileReport, feedback_records
from service.store.parts import put_parts, read_part_files, rules_of_given, stored_parts
from service.store.sql import insert_ignore
from service.store.tables import DemoRow, PartRow


@dataclass(frozen=True)
class StoredCorrection:
    """A correction as read back: task-id orders."""

    part_id: str
    sequence: list[str]
    proposed: list[str]
    model: str | None
    reviewer: str
    recorded_at: datetime
    comment: str | None
    source: str
    content_hash: str


def ingest_corrections(
    store: Store, path: Path, part_files: Sequence[Path] = (), dry_run: bool = False
) -> FileReport:
    """Validate every line of `path` and store the new corrections in one transaction."""
    start = time.perf_counter()
    if path.suffix.lower() != ".jsonl":
        msg = f"unsupported correction file type {path.suffix!r} (expected .jsonl)"
        raise FileError([Issue(str(path), None, "", msg)])
    given = read_part_files(list(part_files))
    report = FileReport(file=str(path), dry_run=dry_run)
    with store.read() as conn:
        rules = rules_of_given(conn, given)
        records = feedback_records(conn, path, "correction record", rules, check_correction, report)
    if report.invalid:
        raise FileError(report.invalid)
    unique = {r.demo.content_hash: r for r in records}
    report.duplicates = len(records) - len(unique)
    if dry_run:
        with store.read() as conn:
            report.duplicates += len(_stored_hashes(conn, list(unique)))
    else:
        with store.write() as conn:
            part_pks, report.parts_added = put_parts(conn, given)
            parts = {r.demo.part for r in unique.values()}
            part_pks |= {p: sp.pk for p, sp in stored_parts(conn, list(parts)).items()}
            for r in unique.values():
                report.stored += _insert(conn, r, part_pks[r.demo.part], path.name)
        report.duplicates += len(unique) - report.stored
    report.seconds = time.perf_counter() - start
    return report


def add_correction(store: Store, record: dict[str, Any], source: str) -> tuple[bool, str]:
    """Validate one correction (fields as in a file line) against the stored part and store
    it; (whether it was new, its content hash). Problems raise FileError naming `source`."""
    with store.write() as conn:

        def rules_for(part_id: str) -> PartRules | None:
            found = stored_parts(conn, [part_id]).get(part_id)
            return found.rules() if found else None

        result = check_correction(record, source, 1, rules_for)
        if not isinstance(result, CorrectionRecord):
            raise FileError(result)
        pk = stored_parts(conn, [result.demo.part])[result.demo.part].pk
        return bool(_insert(conn, result, pk, source)), result.demo.content_hash


def _insert(conn: Connection, r: CorrectionRecord, part_pk: int, source: str) -> int:
    d = r.demo
    row = {
        "part": part_pk,
        "sequence": d.sequence_json,
        "demonstrator": d.demonstrator,
        "recorded_at": d.recorded_at,
        "simulated": False,
        "sampler": None,
        "source_file": source[:1000],
        "source_line": d.line,
        "content_hash": d.content_hash,
        "ingested_at": datetime.now(UTC),
        "meta": d.meta,
        "corrects": r.corrects_json,
    }
    table = DemoRow.__table__
    statement = insert_ignore(conn, table, ["content_hash"]).values(row).returning(table.c.id)
    return len(conn.execute(statement).all())  # PostgreSQL's rowcount is -1 here


def _stored_hashes(conn: Connection, hashes: list[str]) -> set[str]:
    found: set[str] = set()
    for i in range(0, len(hashes), 500):
        query = select(DemoRow.content_hash).where(DemoRow.content_hash.in_(hashes[i : i + 500]))
        found.update(conn.scalars(query))
    return found


def load_corrections(store: Store, part_ids: Sequence[str] | None = None) -> list[StoredCorrection]:
    """Stored corrections (of `part_ids`, else all), oldest first."""
    with store.read() as conn:
        query = (
            select(*DemoRow.__table__.c, PartRow.part_id)
            .join(PartRow, DemoRow.part == PartRow.id)
            .where(DemoRow.corrects.is_not(None))
            .order_by(DemoRow.id)
        )
        if part_ids is not None:
            missing = sorted(set(part_ids) - set(stored_parts(conn, list(part_ids))))
            if missing:
                raise StoreError(f"parts not in the store: {', '.join(missing)}")
            query = query.where(PartRow.part_id.in_(list(part_ids)))
        rows = conn.execute(query).all()
    out = []
    for row in rows:
        corrects = json.loads(row.corrects)
        out.append(
            StoredCorrection(
                part_id=row.part_id,
                sequence=json.loads(row.sequence),
                proposed=corrects["order"],
                model=corrects.get("model"),
                reviewer=row.demonstrator,
                recorded_at=row.recorded_at,
                comment=corrects.get("comment"),
                source=row.source_file,
                content_hash=row.content_hash,
            )
        )
    return out
