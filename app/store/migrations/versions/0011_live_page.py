"""Participants have `live_page` (the one page, a tab's load, that may run the study now) and
`completion_code` (their own, when the protocol asks for one each); participant events may be `page` (the
study opened in a second tab or browser while another held it, and whether it took over).

Revision ID: 0011
Revises: 0010
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0011"
down_revision = "0010"
branch_labels = None
depends_on = None

BEFORE = ("device", "fullscreen", "attention", "debrief", "reentry")
AFTER = (*BEFORE, "page")
NAME = "ck_participant_events_kind"


def _check(kinds: tuple[str, ...]) -> str:
    return "kind IN (" + ", ".join(repr(k) for k in kinds) + ")"


def _replace(kinds: tuple[str, ...]) -> None:
    # as in 0009: on SQLite the batch rebuilds participant_events (no table refers to it)
    with op.batch_alter_table("participant_events") as batch:
        batch.drop_constraint(NAME, type_="check")
        batch.create_check_constraint(NAME, _check(kinds))


def upgrade() -> None:
    # plain ADD COLUMN (no batch): a rebuild of participants would cascade into the tables that refer to it
    op.add_column("participants", sa.Column("live_page", sa.String(32), nullable=True))
    op.add_column("participants", sa.Column("completion_code", sa.String(80), nullable=True))
    _replace(AFTER)


def downgrade() -> None:
    op.execute("DELETE FROM participant_events WHERE kind = 'page'")  # the old constraint refuses them
    _replace(BEFORE)
    op.drop_column("participants", "completion_code")
    op.drop_column("participants", "live_page")
