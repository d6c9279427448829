"""How every `cellseq` command reports bad input (each problem on stderr, exit 2) and a
store that fails under it (one line, exit 1)."""

from __future__ import annotations

import json
import sys
from typing import NoReturn

import typer
from typer.core import TyperGroup

from robots.issues import FileError


def fail_input(e: Exception, as_json: bool) -> NoReturn:
    """Every problem of `e` (a FileError's issues, else its message) on stderr, and with
    --json one document {"valid": false, "errors": [...]} on stdout; exit 2."""
    lines = [str(i) for i in e.issues] if isinstance(e, FileError) else [str(e)]
    if as_json:
        print(json.dumps({"valid": False, "errors": lines}, indent=2))
    for line in lines:
        print(line, file=sys.stderr)
    raise typer.Exit(2)


def store_failure(e: Exception) -> str | None:
    """The line that reports `e` when it is the store's database failing (SQLAlchemy's
    errors: a refused connection, a file that is no database), else None. SQLAlchemy is
    looked up, not imported: a command that never loaded it cannot have raised one."""
    errors = sys.modules.get("sqlalchemy.exc")
    if errors is None or not isinstance(e, errors.SQLAlchemyError):
        return None
    first = (str(e).splitlines() or [""])[0]
    return f"store failure: {type(e).__name__}: {first}".rstrip(": ")


class ReportStoreFailures(TyperGroup):
    """The commands' group: a store failure that a command did not report itself ends it
    with its line on stderr and exit 1, not a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except Exception as e:
            line = store_failure(e)
            if line is None:
                raise
            print(line, file=sys.stderr)
            raise typer.Exit(1) from e
