"""How a failing database is reported, in one line: for the CLI's errors and the review page."""

from __future__ import annotations

import sqlite3
import sys


def store_failure(e: Exception) -> str | None:
    """The line that reports `e` when it is the store's database failing (SQLAlchemy's
    errors, or sqlite3's where a store was only looked into: a refused connection, a file
    that is no database), else None. SQLAlchemy is looked up, not imported: a command that
    never loaded it cannot have raised one."""
    errors = sys.modules.get("sqlalchemy.exc")
    failing = (sqlite3.Error,) if errors is None else (sqlite3.Error, errors.SQLAlchemyError)
    if not isinstance(e, failing):
        return None
    first = (str(e).splitlines() or [""])[0]
    return f"store failure: {type(e).__name__}: {first}".rstrip(": ")
