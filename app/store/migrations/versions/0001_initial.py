"""The initial schema: studies, participants, sessions, episodes, step rows, decisions, passive trials,
app config.

Revision ID: 0001
Revises:
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TZ = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "app_config",
        sa.Column("key", sa.String(), nullable=False),
        sa.Column("value", sa.Text(), nullable=False),
        sa.PrimaryKeyConstraint("key", name="pk_app_config"),
    )
    op.create_table(
        "studies",
        sa.Column("id", sa.String(), nullable=False),
        sa.Column("name", sa.Text(), nullable=False),
        sa.Column("protocol", sa.Text(), nullable=False),
        sa.Column("is_open", sa.Boolean(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_studies"),
    )
    op.create_table(
        "participants",
        sa.Column("id", sa.String(), nullable=False),
        sa.Column("study_id", sa.String(), nullable=False),
        sa.Column("external_pid", sa.Text(), nullable=True),
        sa.Column("group", sa.String(), nullable=True),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("consented_at", TZ, nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_participants"),
        sa.ForeignKeyConstraint(
            ["study_id"], ["studies.id"], name="fk_participants_study_id_studies", ondelete="CASCADE"
        ),
    )
    op.create_index("ix_participants_study_id_external_pid", "participants", ["study_id", "external_pid"])
    op.create_table(
        "sessions",
        sa.Column("id", sa.String(32), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("label", sa.Text(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.Column("finished_at", TZ, nullable=True),
        sa.Column("meta", sa.Text(), nullable=False),
        sa.Column("study_id", sa.String(), nullable=True),
        sa.Column("participant_id", sa.String(), nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_sessions"),
        sa.CheckConstraint("kind IN ('watch', 'import', 'run', 'participant')", name="ck_sessions_kind"),
        sa.ForeignKeyConstraint(["study_id"], ["studies.id"], name="fk_sessions_study_id_studies"),
        sa.ForeignKeyConstraint(
            ["participant_id"], ["participants.id"], name="fk_sessions_participant_id_participants"
        ),
    )
    op.create_index("ix_sessions_created_at", "sessions", ["created_at"])
    op.create_index("ix_sessions_kind_created_at", "sessions", ["kind", "created_at"])
    op.create_index("ix_sessions_study_id_created_at", "sessions", ["study_id", "created_at"])
    op.create_index("ix_sessions_participant_id", "sessions", ["participant_id"])
    op.create_table(
        "episodes",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("session_id", sa.String(32), nullable=False),
        sa.Column("index", sa.Integer(), nullable=False),
        sa.Column("scenario_id", sa.String(), nullable=False),
        sa.Column("condition", sa.String(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("agent_name", sa.String(), nullable=False),
        sa.Column("header_row", sa.Text(), nullable=False),
        sa.Column("end_reason", sa.String(), nullable=True),
        sa.Column("end_row", sa.Text(), nullable=True),
        sa.Column("steps", sa.Integer(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_episodes"),
        sa.UniqueConstraint("session_id", "index", name="uq_episodes_session_id_index"),
        sa.ForeignKeyConstraint(
            ["session_id"], ["sessions.id"], name="fk_episodes_session_id_sessions", ondelete="CASCADE"
        ),
    )
    op.create_table(
        "step_rows",
        sa.Column("episode_id", sa.Integer(), nullable=False),
        sa.Column("k", sa.Integer(), nullable=False),
        sa.Column("t_s", sa.Double(), nullable=False),
        sa.Column("mode", sa.String(), nullable=True),
        sa.Column("J", sa.Integer(), nullable=False),
        sa.Column("B", sa.Double(), nullable=False),
        sa.Column("row", sa.Text(), nullable=False),
        sa.PrimaryKeyConstraint("episode_id", "k", name="pk_step_rows"),
        sa.ForeignKeyConstraint(
            ["episode_id"], ["episodes.id"], name="fk_step_rows_episode_id_episodes", ondelete="CASCADE"
        ),
    )
    op.create_table(
        "decisions",
        sa.Column("episode_id", sa.Integer(), nullable=False),
        sa.Column("k", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("target", sa.String(), nullable=False),
        sa.Column("accepted", sa.Boolean(), nullable=False),
        sa.Column("code", sa.String(), nullable=True),
        sa.Column("feature", sa.String(), nullable=True),
        sa.Column("value", sa.String(), nullable=True),
        sa.Column("label", sa.String(), nullable=True),
        sa.Column("correct", sa.Boolean(), nullable=True),
        sa.Column("info_bits", sa.Double(), nullable=False),
        sa.PrimaryKeyConstraint("episode_id", "k", name="pk_decisions"),
        sa.ForeignKeyConstraint(
            ["episode_id", "k"],
            ["step_rows.episode_id", "step_rows.k"],
            name="fk_decisions_episode_id_k_step_rows",
            ondelete="CASCADE",
        ),
        sa.CheckConstraint("kind IN ('observe', 'classify')", name="ck_decisions_kind"),
    )
    op.create_table(
        "passive_trials",
        sa.Column("id", sa.String(128), nullable=False),
        sa.Column("session_id", sa.String(32), nullable=False),
        sa.Column("phase", sa.String(), nullable=False),
        sa.Column("block", sa.Integer(), nullable=False),
        sa.Column("trial", sa.Integer(), nullable=False),
        sa.Column("left_cues", sa.Text(), nullable=False),
        sa.Column("right_cues", sa.Text(), nullable=False),
        sa.Column("correct_side", sa.String(8), nullable=False),
        sa.Column("response", sa.String(8), nullable=True),
        sa.Column("rt_ms", sa.Double(), nullable=True),
        sa.Column("deadline_ms", sa.Double(), nullable=True),
        sa.Column("timed_out", sa.Boolean(), nullable=False),
        sa.Column("feedback", sa.Boolean(), nullable=False),
        sa.Column("created_at", TZ, nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_passive_trials"),
        sa.CheckConstraint("correct_side IN ('left', 'right')", name="ck_passive_trials_correct_side"),
        sa.CheckConstraint(
            "response IS NULL OR response IN ('left', 'right')", name="ck_passive_trials_response"
        ),
        sa.ForeignKeyConstraint(
            ["session_id"], ["sessions.id"], name="fk_passive_trials_session_id_sessions", ondelete="CASCADE"
        ),
    )
    op.create_index(
        "ix_passive_trials_session_id_block_trial", "passive_trials", ["session_id", "block", "trial"]
    )


def downgrade() -> None:
    # Children before parents (foreign keys are on in SQLite too).
    for table in (
        "passive_trials",
        "decisions",
        "step_rows",
        "episodes",
        "sessions",
        "participants",
        "studies",
        "app_config",
    ):
        op.drop_table(table)
