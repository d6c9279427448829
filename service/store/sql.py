"""Dialect-specific SQL the store needs on both SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import Connection, Table
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.sql.dml import Insert


def insert_ignore(conn: Connection, table: Table, unique: list[str]) -> Insert:
    """INSERT ... ON CONFLICT (unique) DO NOTHING: a row another ingest stored is skipped,
    never duplicated and never an error."""
    dialect = postgresql if conn.dialect.name == "postgresql" else sqlite
    return dialect.insert(table).on_conflict_do_nothing(index_elements=unique)


def bulk_insert_ignore(
    conn: Connection,
    table: Table,
    unique: str,
    columns: Sequence[str],
    rows: list[tuple],
    constants: dict[str, Any],
) -> int:
    """`insert_ignore` for many rows through the driver's executemany; the rows inserted.

    Building SQLAlchemy's per-row parameter dicts costs about as much as SQLite's own work, so
    large ingests go straight to the driver; the columns' own bind processors (SQLite's
    datetime text, for one) still convert the values, so rows read back as through the ORM.
    `constants` (the same for every row) are converted once and appended to each row.
    """
    dialect = conn.dialect
    processors = [(i, table.c[c].type.bind_processor(dialect)) for i, c in enumerate(columns)]
    processors = [(i, p) for i, p in processors if p is not None]
    if processors:
        rows = [_convert(row, processors) for row in rows]
    fixed = tuple(_process(table, dialect, c, v) for c, v in constants.items())
    names = [*columns, *constants]
    marks = ", ".join(["?" if dialect.paramstyle == "qmark" else "%s"] * len(names))
    sql = (
        f"INSERT INTO {table.name} ({', '.join(names)}) VALUES ({marks})"
        f" ON CONFLICT ({unique}) DO NOTHING"
    )
    return conn.exec_driver_sql(sql, [row + fixed for row in rows]).rowcount


def _process(table: Table, dialect: Any, column: str, value: Any) -> Any:
    process = table.c[column].type.bind_processor(dialect)
    return value if process is None else process(value)


def _convert(row: tuple, processors: list) -> tuple:
    values = list(row)
    for i, process in processors:
        values[i] = process(values[i])
    return tuple(values)
