"""Fit jobs: a study's fits (and its robots on the hunts' worlds) run by the web app, where each stands and
what it wrote.

Revision ID: 0010
Revises: 0009
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None

ANALYSES = ("passive", "money", "lag", "fog", "robots")
STATES = ("queued", "running", "done", "failed", "cancelled", "interrupted")


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN (" + ", ".join(repr(v) for v in values) + ")"


def upgrade() -> None:
    op.create_table(
        "fit_jobs",
        sa.Column("id", sa.String(32), nullable=False),
        sa.Column("study_id", sa.String(), nullable=False),
        sa.Column("analysis", sa.String(16), nullable=False),
        sa.Column("participants", sa.Text(), nullable=True),
        sa.Column("include_pilot", sa.Boolean(), nullable=False, server_default=sa.false()),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("runner", sa.String(64), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False, server_default="0"),
        sa.Column("cancel_requested", sa.Boolean(), nullable=False, server_default=sa.false()),
        sa.Column("progress", sa.Text(), nullable=True),
        sa.Column("files", sa.Text(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.CheckConstraint(_in("analysis", ANALYSES), name="ck_fit_jobs_analysis"),
        sa.CheckConstraint(_in("state", STATES), name="ck_fit_jobs_state"),
        sa.ForeignKeyConstraint(
            ["study_id"], ["studies.id"], name="fk_fit_jobs_study_id_studies", ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name="pk_fit_jobs"),
    )
    op.create_index("ix_fit_jobs_study_id_created_at", "fit_jobs", ["study_id", "created_at"])


def downgrade() -> None:
    op.drop_index("ix_fit_jobs_study_id_created_at", table_name="fit_jobs")
    op.drop_table("fit_jobs")
