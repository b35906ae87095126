"""Terrains: uploaded terrains, a run's and a schedule group's terrain, a course's terrains

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-24 16:30:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "terrains",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("description", sa.Text(), nullable=False),
        sa.Column("data", sa.JSON(), nullable=False),
        sa.Column("created_by", sa.String(length=128), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_terrains")),
        sa.UniqueConstraint("name", name=op.f("uq_terrains_name")),
    )
    with op.batch_alter_table("cycles", schema=None) as batch_op:
        batch_op.add_column(sa.Column("terrains", sa.JSON(), nullable=True))
    with op.batch_alter_table("schedule_groups", schema=None) as batch_op:
        batch_op.add_column(sa.Column("terrain", sa.String(length=64), nullable=True))
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("terrain", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("terrain_data", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("runs", schema=None) as batch_op:
        batch_op.drop_column("terrain_data")
        batch_op.drop_column("terrain")
    with op.batch_alter_table("schedule_groups", schema=None) as batch_op:
        batch_op.drop_column("terrain")
    with op.batch_alter_table("cycles", schema=None) as batch_op:
        batch_op.drop_column("terrains")
    op.drop_table("terrains")
