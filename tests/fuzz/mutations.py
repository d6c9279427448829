"""Hypothesis strategies that break valid documents the way people and transports do.

Two layers, as in the fuzzing that found issue 13's crashes: edits of the parsed tree
(deleted or duplicated entries, swapped types, huge and non-finite numbers, unicode, deep
nesting), then edits of the text (byte flips, truncation, duplicated or dropped lines, an
alias bomb). Paths are drawn by a random walk from the root, and an edit copies only the
containers on its path, so a document of a hundred thousand numbers costs little more per
case than a small one.
"""

from __future__ import annotations

import copy
import json
import os
from typing import Any

import yaml
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

LONG_CASES = int(os.environ.get("CELLSEQ_FUZZ_CASES", "0"))

HUGE_INT = 10**400
ODD_NUMBERS = st.sampled_from(
    [0, -1, 99, 2**31, 2**63, HUGE_INT, -HUGE_INT, 1e308, -1e308, 1e-308, 5e-324, -0.0, 1e-6]
)
ODD_FLOATS = st.floats(allow_nan=True, allow_infinity=True)
# "²" and "٣": digits to str.isdigit(), the first of which int() refuses, as it refuses
# more than 4,300 digits
ODD_TEXT = st.text(max_size=12) | st.sampled_from(
    ["", " ", "\x00", "é\u202e", "💥" * 50, "nan", "²", "h٣", "9" * 5000]
)


def nested(depth: int) -> Any:
    value: Any = 0
    for k in range(depth):
        value = [value] if k % 2 else {"a": value}
    return value


SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), ODD_NUMBERS, ODD_FLOATS, ODD_TEXT)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=6),
    st.dictionaries(ODD_TEXT, SCALARS, max_size=3),
    st.sampled_from([30, 100]).map(nested),  # deeper: the text edits (Python copies recurse)
)


@st.composite
def _path(draw: st.DrawFn, doc: Any) -> list:
    """Keys from the root to some node, each step uniform over the node's children (so the
    first key is not favoured, as Hypothesis's small-first integers would)."""
    rnd = draw(st.randoms(use_true_random=False))
    path, node = [], doc
    while isinstance(node, dict | list) and len(node) > 0:
        key = rnd.choice(list(node)) if isinstance(node, dict) else rnd.randrange(len(node))
        path.append(key)
        node = node[key]
        if rnd.random() < 1 / 8:  # stop here one time in eight
            break
    return path


def _copied_along(doc: dict | list, keys: list) -> tuple[dict | list, dict | list]:
    """A copy of ``doc`` in which the containers from the root down ``keys`` are copies (the
    rest shared with ``doc``, which an edit there leaves as it was); its root and the last
    of them."""
    root = node = copy.copy(doc)
    for key in keys:
        node[key] = copy.copy(node[key])
        node = node[key]
    return root, node


@st.composite
def mutated_tree(draw: st.DrawFn, doc: Any, edits: int = 3) -> Any:
    """``doc`` with 1 to ``edits`` random edits (``doc`` itself unchanged)."""
    for _ in range(draw(st.integers(1, edits))):
        path = draw(_path(doc))
        if not path:
            return draw(VALUES)
        *up, last = path
        doc, parent = _copied_along(doc, up)
        old = parent[last]
        op = draw(st.sampled_from(["replace", "delete", "duplicate", "scale", "nest"]))
        if op == "delete":
            del parent[last]
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(last, copy.deepcopy(old))
        elif op == "duplicate":
            parent[draw(ODD_TEXT)] = copy.deepcopy(old)
        elif op == "scale" and isinstance(old, int | float) and not isinstance(old, bool):
            factor = st.sampled_from([0, -1, 0.5, 1.5, 10, 1e3, 1e6, 1e300, 1e308])
            try:
                parent[last] = old * draw(factor)
            except OverflowError:  # an int past every float, times a float
                parent[last] = HUGE_INT
        elif op == "nest":
            parent[last] = [old] * draw(st.integers(0, 3))
        else:
            parent[last] = draw(VALUES)
    return doc


@st.composite
def mutated_text(draw: st.DrawFn, text: str) -> str:
    """``text`` unchanged, or with one edit of its characters or lines."""
    edits = ["flip", "truncate", "insert", "line", "bomb", "deep"]
    op = draw(st.sampled_from(["none"] * len(edits) + edits))  # half the cases unchanged
    if op == "none" or not text:
        return text
    at = draw(st.integers(0, len(text) - 1))
    if op == "flip":
        return text[:at] + chr(ord(text[at]) ^ (1 << draw(st.integers(0, 7)))) + text[at + 1 :]
    if op == "truncate":
        return text[:at]
    if op == "insert":
        extra = st.sampled_from(["&a ", "*a", ": x", "{", "]", "9" * 5000, "\t", "\ufeff"])
        return text[:at] + draw(st.text(max_size=8) | extra) + text[at:]
    if op == "line":
        lines = text.splitlines(keepends=True)
        k = draw(st.integers(0, len(lines) - 1))
        copies = draw(st.integers(0, 2))  # dropped, kept, duplicated
        return "".join(lines[:k] + [lines[k]] * copies + lines[k + 1 :])
    if op == "bomb":
        return alias_bomb() + text
    return text[:at] + "[" * 5000 + text[at:]


def alias_bomb(levels: int = 9) -> str:
    """The billion-laughs document: each anchor a list of nine aliases of the one before."""
    lines = ['l0: &l0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"l{k}: &l{k} [{','.join([f'*l{k - 1}'] * 9)}]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


def yaml_documents(doc: dict) -> st.SearchStrategy[str]:
    """YAML text of mutated trees, then mutated text."""
    return mutated_tree(doc).map(_yaml).flatmap(mutated_text)


def json_documents(doc: Any) -> st.SearchStrategy[str]:
    """JSON text of mutated trees (NaN and Infinity included, as Python writes them), then
    mutated text."""
    return mutated_tree(doc).map(_dumps).flatmap(mutated_text)


def _yaml(doc: Any) -> str:
    try:
        return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)
    except RecursionError:  # a nesting too deep for the emitter: write it out
        return "a: " + "[" * 3000 + "]" * 3000 + "\n"


def _dumps(doc: Any) -> str:
    try:
        return json.dumps(doc, separators=(",", ":"))
    except (RecursionError, ValueError):  # a nesting too deep for the encoder: write it out
        return "[" * 3000 + "]" * 3000


def fuzz_settings(short: int, long_share: float = 1.0) -> settings:
    """``short`` cases in the default run (derandomized: the same cases every run), or
    ``long_share`` of $CELLSEQ_FUZZ_CASES fresh random ones (``make fuzz``). Time is checked
    by each test against its stated bound, not by Hypothesis's deadline, which the shared
    CPU trips."""
    return settings(
        max_examples=max(1, round(LONG_CASES * long_share)) if LONG_CASES else short,
        derandomize=not LONG_CASES,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
