"""walk previews are jobs of the worker: a job may name the participant whose walk it previews

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 10:20:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch_op:
        batch_op.add_column(sa.Column("participant_id", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(batch_op.f("fk_jobs_participant_id_participants"), "participants",
                                    ["participant_id"], ["id"], ondelete="CASCADE")
        batch_op.create_index(batch_op.f("ix_jobs_participant_id"), ["participant_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch_op:
        batch_op.drop_index(batch_op.f("ix_jobs_participant_id"))
        batch_op.drop_constraint(batch_op.f("fk_jobs_participant_id_participants"), type_="foreignkey")
        batch_op.drop_column("participant_id")
