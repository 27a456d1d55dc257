"""runs.claim_key: the key of the claim that holds a run, so a repeated claim (its answer
was lost) gets the same lease back instead of a new attempt

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('claim_key', sa.String(length=64), nullable=True))
        batch_op.create_index('ix_runs_claim_key', ['claim_key'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('runs', schema=None) as batch_op:
        batch_op.drop_index('ix_runs_claim_key')
        batch_op.drop_column('claim_key')
