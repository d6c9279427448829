"""Reading and validating demo files (JSONL or CSV), every problem as ``FILE:LINE: field: ...``.

Validation is plain Python over precomputed per-part lookups (task index, precedence edges),
not sequencing's numpy `check_order`: at 100,000 lines the per-call array overhead would
dominate the ingest.
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from robots.cell import MAX_META_BYTES
from robots.issues import FileError, Issue
from robots.safejson import BadDocument, load_json

REQUIRED = ("part", "sequence", "demonstrator", "recorded_at")
OPTIONAL = ("simulated", "sampler", "meta")
KNOWN = frozenset(REQUIRED + OPTIONAL)
CONTROL = re.compile(r"[\x00-\x1f\x7f]")
CSV_SEPARATOR = re.compile(r"[;\s]+")
MAX_LISTED = 8
MAX_NAME = 200  # characters of a demonstrator's or reviewer's name: the store's column
_compact = json.JSONEncoder(separators=(",", ":")).encode


@dataclass(frozen=True)
class PartRules:
    """What a demo of one part must satisfy: every task once, `after` edges honoured."""

    part_id: str
    ids: tuple[str, ...]
    index: dict[str, int]
    after: tuple[tuple[str, tuple[str, ...]], ...]  # (task, the tasks it comes after)

    @classmethod
    def from_tasks(cls, part_id: str, tasks: Iterable[tuple[str, Iterable[str]]]) -> PartRules:
        """From (task id, ids it comes after) pairs, as in a part file."""
        pairs = [(tid, tuple(after)) for tid, after in tasks]
        index = {tid: i for i, (tid, _) in enumerate(pairs)}
        return cls(part_id, tuple(index), index, tuple((t, a) for t, a in pairs if a))


@dataclass(frozen=True)
class DemoRecord:
    """A valid demo line, ready to store."""

    part: str
    sequence: list[str]
    sequence_json: str  # the order as stored: a JSON array of task ids
    demonstrator: str
    recorded_at: datetime  # UTC
    simulated: bool
    sampler: str | None
    line: int
    content_hash: str
    meta: str | None = None  # the free `meta` mapping as compact JSON (not in the hash)


def demo_hash(part: str, demonstrator: str, recorded_at: datetime, sequence_json: str) -> str:
    """Identity of a demo: the same part, order, person and time is the same demo, whatever
    file or line it came from. Fields are joined by a control character that validation keeps
    out of demonstrator names (the part is a known id, the time ISO-8601 in UTC)."""
    key = "\x1f".join((part, demonstrator, recorded_at.isoformat(), sequence_json))
    return hashlib.sha256(key.encode()).hexdigest()


def count_lines(path: Path) -> int:
    """Newlines in the file (for a progress total), without decoding it; FileError naming
    a file that cannot be read."""
    total = 0
    try:
        with path.open("rb") as f:
            while chunk := f.read(1 << 20):
                total += chunk.count(b"\n")
    except OSError as e:
        raise _unreadable(path, e) from e
    return total


def _unreadable(path: Path, e: OSError) -> FileError:
    return FileError([Issue(str(path), None, "", f"cannot read: {e.strerror}")])


def read_records(path: Path) -> Iterator[tuple[int, dict[str, Any] | Issue]]:
    """(line, raw record or the problem that stops it being one) for each non-blank line."""
    suffix = path.suffix.lower()
    if suffix == ".jsonl":
        return jsonl_records(path)
    if suffix == ".csv":
        return _csv(path)
    msg = f"unsupported demo file type {suffix!r} (expected .jsonl or .csv)"
    raise FileError([Issue(str(path), None, "", msg)])


def jsonl_records(
    path: Path, what: str = "demo record"
) -> Iterator[tuple[int, dict[str, Any] | Issue]]:
    """(line, JSON object or its problem) per non-blank line of a JSONL file of `what`s."""
    name = str(path)
    with path.open(encoding="utf-8") as f:
        for line, raw in enumerate(f, 1):
            try:
                value = load_json(raw)
            except BadDocument as e:
                yield line, Issue(name, line, "", f"not a {what}: {e}")
                continue
            except json.JSONDecodeError as e:
                if raw.strip():  # blank lines are allowed
                    yield line, Issue(name, line, "", f"not valid JSON: {e.msg} (column {e.colno})")
                continue
            if not isinstance(value, dict):
                got = type(value).__name__
                yield line, Issue(name, line, "", f"expected a JSON object, got {got}")
                continue
            yield line, value


def checked_records(
    path: Path, rules_for: Callable[[str], PartRules | None]
) -> Iterator[tuple[int, DemoRecord | list[Issue]]]:
    """(line, the valid demo or its problems) for each record of a demo file: what
    `cellseq ingest` stores and `cellseq train --demos` learns from. A file that cannot be
    read, or is not UTF-8, raises FileError naming it."""
    name = str(path)
    try:
        for line, raw in read_records(path):
            if isinstance(raw, Issue):
                yield line, [raw]
                continue
            result = check_record(raw, name, line, rules_for)
            yield line, result
    except OSError as e:
        raise _unreadable(path, e) from e
    except UnicodeDecodeError as e:
        msg = f"not UTF-8 text ({e.reason} at byte {e.start})"
        raise FileError([Issue(name, None, "", msg)]) from e


def _csv(path: Path) -> Iterator[tuple[int, dict[str, Any] | Issue]]:
    """Header row naming the columns; `sequence` holds task ids separated by ';' or spaces."""
    name = str(path)
    with path.open(encoding="utf-8", newline="") as f:
        reader = csv.reader(f, strict=True)
        try:
            header = next(reader, None)
        except csv.Error as e:
            yield 1, Issue(name, 1, "", f"malformed CSV: {e}")
            return
        if header is None:
            return
        header = [h.strip() for h in header]
        problems = [f"missing column {c!r}" for c in REQUIRED if c not in header]
        problems += [f"unknown column {c!r}" for c in header if c not in REQUIRED + OPTIONAL]
        if problems:
            yield 1, Issue(name, 1, "header", "; ".join(problems))
            return
        while True:
            line = reader.line_num + 1
            try:
                row = next(reader)
            except StopIteration:
                return
            except csv.Error as e:
                yield line, Issue(name, line, "", f"malformed CSV: {e}")
                continue
            if not any(cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                msg = f"expected {len(header)} fields ({','.join(header)}), got {len(row)}"
                yield line, Issue(name, line, "", msg)
                continue
            record: dict[str, Any] = dict(zip(header, row, strict=True))
            record["sequence"] = [t for t in CSV_SEPARATOR.split(record["sequence"]) if t]
            if "simulated" in record:
                record["simulated"] = _csv_bool(record["simulated"])
            if record.get("sampler") == "":
                del record["sampler"]
            yield line, record


def _csv_bool(text: str) -> bool | str:
    value = text.strip().lower()
    return {"true": True, "false": False, "": False}.get(value, text)


def check_record(
    record: dict[str, Any], file: str, line: int, rules_for: Callable[[str], PartRules | None]
) -> DemoRecord | list[Issue]:
    """The record as a DemoRecord, or every problem found in it."""
    return _accept(record, line, rules_for) or _check(record, file, line, rules_for)


def _accept(
    record: dict[str, Any], line: int, rules_for: Callable[[str], PartRules | None]
) -> DemoRecord | None:
    """The record if it is valid, else None: the fast path for the common case, with no
    problem reporting; `_check` then finds what is wrong."""
    if len(record) < len(REQUIRED) or not KNOWN.issuperset(record) or "meta" in record:
        return None
    part, seq, who, when = (record.get(k) for k in REQUIRED)
    simulated, sampler = record.get("simulated", False), record.get("sampler")
    if not (type(part) is str and type(seq) is list and type(who) is str and type(when) is str):
        return None
    if type(simulated) is not bool or not (sampler is None or type(sampler) is str):
        return None
    if not who.strip() or len(who) > MAX_NAME or CONTROL.search(who):
        return None
    rules = rules_for(part)
    if rules is None:
        return None
    try:
        position = dict(zip(seq, range(len(seq)), strict=True))
    except TypeError:  # an unhashable entry; any other non-string one fails the key test
        return None
    if len(position) != len(seq) or position.keys() != rules.index.keys():
        return None
    at = position.__getitem__
    for task, before in rules.after:
        if max(map(at, before)) > at(task):
            return None
    try:
        recorded = datetime.fromisoformat(when)
    except ValueError:
        return None
    if recorded.tzinfo is None:
        return None
    try:
        recorded = recorded.astimezone(UTC)
    except OverflowError:  # a time zone that takes it past year 1 or 9999
        return None
    sequence_json = _compact(seq)
    return DemoRecord(
        part, seq, sequence_json, who, recorded, simulated, sampler, line,
        demo_hash(part, who, recorded, sequence_json),
    )  # fmt: skip


def _check(
    record: dict[str, Any], file: str, line: int, rules_for: Callable[[str], PartRules | None]
) -> DemoRecord | list[Issue]:
    issues: list[Issue] = []

    def bad(field: str, message: str) -> None:
        issues.append(Issue(file, line, field, message))

    if record.keys() - KNOWN:
        for key in record.keys() - KNOWN:
            bad(key, "unknown field")
    if len(record.keys() & REQUIRED) < len(REQUIRED):
        for key in REQUIRED:
            if key not in record:
                bad(key, "missing")
    part = record.get("part")
    demonstrator = record.get("demonstrator")
    for key, value in (("part", part), ("demonstrator", demonstrator)):
        if key in record and not (isinstance(value, str) and value.strip()):
            bad(key, f"expected a non-empty string, got {show(value)}")
        elif key == "demonstrator" and isinstance(value, str):
            check_name(value, key, bad)
    recorded = check_time(record["recorded_at"], bad) if "recorded_at" in record else None
    simulated = record.get("simulated", False)
    if not isinstance(simulated, bool):
        bad("simulated", f"expected true or false, got {show(simulated)}")
    sampler = record.get("sampler")
    if sampler is not None and not isinstance(sampler, str):
        bad("sampler", f"expected a string, got {show(sampler)}")
    meta = check_meta(record["meta"], bad) if "meta" in record else None
    sequence = record.get("sequence")
    if "sequence" in record and not isinstance(sequence, list):
        bad("sequence", f"expected a list of task ids, got {show(sequence)}")
    elif isinstance(sequence, list):
        typed = set(map(type, sequence)) <= {str}
        for k, tid in enumerate(sequence if not typed else ()):
            if type(tid) is not str:
                bad(f"sequence[{k}]", f"expected a task id (string), got {show(tid)}")
        if typed and isinstance(part, str) and part.strip():
            rules = rules_for(part)
            if rules is None:
                bad("part", f"unknown part {part!r}: neither stored nor among the part files given")
            else:
                check_sequence(sequence, rules, bad)
    if issues:
        return issues
    assert isinstance(part, str) and isinstance(demonstrator, str) and recorded is not None
    sequence_json = _compact(sequence)
    return DemoRecord(
        part=part,
        sequence=sequence,  # type: ignore[arg-type]
        sequence_json=sequence_json,
        demonstrator=demonstrator,
        recorded_at=recorded,
        simulated=simulated,
        sampler=sampler,
        line=line,
        content_hash=demo_hash(part, demonstrator, recorded, sequence_json),
        meta=meta,
    )


def check_name(value: str, key: str, bad: Callable[[str, str], None]) -> None:
    """A person's name as the store keeps it: no control characters, at most MAX_NAME."""
    if CONTROL.search(value):
        bad(key, f"must not contain control characters, got {show(value)}")
    if len(value) > MAX_NAME:
        bad(key, f"{len(value)} characters; at most {MAX_NAME}")


def check_meta(value: Any, bad: Callable[[str, str], None]) -> str | None:
    """A demo's free provenance mapping, as compact JSON; None (and a problem) otherwise."""
    if not isinstance(value, dict):
        bad("meta", f"expected a mapping, got {show(value)}")
        return None
    try:
        text = json.dumps(value, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as e:
        bad("meta", f"must be plain JSON data: {e}")
        return None
    if len(text) > MAX_META_BYTES:
        bad("meta", f"{len(text)} bytes as JSON; at most {MAX_META_BYTES}")
        return None
    return text


def check_sequence(
    sequence: list[str], rules: PartRules, bad: Callable[[str, str], None], field: str = "sequence"
) -> None:
    """Every task of the part once, in an order its precedence allows; problems to `bad`."""
    position = check_membership(sequence, rules, bad, field)
    for task, before in rules.after:
        pa = position.get(task)
        for b in before:
            pb = position.get(b)
            if pa is not None and pb is not None and pb > pa:
                bad(
                    f"{field}[{pb}]",
                    f"task {b!r} must come before {task!r} "
                    f"({field}[{pa}]): precedence of part {rules.part_id!r}",
                )


def check_membership(
    sequence: list[str], rules: PartRules, bad: Callable[[str, str], None], field: str = "sequence"
) -> dict[str, int]:
    """Unknown, repeated and missing task ids; the position of each known task's first
    occurrence."""
    first: dict[str, int] = {}
    for k, tid in enumerate(sequence):
        if tid not in rules.index:
            bad(f"{field}[{k}]", f"unknown task id {tid!r} for part {rules.part_id!r}")
        elif tid in first:
            bad(f"{field}[{k}]", f"task {tid!r} repeated (first at {field}[{first[tid]}])")
        else:
            first[tid] = k
    missing = [tid for tid in rules.ids if tid not in first]
    if missing:
        listed = ", ".join(missing[:MAX_LISTED]) + (", ..." if len(missing) > MAX_LISTED else "")
        bad(field, f"missing {len(missing)} of {len(rules.ids)} tasks: {listed}")
    return first


def check_time(value: Any, bad: Callable[[str, str], None]) -> datetime | None:
    """`recorded_at` as a UTC time; None (and a problem) otherwise."""
    expected = "expected an ISO-8601 time with a time zone (e.g. 2026-11-02T10:00:00Z)"
    if not isinstance(value, str):
        bad("recorded_at", f"{expected}, got {show(value)}")
        return None
    try:
        parsed = datetime.fromisoformat(value)
    except ValueError:
        bad("recorded_at", f"{expected}, got {value!r}")
        return None
    if parsed.tzinfo is None:
        bad("recorded_at", f"{expected}, got {value!r} (no time zone)")
        return None
    try:
        return parsed.astimezone(UTC)
    except OverflowError:
        bad("recorded_at", f"{value!r} is outside the years 1 to 9999 in UTC")
        return None


def show(value: Any) -> str:
    """A value as an error message quotes it: JSON, at most 40 characters."""
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
