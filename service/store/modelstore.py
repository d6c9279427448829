"""Trained models in the store: saved under a name with the next version, never overwritten.

A model is referred to as ``NAME`` (its latest version) or ``NAME@VERSION``. The row keeps
the sections of the model file (docs/sequencing.md, format version 1) as columns, so
`model_document` rebuilds a file that `sequencing.Model.from_dict` reads back exactly.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Row, func, select
from sqlalchemy.exc import IntegrityError

from sequencing.model import FORMAT, Model
from service.store.db import Store, StoreError
from service.store.tables import ModelRow

NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,199}$")
SAVE_ATTEMPTS = 5
REFIT_FOR = "refit_for"  # a refit's training summary: the answer it was refitted after
MODELS = ModelRow.__table__


@dataclass(frozen=True)
class ModelInfo:
    name: str
    version: int
    created_at: datetime
    reward: str
    features: list[str]
    train_demos: int
    validation_log_likelihood: float | None

    @property
    def ref(self) -> str:
        return f"{self.name}@{self.version}"

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "version": self.version,
            "ref": self.ref,
            "created_at": self.created_at.isoformat(timespec="seconds"),
            "reward": self.reward,
            "features": self.features,
            "train_demos": self.train_demos,
            "validation_log_likelihood_per_demo": self.validation_log_likelihood,
        }


def parse_ref(ref: str) -> tuple[str, int | None]:
    """``NAME`` -> (NAME, None); ``NAME@3`` -> (NAME, 3); StoreError otherwise."""
    name, at, version = ref.partition("@")
    # ASCII digits, at most 9 (isdigit() alone passes "²"; int() refuses 4,300 digits)
    numbered = version.isascii() and version.isdigit() and len(version) <= 9
    if not NAME.match(name) or (at and not numbered) or (at and int(version) < 1):
        raise StoreError(f"model {ref!r}: expected NAME or NAME@VERSION (a version from 1)")
    return name, int(version) if at else None


def save_model(
    store: Store,
    model: Model,
    name: str,
    training_summary: dict[str, Any] | None = None,
    refit_for: str | None = None,
) -> int:
    """Store `model` as the next version of `name`; returns that version. With `refit_for`
    (the content hash of the answer the model was refitted after, kept in its training
    summary), a version of `name` already stored for that answer is returned instead and
    nothing stored: a retried answer refits once, also when two retries race."""
    if not NAME.match(name) or "@" in name:
        raise StoreError(f"model name {name!r}: letters, digits, '.', '_', '-' (max 200)")
    doc = model.to_dict()
    row = {
        "name": name,
        "format_version": doc["format_version"],
        "features": doc["features"],
        "scaling": doc["scaling"],
        "reward": doc["reward"],
        "metrics": doc["training"],
        "data": doc["data"],
        "training_summary": {
            **(training_summary or {}),
            **({REFIT_FOR: refit_for} if refit_for else {}),
        },
        "created_at": datetime.fromisoformat(doc["created_at"]).astimezone(UTC),
    }
    for attempt in range(SAVE_ATTEMPTS):
        try:
            with store.write() as conn:
                done = _refit_version(conn, name, refit_for) if refit_for else None
                if done is not None:
                    return done
                latest = conn.scalar(
                    select(func.max(MODELS.c.version)).where(MODELS.c.name == name)
                )
                version = (latest or 0) + 1
                conn.execute(MODELS.insert(), [{**row, "version": version}])
            return version
        except IntegrityError:  # another process saved the same version first: take the next
            if attempt == SAVE_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


def refit_version(store: Store, name: str, answer: str) -> int | None:
    """The version of `name` stored as the refit after the answer of this content hash."""
    with store.read() as conn:
        return _refit_version(conn, name, answer)


def _refit_version(conn: Connection, name: str, answer: str) -> int | None:
    rows = conn.execute(
        select(MODELS.c.version, MODELS.c.training_summary).where(MODELS.c.name == name)
    ).all()
    return next(
        (r.version for r in rows if (r.training_summary or {}).get(REFIT_FOR) == answer), None
    )


def _row(conn: Connection, ref: str) -> Row:
    name, version = parse_ref(ref)
    query = select(MODELS).where(MODELS.c.name == name)
    query = query.where(MODELS.c.version == version) if version else query
    row = conn.execute(query.order_by(MODELS.c.version.desc()).limit(1)).first()
    if row is None:
        known = conn.scalars(select(MODELS.c.version).where(MODELS.c.name == name)).all()
        versions = f" (versions: {', '.join(map(str, sorted(known)))})" if known else ""
        raise StoreError(f"model {ref!r} is not in the store{versions}")
    return row


def _info(row: Row) -> ModelInfo:
    return ModelInfo(
        name=row.name,
        version=row.version,
        created_at=row.created_at,
        reward=row.reward["kind"],
        features=list(row.features["names"]),
        train_demos=int(row.data.get("train_demos", 0)),
        validation_log_likelihood=row.metrics.get("validation_log_likelihood_per_demo"),
    )


def model_document(row: Row) -> dict[str, Any]:
    """The model file (format version 1) the row was saved from."""
    return {
        "format": FORMAT,
        "format_version": row.format_version,
        "created_at": row.created_at.astimezone(UTC).isoformat(timespec="seconds"),
        "features": row.features,
        "scaling": row.scaling,
        "reward": row.reward,
        "training": row.metrics,
        "data": row.data,
    }


def load_model(store: Store, ref: str) -> Model:
    """The model ``NAME`` (latest) or ``NAME@VERSION``; StoreError if there is none."""
    with store.read() as conn:
        row = _row(conn, ref)
    return Model.from_dict(
        model_document(row), source=f"{store.url} model {row.name}@{row.version}"
    )


def list_models(store: Store) -> list[ModelInfo]:
    """Every stored model version, by name then version."""
    with store.read() as conn:
        rows = conn.execute(select(MODELS).order_by(MODELS.c.name, MODELS.c.version)).all()
    return [_info(r) for r in rows]


def show_model(store: Store, ref: str) -> dict[str, Any]:
    """One version: its summary, the training summary given when it was saved, the model file."""
    with store.read() as conn:
        row = _row(conn, ref)
    return {
        **_info(row).to_json(),
        "training_summary": row.training_summary,
        "model": model_document(row),
    }


def export_model(store: Store, ref: str, path: Path) -> ModelInfo:
    """Write the model file of `ref` to `path` (readable by `sequencing.Model.load`)."""
    with store.read() as conn:
        row = _row(conn, ref)
    path.write_text(json.dumps(model_document(row), indent=2) + "\n")
    return _info(row)
