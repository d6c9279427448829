"""The store's schema as SQLAlchemy 2 declarative models. Alembic migrations create it.

Parts and demos are immutable records keyed by content hash, so re-ingesting a file adds
nothing; models are versioned per name and never overwritten.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class PartRow(Base):
    """A part definition (the validated part file as JSON); its id is fixed to one content."""

    __tablename__ = "parts"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    part_id: Mapped[str] = mapped_column(String(200), unique=True)
    content_hash: Mapped[str] = mapped_column(String(64))
    definition: Mapped[dict[str, Any]] = mapped_column(JSON)
    tasks: Mapped[int] = mapped_column(Integer)
    source_file: Mapped[str] = mapped_column(String(1000))
    stored_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class DemoRow(Base):
    """One demonstrated order of a part's task ids, with where it was read from."""

    __tablename__ = "demos"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    part: Mapped[int] = mapped_column(ForeignKey("parts.id", ondelete="RESTRICT"), index=True)
    sequence: Mapped[str] = mapped_column(Text)  # JSON array of task ids, as hashed
    demonstrator: Mapped[str] = mapped_column(String(200))
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    simulated: Mapped[bool] = mapped_column(Boolean)
    sampler: Mapped[str | None] = mapped_column(String(100))
    source_file: Mapped[str] = mapped_column(String(1000))
    source_line: Mapped[int] = mapped_column(Integer)
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    ingested_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    meta: Mapped[str | None] = mapped_column(Text)  # the demo line's `meta`, compact JSON
    # A reviewer's correction: {"order": the proposed task ids, "model": the proposer's
    # ref, "comment": why}, compact JSON; NULL for a demonstrated order
    corrects: Mapped[str | None] = mapped_column(Text)


class PreferenceRow(Base):
    """An expert's judgement over orders of a part: the orders compared (task ids), the
    indices of the preferred ones best first, who, when, and why (comment)."""

    __tablename__ = "preferences"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    part: Mapped[int] = mapped_column(ForeignKey("parts.id", ondelete="RESTRICT"), index=True)
    orders: Mapped[str] = mapped_column(Text)  # JSON array of task-id arrays, as hashed
    ranking: Mapped[str] = mapped_column(Text)  # JSON array of indices into orders, best first
    reviewer: Mapped[str] = mapped_column(String(200))
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    comment: Mapped[str | None] = mapped_column(Text)
    source: Mapped[str] = mapped_column(String(1000))  # file:line, or the interface it came by
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    stored_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    meta: Mapped[str | None] = mapped_column(Text)


class ModelRow(Base):
    """A trained model: the sections of its model file (format version 1) as columns."""

    __tablename__ = "models"
    __table_args__ = (UniqueConstraint("name", "version", name="uq_models_name_version"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    version: Mapped[int] = mapped_column(Integer)
    format_version: Mapped[int] = mapped_column(Integer)
    features: Mapped[dict[str, Any]] = mapped_column(JSON)
    scaling: Mapped[dict[str, Any]] = mapped_column(JSON)
    reward: Mapped[dict[str, Any]] = mapped_column(JSON)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    training_summary: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class PlanRow(Base):
    """An order planned for a part (by a stored model, or given), with its score."""

    __tablename__ = "plans"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    part: Mapped[int] = mapped_column(ForeignKey("parts.id", ondelete="RESTRICT"), index=True)
    model: Mapped[int | None] = mapped_column(ForeignKey("models.id", ondelete="RESTRICT"))
    sequence: Mapped[list[str]] = mapped_column(JSON)
    score: Mapped[float | None] = mapped_column(Float)
    document: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class MeshRow(Base):
    """A part's mesh file, stored with the part so that any server plans it (keyed by the
    SHA-256 of its bytes: the same mesh uploaded twice is stored once)."""

    __tablename__ = "meshes"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    suffix: Mapped[str] = mapped_column(String(10))  # .stl, .obj, .ply, .off: how to read it
    size: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)
    stored_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class OperationRow(Base):
    """A long-running operation (gRPC Train, StartPlanCell): kept in the store so that any
    replica answers for it. Progress, response and error are the service's serialized
    messages, opaque here."""

    __tablename__ = "operations"
    # Every status poll first ends the active operations whose server went silent, and the
    # server purges ended ones past the retention: a week of them is ~580k rows to scan.
    __table_args__ = (
        Index("ix_operations_state_updated_at", "state", "updated_at"),
        Index("ix_operations_ended_at", "ended_at"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    method: Mapped[str] = mapped_column(String(50))
    request_id: Mapped[str | None] = mapped_column(String(100), unique=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    state: Mapped[str] = mapped_column(String(20))  # queued running succeeded failed cancelled
    runner: Mapped[str] = mapped_column(String(200))  # host:pid of the server running it
    cancel_requested: Mapped[bool] = mapped_column(Boolean)
    progress: Mapped[bytes | None] = mapped_column(LargeBinary)
    response: Mapped[bytes | None] = mapped_column(LargeBinary)
    error: Mapped[bytes | None] = mapped_column(LargeBinary)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    ended_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
