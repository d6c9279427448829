"""Opening the store: the engine, transactions, and upgrading to the schema head (where the
store lives is service.store.location's).

SQLite (the embedded default) needs three things SQLAlchemy does not do by default: foreign
keys switched on per connection, WAL so readers do not wait for an ingest, and write
transactions that take the write lock at BEGIN (IMMEDIATE): a deferred transaction that reads
first and then writes can fail at once with "database is locked" instead of waiting its turn
when two ingests run together.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from alembic.script.revision import ResolutionError
from sqlalchemy import Connection, Engine, create_engine, event, text
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, NoSuchModuleError

from service.store.location import (
    BUSY_TIMEOUT_MS,
    ENV_VAR,
    StoreError,
    default_path,
    missing_store,
    sqlite_file,
    store_value,
)

__all__ = [  # where the store lives and its error are service.store.location's, shown here too
    "ENV_VAR",
    "Store",
    "StoreError",
    "alembic_config",
    "current_revision",
    "default_path",
    "head_revision",
    "open_store",
    "resolve_url",
    "upgrade_to_head",
]

MIGRATIONS = Path(__file__).parent / "migrations"
CACHE_KIB = 64 * 1024  # page cache per connection: a 100k-demo ingest's indexes stay in memory
_PG_MIGRATION_LOCK = 0x63656C6C  # any constant: serialises schema upgrades across processes


def resolve_url(db: str | None = None) -> URL:
    """The store URL: `db` (--db), else $CELLSEQ_DB, else the default SQLite file.

    A value without ``://`` is a SQLite file path; ``postgresql://`` uses psycopg 3.
    """
    value = store_value(db)
    path = sqlite_file(value)
    if path is not None:
        return URL.create("sqlite", database=str(path))
    try:
        url = make_url(value)
    except ArgumentError as e:
        raise StoreError(f"--db: not a database URL: {value!r}") from e
    if url.drivername in ("postgresql", "postgres"):
        url = url.set(drivername="postgresql+psycopg")
    return url


@dataclass
class Store:
    """An open store. `read()` and `write()` each give one transaction on one connection."""

    engine: Engine

    @property
    def is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    @property
    def url(self) -> str:
        return self.engine.url.render_as_string(hide_password=True)

    @contextmanager
    def read(self) -> Iterator[Connection]:
        with self.engine.connect() as conn, conn.begin():
            yield conn

    @contextmanager
    def write(self) -> Iterator[Connection]:
        """One transaction: committed when the block ends, rolled back on any exception."""
        with self.engine.connect() as conn:
            if self.is_sqlite:
                conn.execution_options(sqlite_begin="IMMEDIATE")
            with conn.begin():
                yield conn

    def close(self) -> None:
        self.engine.dispose()


def open_store(db: str | None = None, upgrade: bool = True, must_exist: bool = False) -> Store:
    """Open the store and bring its schema to the latest migration.

    A SQLite file is created where missing unless `must_exist`: commands that only read
    (train from the store, sequence a stored part, list models) pass it, so that nothing
    appears at the default location unless a command was asked to store something.
    """
    url = resolve_url(db)
    try:
        if url.get_backend_name() == "sqlite":
            if url.database and url.database != ":memory:":
                path = Path(url.database)
                if must_exist and not path.is_file():
                    raise missing_store(path)
                path.parent.mkdir(parents=True, exist_ok=True)
            engine = create_engine(url, connect_args={"timeout": BUSY_TIMEOUT_MS / 1000})
            _sqlite_setup(engine)
        else:
            engine = create_engine(url, pool_pre_ping=True)
    except (NoSuchModuleError, ArgumentError) as e:
        raise StoreError(f"--db: unsupported database URL {url!r}: {e}") from e
    store = Store(engine)
    if upgrade:
        try:
            upgrade_to_head(store)
        except BaseException:  # a database that cannot be used: no pool left behind
            engine.dispose()
            raise
    return store


def _sqlite_setup(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record) -> None:
        dbapi_conn.isolation_level = None  # SQLAlchemy, not pysqlite, issues BEGIN
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute(f"PRAGMA cache_size=-{CACHE_KIB}")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn: Connection) -> None:
        conn.exec_driver_sql(f"BEGIN {conn.get_execution_options().get('sqlite_begin', '')}")


def alembic_config(conn: Connection | None = None) -> Config:
    """Alembic's configuration, made in code: migrations run from the library, never by hand."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    if conn is not None:
        config.attributes["connection"] = conn
    return config


def head_revision() -> str:
    return ScriptDirectory.from_config(alembic_config()).get_current_head() or ""


def current_revision(conn: Connection) -> str | None:
    return MigrationContext.configure(conn).get_current_revision()


def upgrade_to_head(store: Store) -> None:
    """Run the pending migrations in one transaction, one process at a time."""
    head = head_revision()
    with store.read() as conn:
        if current_revision(conn) == head:
            return
    with store.write() as conn:
        if store.engine.dialect.name == "postgresql":
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_MIGRATION_LOCK})
        current = current_revision(conn)
        if current == head:
            return
        try:
            ScriptDirectory.from_config(alembic_config()).get_revision(current)
        except ResolutionError as e:
            raise StoreError(
                f"store {store.url} is at schema revision {current}, which this cellseq does not "
                "know (made by a newer version?)"
            ) from e
        command.upgrade(alembic_config(conn), "head")
