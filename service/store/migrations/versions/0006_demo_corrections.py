"""demos.corrects: what a reviewer's corrected order corrected (issue 27)

A demo with `corrects` is an engineer's correction of a proposed order: the proposed order
(task ids) and the model that proposed it, as compact JSON. Older demos have NULL there.

Revision ID: 0006_demo_corrections
Revises: 0005_operations_indexes
Create Date: 2026-12-23
"""

import sqlalchemy as sa
from alembic import op

revision = "0006_demo_corrections"
down_revision = "0005_operations_indexes"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("demos", sa.Column("corrects", sa.Text(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("demos") as batch:
        batch.drop_column("corrects")
