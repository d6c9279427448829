"""Reading and validating corrections (JSONL), every problem as ``FILE:LINE: field: ...``.

A correction is an engineer's own order of a part in place of one the robot proposed. It is
stored as a demo of the part (the reviewer its demonstrator) with what it corrected, so it is
validated as a demo line is (`demofile.check_record`: known part, every task once, the
precedence honoured), and the proposed order the same way. One JSON object per line:

    part         the part's id (stored, or given with --part)
    sequence     the corrected order: every task of the part once, in an allowed order
    reviewer     who corrected it
    recorded_at  when, ISO-8601 with a time zone
    corrects     {"order": the proposed task ids, "model": the model that proposed them
                  (optional, e.g. "plates@3")}
    comment      optional free text (at most MAX_COMMENT characters)
    meta         optional mapping of plain JSON (provenance)

Its identity is the demo's (part, order, reviewer, time), so a file stored twice, or a
retried call, stores it once.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from robots.issues import Issue
from service.store.demofile import (
    DemoRecord,
    PartRules,
    check_name,
    check_record,
    check_sequence,
    show,
)
from service.store.preffile import MAX_COMMENT

REQUIRED = ("part", "sequence", "reviewer", "recorded_at", "corrects")
OPTIONAL = ("comment", "meta")
KNOWN = frozenset(REQUIRED + OPTIONAL)
CORRECTS = frozenset({"order", "model"})
_compact = json.JSONEncoder(separators=(",", ":")).encode


@dataclass(frozen=True)
class CorrectionRecord:
    """A valid correction, ready to store: the demo it is, and what it corrected."""

    demo: DemoRecord  # demonstrator: the reviewer
    proposed: list[str]  # the order it corrected, task ids
    model: str | None  # the model that proposed it
    comment: str | None

    @property
    def corrects_json(self) -> str:
        """What the demo's `corrects` column holds (tables.DemoRow)."""
        return _compact({"order": self.proposed, "model": self.model, "comment": self.comment})


def check_correction(
    record: dict[str, Any], file: str, line: int, rules_for: Callable[[str], PartRules | None]
) -> CorrectionRecord | list[Issue]:
    """The record as a CorrectionRecord, or every problem found in it."""
    issues: list[Issue] = []

    def bad(field: str, message: str) -> None:
        issues.append(Issue(file, line, field, message))

    for key in sorted(record.keys() - KNOWN):
        bad(key, "unknown field")
    if "corrects" not in record:
        bad("corrects", 'missing: {"order": [the proposed task ids], "model": "NAME@VERSION"}')
    demo = _as_demo(record, file, line, rules_for, issues)
    proposed, model = _corrects(record.get("corrects"), record.get("part"), rules_for, bad)
    comment = record.get("comment")
    if comment is not None and not isinstance(comment, str):
        bad("comment", f"expected a string, got {show(comment)}")
    elif isinstance(comment, str) and len(comment) > MAX_COMMENT:
        bad("comment", f"{len(comment)} characters; at most {MAX_COMMENT}")
    if demo is not None and proposed is not None and demo.sequence == proposed:
        bad("sequence", "the same order as corrects.order: a correction changes the order")
    if issues or demo is None or proposed is None:
        return issues
    return CorrectionRecord(demo, proposed, model, comment)


def _as_demo(
    record: dict[str, Any],
    file: str,
    line: int,
    rules_for: Callable[[str], PartRules | None],
    issues: list[Issue],
) -> DemoRecord | None:
    """The correction's demo, checked as a demo line (the reviewer as its demonstrator);
    its problems named in the correction's fields."""
    fields = {"part": "part", "sequence": "sequence", "reviewer": "demonstrator"}
    fields |= {"recorded_at": "recorded_at", "meta": "meta"}
    demo = {fields[k]: v for k, v in record.items() if k in fields}
    result = check_record(demo, file, line, rules_for)
    if isinstance(result, DemoRecord):
        return result
    renamed = {"demonstrator": "reviewer"}
    issues += [Issue(i.file, i.line, renamed.get(i.field, i.field), i.message) for i in result]
    return None


def _corrects(
    value: Any,
    part: Any,
    rules_for: Callable[[str], PartRules | None],
    bad: Callable[[str, str], None],
) -> tuple[list[str] | None, str | None]:
    """The proposed order (checked against the part) and its model; (None, None) if wrong."""
    if value is None:
        return None, None
    if not isinstance(value, dict):
        bad("corrects", f'expected {{"order": [task ids], "model": ...}}, got {show(value)}')
        return None, None
    for key in sorted(value.keys() - CORRECTS):
        bad(f"corrects.{key}", "unknown field")
    model = value.get("model")
    if model is not None and not (isinstance(model, str) and model.strip()):
        bad("corrects.model", f"expected a model ref (a non-empty string), got {show(model)}")
        model = None
    elif isinstance(model, str):
        check_name(model, "corrects.model", bad)
    order = value.get("order")
    if order is None:
        bad("corrects.order", "missing: the proposed order's task ids")
        return None, model
    if not isinstance(order, list) or not all(isinstance(t, str) for t in order):
        bad("corrects.order", f"expected a list of task ids (strings), got {show(order)}")
        return None, model
    rules = rules_for(part) if isinstance(part, str) and part.strip() else None
    if rules is None:
        return None, model  # the part's own problem is the demo's to report
    found: list[str] = []

    def note(field: str, message: str) -> None:
        found.append(field)
        bad(field, message)

    check_sequence(order, rules, note, "corrects.order")
    return (None if found else order), model
