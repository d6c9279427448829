"""Reading and reporting one feedback file (preference answers or corrections)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from sqlalchemy import Connection

from robots.issues import FileError, Issue
from service.store.demofile import PartRules, jsonl_records
from service.store.parts import stored_parts

R = TypeVar("R")  # a file's record type


@dataclass
class FileReport:
    """What storing one file of answers or corrections did: all of it or none (`dry_run`:
    checked only)."""

    file: str
    records: int = 0
    valid: int = 0
    invalid: list[Issue] = field(default_factory=list)
    stored: int = 0
    duplicates: int = 0
    parts_added: list[str] = field(default_factory=list)
    dry_run: bool = False
    seconds: float = 0.0

    def to_json(self) -> dict[str, object]:
        return {
            "file": self.file,
            "dry_run": self.dry_run,
            "records": self.records,
            "valid": self.valid,
            "stored": self.stored,
            "duplicates": self.duplicates,
            "parts_added": self.parts_added,
            "errors": [str(i) for i in self.invalid],
            "seconds": round(self.seconds, 3),
        }


def feedback_records(
    conn: Connection,
    path: Path,
    what: str,
    rules: dict[str, PartRules | None],
    check: Callable[[dict, str, int, Callable[[str], PartRules | None]], R | list[Issue]],
    report: FileReport,
) -> list[R]:
    """Every line of a JSONL feedback file through ``check``: its valid records, its problems
    in ``report``; a part's rules from ``rules`` (the part files given), else from the store."""

    def rules_for(part_id: str) -> PartRules | None:
        if part_id not in rules:
            found = stored_parts(conn, [part_id]).get(part_id)
            rules[part_id] = found.rules() if found else None
        return rules[part_id]

    records: list[R] = []
    try:
        for line, raw in jsonl_records(path, what):
            report.records += 1
            result = [raw] if isinstance(raw, Issue) else check(raw, str(path), line, rules_for)
            if isinstance(result, list):
                report.invalid += result
            else:
                records.append(result)
    except OSError as e:
        raise FileError([Issue(str(path), None, "", f"cannot read: {e.strerror}")]) from e
    except UnicodeDecodeError as e:
        msg = f"not UTF-8 text ({e.reason} at byte {e.start})"
        raise FileError([Issue(str(path), None, "", msg)]) from e
    report.valid = len(records)
    return records
