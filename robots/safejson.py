"""JSON for input documents (plans, demo lines): nesting bounded, so a file of ten thousand
brackets is refused with a message instead of a RecursionError in whatever reads it next."""

from __future__ import annotations

import json
from typing import Any

MAX_DEPTH = 64  # nesting levels; a plan file uses four


class TooDeep(ValueError):
    """A document nested deeper than MAX_DEPTH levels."""

    def __init__(self) -> None:
        super().__init__(f"nested deeper than {MAX_DEPTH} levels")


def load_json(text: str | bytes) -> Any:
    """``json.loads`` (raising its JSONDecodeError on bad syntax), or TooDeep."""
    try:
        value = json.loads(text)
    except RecursionError:
        raise TooDeep() from None
    if depth(value) > MAX_DEPTH:
        raise TooDeep()
    return value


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
