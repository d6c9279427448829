"""JSON for input documents (plans, demo lines): nesting and number lengths bounded, so a
file of ten thousand brackets or a 5,000-digit number is refused with a message instead of
a RecursionError or ValueError in whatever reads it next."""

from __future__ import annotations

import json
from typing import Any

MAX_DEPTH = 64  # nesting levels; a plan file uses four
MAX_DIGITS = 1000  # in an integer; Python refuses to read past 4,300


class BadDocument(ValueError):
    """A document nested deeper than MAX_DEPTH levels or with an over-long integer."""


def load_json(text: str | bytes) -> Any:
    """``json.loads`` (raising its JSONDecodeError on bad syntax), or BadDocument."""
    try:
        value = json.loads(text, parse_int=_integer)
    except RecursionError:
        raise BadDocument(f"nested deeper than {MAX_DEPTH} levels") from None
    if _openings(text) > MAX_DEPTH and depth(value) > MAX_DEPTH:
        raise BadDocument(f"nested deeper than {MAX_DEPTH} levels")
    return value


def _openings(text: str | bytes) -> int:
    """The '[' and '{' in the text (within strings too): no document nests deeper, so one with
    at most MAX_DEPTH of them, as every demo line, needs no walk of what it parsed to."""
    if isinstance(text, bytes):
        return text.count(b"[") + text.count(b"{")
    return text.count("[") + text.count("{")


def _integer(digits: str) -> int:
    if len(digits) > MAX_DIGITS:
        raise BadDocument(f"an integer of {len(digits)} digits (at most {MAX_DIGITS})")
    return int(digits)


def depth(value: Any) -> int:
    """Nesting levels of lists and objects (a scalar is 0), counted without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            node = node.values()
        elif not isinstance(node, list):
            continue
        deepest = max(deepest, level + 1)
        if deepest > MAX_DEPTH:
            return deepest
        stack.extend((child, level + 1) for child in node if isinstance(child, dict | list))
    return deepest
