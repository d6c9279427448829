"""Problems found in an input file, each naming the file, the line where known, and the field.

Every loader reports all the problems it finds at once, as ``FILE:LINE: field.path: what is
wrong``, so a person fixes a file in one pass.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError


@dataclass(frozen=True)
class Issue:
    file: str
    line: int | None
    field: str
    message: str

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        return (
            f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        )


class FileError(ValueError):
    """An input file that cannot be used; carries every problem found."""

    def __init__(self, issues: list[Issue]):
        self.issues = issues
        super().__init__("\n".join(str(i) for i in issues))


def validation_issues(
    error: ValidationError,
    data: Any,
    file: str,
    lines: dict[str, int] | None = None,
    prefix: tuple = (),
    union_tags: frozenset[str] = frozenset(),
) -> list[Issue]:
    """pydantic's errors as Issues with readable paths (``part.tasks[3].normal``)."""
    issues = []
    for err in error.errors():
        loc = (*prefix, *_without_union_tags(err["loc"], data, union_tags))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        issues.append(Issue(file, nearest_line(lines or {}, loc), dotted(loc), msg))
    return issues


def dotted(loc: Iterable[str | int]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def nearest_line(lines: dict[str, int], loc: tuple) -> int | None:
    """The line of the field, or of its nearest enclosing field that has one."""
    for n in range(len(loc), -1, -1):
        line = lines.get(dotted(loc[:n]))
        if line is not None:
            return line
    return None


def _without_union_tags(loc: tuple, data: Any, tags: frozenset[str]) -> tuple:
    """Drop the tags pydantic puts in paths through tagged unions (``geometry.box.size``)."""
    out, node = [], data
    for part in loc:
        if isinstance(node, dict) and part in tags and part not in node:
            continue
        out.append(part)
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            node = None
    return tuple(out)
