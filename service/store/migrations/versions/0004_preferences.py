"""preferences: experts' judgements over orders of a part (issue 14)

Revision ID: 0004_preferences
Revises: 0003_operations
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0004_preferences"
down_revision = "0003_operations"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "preferences",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("part", sa.Integer(), nullable=False),
        sa.Column("orders", sa.Text(), nullable=False),
        sa.Column("ranking", sa.Text(), nullable=False),
        sa.Column("reviewer", sa.String(length=200), nullable=False),
        sa.Column("recorded_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("comment", sa.Text(), nullable=True),
        sa.Column("source", sa.String(length=1000), nullable=False),
        sa.Column("content_hash", sa.String(length=64), nullable=False),
        sa.Column("stored_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("meta", sa.Text(), nullable=True),
        sa.ForeignKeyConstraint(
            ["part"], ["parts.id"], name="fk_preferences_part_parts", ondelete="RESTRICT"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_preferences"),
        sa.UniqueConstraint("content_hash", name="uq_preferences_content_hash"),
    )
    op.create_index("ix_preferences_part", "preferences", ["part"])


def downgrade() -> None:
    op.drop_index("ix_preferences_part", table_name="preferences")
    op.drop_table("preferences")
