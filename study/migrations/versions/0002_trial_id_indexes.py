"""index the trial of audit rows and playback events

Withdrawing a participant deletes the audit rows and playback events of every trial about their gait, and
deleting a trial (a re-plan) cascades to both tables; without an index on ``trial_id`` each of those
deletes scans the whole table, which on a study of weeks holds every changed answer and every play.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 04:35:00
"""

from __future__ import annotations

from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

INDEXED = ("response_audit", "trial_events")


def upgrade() -> None:
    for table in INDEXED:
        with op.batch_alter_table(table) as batch_op:
            batch_op.create_index(f"ix_{table}_trial_id", ["trial_id"], unique=False)


def downgrade() -> None:
    for table in INDEXED:
        with op.batch_alter_table(table) as batch_op:
            batch_op.drop_index(f"ix_{table}_trial_id")
