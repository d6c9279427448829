"""Dialect-specific SQL the store needs on both SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import Connection, Table
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.sql.dml import Insert


def insert_ignore(conn: Connection, table: Table, unique: list[str]) -> Insert:
    """INSERT ... ON CONFLICT (unique) DO NOTHING: a row another ingest stored is skipped,
    never duplicated and never an error."""
    dialect = postgresql if conn.dialect.name == "postgresql" else sqlite
    return dialect.insert(table).on_conflict_do_nothing(index_elements=unique)


def bulk_insert_ignore(
    conn: Connection, table: Table, unique: str, columns: Sequence[str], rows: list[tuple]
) -> int:
    """`insert_ignore` for many rows through the driver's executemany; the rows inserted.

    Building SQLAlchemy's per-row parameter dicts costs about as much as SQLite's own work, so
    large ingests go straight to the driver; the columns' own bind processors (SQLite's
    datetime text, for one) still convert the values, so rows read back as through the ORM.
    """
    processors = [(i, table.c[c].type.bind_processor(conn.dialect)) for i, c in enumerate(columns)]
    processors = [(i, p) for i, p in processors if p is not None]
    if processors:
        rows = [_convert(row, processors) for row in rows]
    marks = ", ".join(["?" if conn.dialect.paramstyle == "qmark" else "%s"] * len(columns))
    sql = (
        f"INSERT INTO {table.name} ({', '.join(columns)}) VALUES ({marks})"
        f" ON CONFLICT ({unique}) DO NOTHING"
    )
    return conn.exec_driver_sql(sql, rows).rowcount


def _convert(row: tuple, processors: list) -> tuple:
    values = list(row)
    for i, process in processors:
        values[i] = process(values[i])
    return tuple(values)
