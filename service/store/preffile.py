"""Reading and validating preference records (JSONL), every problem as ``FILE:LINE: field: ...``.

One JSON object per line:

    part         the part's id (stored, or given with --part)
    orders       two or more orders, each every task of the part once in an allowed order
    preferred    index into `orders` of the one preferred          } exactly one of the two
    ranking      indices into `orders`, best first (unlisted: below) }
    reviewer     who judged
    recorded_at  when, ISO-8601 with a time zone
    comment      optional free text (at most MAX_COMMENT characters)
    meta         optional mapping of plain JSON (provenance)

The same part, orders, ranking, reviewer and time is the same preference wherever it came
from (its content hash), so ingesting a file twice stores it once.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from robots.issues import Issue
from service.store.demofile import (
    PartRules,
    check_meta,
    check_name,
    check_sequence,
    check_time,
    show,
)

REQUIRED = ("part", "orders", "reviewer", "recorded_at")
OPTIONAL = ("preferred", "ranking", "comment", "meta")
KNOWN = frozenset(REQUIRED + OPTIONAL)
MAX_ORDERS = 8  # an engineer compares a handful of orders, not a population
MAX_COMMENT = 2000
_compact = json.JSONEncoder(separators=(",", ":")).encode


@dataclass(frozen=True)
class PreferenceRecord:
    """A valid preference, ready to store."""

    part: str
    orders: list[list[str]]
    ranking: list[int]  # indices into orders, best first
    reviewer: str
    recorded_at: datetime  # UTC
    comment: str | None
    line: int
    content_hash: str
    meta: str | None = None

    @property
    def orders_json(self) -> str:
        return _compact(self.orders)

    @property
    def ranking_json(self) -> str:
        return _compact(self.ranking)


def preference_hash(
    part: str, reviewer: str, recorded_at: datetime, orders: list, ranking: list
) -> str:
    """Identity of a preference (module doc); fields joined by a character names cannot hold."""
    key = "\x1f".join(
        (part, reviewer, recorded_at.isoformat(), _compact(orders), _compact(ranking))
    )
    return hashlib.sha256(key.encode()).hexdigest()


def check_preference(
    record: dict[str, Any], file: str, line: int, rules_for: Callable[[str], PartRules | None]
) -> PreferenceRecord | list[Issue]:
    """The record as a PreferenceRecord, or every problem found in it."""
    issues: list[Issue] = []

    def bad(field: str, message: str) -> None:
        issues.append(Issue(file, line, field, message))

    for key in sorted(record.keys() - KNOWN):
        bad(key, "unknown field")
    for key in REQUIRED:
        if key not in record:
            bad(key, "missing")
    part, reviewer = record.get("part"), record.get("reviewer")
    for key, value in (("part", part), ("reviewer", reviewer)):
        if key in record and not (isinstance(value, str) and value.strip()):
            bad(key, f"expected a non-empty string, got {show(value)}")
    if isinstance(reviewer, str):
        check_name(reviewer, "reviewer", bad)
    recorded = check_time(record["recorded_at"], bad) if "recorded_at" in record else None
    comment = record.get("comment")
    if comment is not None and not isinstance(comment, str):
        bad("comment", f"expected a string, got {show(comment)}")
    elif isinstance(comment, str) and len(comment) > MAX_COMMENT:
        bad("comment", f"{len(comment)} characters; at most {MAX_COMMENT}")
    meta = check_meta(record["meta"], bad) if "meta" in record else None
    orders = _orders(record, part, rules_for, bad)
    ranking = _ranking(record, len(orders) if orders else None, bad)
    if issues:
        return issues
    assert isinstance(part, str) and isinstance(reviewer, str)
    assert recorded is not None and orders is not None and ranking is not None
    return PreferenceRecord(
        part=part,
        orders=orders,
        ranking=ranking,
        reviewer=reviewer,
        recorded_at=recorded,
        comment=comment,
        line=line,
        content_hash=preference_hash(part, reviewer, recorded, orders, ranking),
        meta=meta,
    )


def _orders(
    record: dict[str, Any],
    part: Any,
    rules_for: Callable[[str], PartRules | None],
    bad: Callable[[str, str], None],
) -> list[list[str]] | None:
    """The compared orders, each checked against the part; None when any is wrong."""
    if "orders" not in record:
        return None
    orders = record["orders"]
    if not isinstance(orders, list) or not 2 <= len(orders) <= MAX_ORDERS:
        bad("orders", f"expected 2 to {MAX_ORDERS} orders (lists of task ids), got {show(orders)}")
        return None
    named = isinstance(part, str) and bool(part.strip())
    rules = rules_for(part) if named else None
    if named and rules is None:
        bad("part", f"unknown part {part!r}: neither stored nor among the part files given")
    ok = True
    for i, order in enumerate(orders):
        field = f"orders[{i}]"
        if not isinstance(order, list) or not all(isinstance(t, str) for t in order):
            bad(field, f"expected a list of task ids (strings), got {show(order)}")
            ok = False
        elif rules is not None:
            found: list[str] = []

            def note(f: str, message: str, found: list[str] = found) -> None:
                found.append(f)
                bad(f, message)

            check_sequence(order, rules, note, field)
            ok = ok and not found
    if not ok or rules is None:
        return None
    for i, order in enumerate(orders):
        if order in orders[:i]:
            first = orders.index(order)
            bad(f"orders[{i}]", f"the same order as orders[{first}]: compare different orders")
            ok = False
    return orders if ok else None


def _ranking(
    record: dict[str, Any], count: int | None, bad: Callable[[str, str], None]
) -> list[int] | None:
    """`preferred` or `ranking` as indices best first; None when missing or wrong."""
    has_pick, has_rank = "preferred" in record, "ranking" in record
    if has_pick == has_rank:
        bad("preferred", "give exactly one of 'preferred' (an index) or 'ranking' (indices)")
        return None
    field = "preferred" if has_pick else "ranking"
    value = record[field]
    ranking = [value] if has_pick else value
    if not isinstance(ranking, list) or not ranking:
        bad(field, f"expected a non-empty list of order indices, got {show(value)}")
        return None
    if not all(type(i) is int for i in ranking):
        bad(field, f"expected order indices (integers), got {show(value)}")
        return None
    if len(set(ranking)) < len(ranking):
        bad(field, f"an order is ranked twice: {show(value)}")
        return None
    if count is not None and any(not 0 <= i < count for i in ranking):
        bad(field, f"indices must lie in 0..{count - 1} (the {count} orders), got {show(value)}")
        return None
    return ranking
