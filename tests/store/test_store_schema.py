"""The schema: migrations run from code to head, match the models, and foreign keys hold."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError

from service.store import open_store, resolve_url
from service.store.db import ENV_VAR, current_revision, default_path, head_revision
from service.store.tables import Base


def test_opening_upgrades_to_head_and_matches_the_models(db_url: str):
    store = open_store(db_url)
    with store.read() as conn:
        assert current_revision(conn) == head_revision() != ""
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    open_store(db_url).close()  # opening again is a no-op
    store.close()


def test_foreign_keys_are_enforced(db_url: str):
    store = open_store(db_url)
    now = datetime.now(UTC)
    with pytest.raises(IntegrityError), store.write() as conn:
        conn.execute(
            text(
                "INSERT INTO plans (part, model, sequence, created_at) "
                "VALUES (999, NULL, '[]', :now)"
            ),
            {"now": now},
        )
    with store.read() as conn:
        assert conn.execute(text("SELECT count(*) FROM plans")).scalar_one() == 0
    store.close()


def test_where_the_store_is(monkeypatch: pytest.MonkeyPatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert default_path() == tmp_path / "cellseq" / "cellseq.db"
    assert resolve_url(None).database == str(tmp_path / "cellseq" / "cellseq.db")
    monkeypatch.setenv(ENV_VAR, "postgresql://u@h/db")
    assert resolve_url(None).drivername == "postgresql+psycopg"
    assert resolve_url(str(tmp_path / "x.db")).database == str(tmp_path / "x.db")
