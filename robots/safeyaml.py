"""YAML for input files: safe types only, no aliases, no duplicate keys, bounded nesting.

An alias lets a 200-byte file expand to gigabytes (the "billion laughs" bomb), and a
duplicate key silently drops one of two values; neither has a use in a cell or part file,
so both are refused with the line they are on. The document is composed once (libyaml,
aliases still shared nodes, nothing expanded), checked while its field-to-line index is
built, and only then constructed.
"""

from __future__ import annotations

from typing import Any

import yaml

from robots.issues import FileError, Issue, dotted

# libyaml's loader where PyYAML was built with it (the wheels are): ten times the pure one.
LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
MAX_DEPTH = 64  # nesting levels; a cell file uses six
MAX_DIGITS = 1000  # in an integer; Python refuses to read past 4,300
INT_TAG = "tag:yaml.org,2002:int"


def load_yaml(text: str, file: str) -> tuple[Any, dict[str, int]]:
    """The document and its field-to-line index (``part.tasks[3].normal`` → 1-based line);
    raises FileError with every alias, duplicate key or nesting problem, or the syntax error."""
    try:
        node = yaml.compose(text, Loader=LOADER)
    except yaml.YAMLError as e:
        raise FileError([_syntax_issue(e, file)]) from e
    lines, issues = _index(node, file)
    if issues:
        raise FileError(issues)
    try:
        data = LOADER("").construct_document(node) if node is not None else None
    except yaml.YAMLError as e:
        raise FileError([_syntax_issue(e, file)]) from e
    return data, lines


def _syntax_issue(error: yaml.YAMLError, file: str) -> Issue:
    mark = getattr(error, "problem_mark", None)
    line = mark.line + 1 if mark is not None else None
    problem = getattr(error, "problem", None) or str(error)
    return Issue(file, line, "", f"invalid YAML: {problem}")


def _index(root: yaml.Node | None, file: str) -> tuple[dict[str, int], list[Issue]]:
    """Every field path's line, walked in document order without recursion; a node met a
    second time is an alias (YAML defines an anchor before any alias to it)."""
    lines: dict[str, int] = {}
    issues: list[Issue] = []
    seen: set[int] = set()
    # (node, path, the line of its key or None, its parent's line)
    stack: list[tuple[yaml.Node, tuple, int | None, int]] = []
    if root is not None:
        stack.append((root, (), None, root.start_mark.line + 1))
    while stack:
        node, loc, key_line, parent_line = stack.pop()
        field = dotted(loc)
        if id(node) in seen:
            anchor = node.start_mark.line + 1
            message = f"YAML aliases are not allowed (anchor on line {anchor})"
            issues.append(Issue(file, key_line or parent_line, field, message))
            continue
        seen.add(id(node))
        line = key_line or node.start_mark.line + 1
        lines.setdefault(field, line)
        if len(loc) > MAX_DEPTH:
            issues.append(Issue(file, line, field, f"nested deeper than {MAX_DEPTH} levels"))
            continue
        children = []
        if node.tag == INT_TAG and len(node.value) > MAX_DIGITS:
            message = f"an integer of {len(node.value)} digits (at most {MAX_DIGITS})"
            issues.append(Issue(file, line, field, message))
        elif isinstance(node, yaml.MappingNode):
            first: dict[tuple[str, str], int] = {}
            for key, value in node.value:
                at = key.start_mark.line + 1
                if not isinstance(key, yaml.ScalarNode):
                    issues.append(Issue(file, at, field, "keys must be plain names"))
                elif (key.tag, key.value) in first:
                    where = first[(key.tag, key.value)]
                    message = f"duplicate key {key.value!r} (first on line {where})"
                    issues.append(Issue(file, at, dotted((*loc, key.value)), message))
                else:
                    first[(key.tag, key.value)] = at
                    children.append((value, (*loc, key.value), at, line))
        elif isinstance(node, yaml.SequenceNode):
            children = [(value, (*loc, i), None, line) for i, value in enumerate(node.value)]
        stack.extend(reversed(children))
    issues.sort(key=lambda i: i.line or 0)
    return lines, issues
