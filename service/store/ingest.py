"""Ingest a demo file: validate every line, then store the new demos in one transaction.

All or nothing by default: any bad line (or bad part file) raises FileError before the store
is written. With `skip_invalid` the good lines are stored and the bad ones reported. A demo
already stored (same content hash) is counted as a duplicate, never stored twice, also when
another process stores it at the same moment (INSERT ... ON CONFLICT DO NOTHING).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import Connection, select

from robots.issues import FileError, Issue
from service.store.db import Store
from service.store.demofile import DemoRecord, PartRules, checked_records, count_lines
from service.store.parts import put_parts, read_part_files, rules_of_given, stored_parts
from service.store.sql import bulk_insert_ignore
from service.store.tables import DemoRow

BATCH = 2000
# progress(phase, done, total): phase is "validating" (lines) or "storing" (demos)
Progress = Callable[[str, int, int], None]


@dataclass
class IngestReport:
    file: str
    records: int = 0
    valid: int = 0
    invalid: list[Issue] = field(default_factory=list)
    invalid_lines: int = 0
    stored: int = 0
    duplicates_in_file: int = 0
    duplicates_in_store: int = 0
    parts_added: list[str] = field(default_factory=list)
    per_part: dict[str, int] = field(default_factory=dict)
    dry_run: bool = False
    seconds: float = 0.0

    @property
    def new(self) -> int:
        """Valid demos not yet in the store: those stored, or with --dry-run those that would be."""
        return self.valid - self.duplicates_in_file - self.duplicates_in_store

    def to_json(self) -> dict[str, object]:
        return {
            "file": self.file,
            "dry_run": self.dry_run,
            "records": self.records,
            "valid": self.valid,
            "invalid_lines": self.invalid_lines,
            "stored": self.stored,
            "new": self.new,
            "duplicates": {
                "in_file": self.duplicates_in_file,
                "in_store": self.duplicates_in_store,
            },
            "parts_added": self.parts_added,
            "valid_per_part": self.per_part,
            "errors": [str(i) for i in self.invalid],
            "seconds": round(self.seconds, 3),
        }


def ingest(
    store: Store,
    demo_file: Path,
    part_files: Sequence[Path] = (),
    dry_run: bool = False,
    skip_invalid: bool = False,
    progress: Progress | None = None,
) -> IngestReport:
    """Validate `demo_file` against the given and stored parts and store its new demos."""
    start = time.perf_counter()
    given = read_part_files(list(part_files))
    report = IngestReport(file=str(demo_file), dry_run=dry_run)
    with store.read() as conn:
        rules = rules_of_given(conn, given)
        records = _validate(conn, demo_file, rules, report, progress)
    if report.invalid and not skip_invalid:
        raise FileError(report.invalid)
    records = _unique(records, report)
    if dry_run:
        with store.read() as conn:
            stored = _already_stored(conn, records)
        report.duplicates_in_store = len(stored)
    else:
        with store.write() as conn:
            part_pks, report.parts_added = put_parts(conn, given)
            part_pks |= {p: sp.pk for p, sp in stored_parts(conn, list(report.per_part)).items()}
            report.stored = _insert(conn, records, part_pks, str(demo_file), progress)
        report.duplicates_in_store = len(records) - report.stored
    report.seconds = time.perf_counter() - start
    return report


def _validate(
    conn: Connection,
    demo_file: Path,
    rules: dict[str, PartRules | None],
    report: IngestReport,
    progress: Progress | None,
) -> list[DemoRecord]:
    def rules_for(part_id: str) -> PartRules | None:
        if part_id not in rules:  # first sight of a part not given: look it up once
            found = stored_parts(conn, [part_id]).get(part_id)
            rules[part_id] = found.rules() if found else None
        return rules[part_id]

    total = count_lines(demo_file)
    records: list[DemoRecord] = []
    per_part: Counter[str] = Counter()
    for line, result in checked_records(demo_file, rules_for):
        report.records += 1
        if isinstance(result, DemoRecord):
            records.append(result)
            per_part[result.part] += 1
        else:
            report.invalid_lines += 1
            report.invalid += result
        if progress and report.records % BATCH == 0:
            progress("validating", line, total)
    report.valid = len(records)
    report.per_part = dict(per_part)
    return records


def _unique(records: list[DemoRecord], report: IngestReport) -> list[DemoRecord]:
    seen: set[str] = set()
    out = []
    for r in records:
        if r.content_hash in seen:
            report.duplicates_in_file += 1
        else:
            seen.add(r.content_hash)
            out.append(r)
    return out


def _already_stored(conn: Connection, records: list[DemoRecord]) -> set[str]:
    found: set[str] = set()
    hashes = [r.content_hash for r in records]
    for i in range(0, len(hashes), 500):
        chunk = hashes[i : i + 500]
        query = select(DemoRow.content_hash).where(DemoRow.content_hash.in_(chunk))
        found.update(conn.scalars(query))
    return found


COLUMNS = (
    "part",
    "sequence",
    "demonstrator",
    "recorded_at",
    "simulated",
    "sampler",
    "source_line",
    "content_hash",
    "meta",
)


def _insert(
    conn: Connection,
    records: list[DemoRecord],
    part_pks: dict[str, int],
    source: str,
    progress: Progress | None,
) -> int:
    """Insert in batches (one transaction, the caller's); the number actually new."""
    constants = {"source_file": source, "ingested_at": datetime.now(UTC)}
    table = DemoRow.__table__
    stored = 0
    for i in range(0, len(records), BATCH):
        rows = [
            (
                part_pks[r.part],
                r.sequence_json,
                r.demonstrator,
                r.recorded_at,
                r.simulated,
                r.sampler,
                r.line,
                r.content_hash,
                r.meta,
            )
            for r in records[i : i + BATCH]
        ]
        stored += bulk_insert_ignore(conn, table, "content_hash", COLUMNS, rows, constants)
        if progress:
            progress("storing", min(i + BATCH, len(records)), len(records))
    return stored
