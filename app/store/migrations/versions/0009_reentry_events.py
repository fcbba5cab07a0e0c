"""Participant events may be `reentry`: consent agreed again by someone already enrolled (the same
recruitment id, or a browser holding their session), recorded with what they brought and what happened.

Revision ID: 0009
Revises: 0008
"""

from __future__ import annotations

from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None

BEFORE = ("device", "fullscreen", "attention", "debrief")
AFTER = (*BEFORE, "reentry")
NAME = "ck_participant_events_kind"


def _check(kinds: tuple[str, ...]) -> str:
    return "kind IN (" + ", ".join(repr(k) for k in kinds) + ")"


def _replace(kinds: tuple[str, ...]) -> None:
    # A batch: on SQLite it rebuilds participant_events, which is safe because no table refers to it (the
    # table it refers to, participants, is left alone); elsewhere it drops and adds the constraint in place.
    with op.batch_alter_table("participant_events") as batch:
        batch.drop_constraint(NAME, type_="check")
        batch.create_check_constraint(NAME, _check(kinds))


def upgrade() -> None:
    _replace(AFTER)


def downgrade() -> None:
    op.execute("DELETE FROM participant_events WHERE kind = 'reentry'")  # the old constraint refuses them
    _replace(BEFORE)
