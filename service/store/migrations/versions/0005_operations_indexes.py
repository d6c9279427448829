"""operations: indexes for the status poll's expiry scan and the retention purge

Revision ID: 0005_operations_indexes
Revises: 0004_preferences
Create Date: 2026-12-16
"""

from alembic import op

revision = "0005_operations_indexes"
down_revision = "0004_preferences"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_index("ix_operations_state_updated_at", "operations", ["state", "updated_at"])
    op.create_index("ix_operations_ended_at", "operations", ["ended_at"])


def downgrade() -> None:
    op.drop_index("ix_operations_ended_at", table_name="operations")
    op.drop_index("ix_operations_state_updated_at", table_name="operations")
