"""eval_pairs and eval_outcomes: each evaluation's outcome pair by pair, so the page and the
report show where a policy fails (the pairs once per run, two bits a pair per evaluation)

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('eval_pairs',
                    sa.Column('run_id', sa.Integer(), nullable=False),
                    sa.Column('n', sa.Integer(), nullable=False),
                    sa.Column('goal_dim', sa.Integer(), nullable=False),
                    sa.Column('data', sa.LargeBinary(), nullable=False),
                    sa.ForeignKeyConstraint(['run_id'], ['runs.id'], ),
                    sa.PrimaryKeyConstraint('run_id'))
    op.create_table('eval_outcomes',
                    sa.Column('run_id', sa.Integer(), nullable=False),
                    sa.Column('iteration', sa.Integer(), nullable=False),
                    sa.Column('n', sa.Integer(), nullable=False),
                    sa.Column('data', sa.LargeBinary(), nullable=False),
                    sa.ForeignKeyConstraint(['run_id'], ['runs.id'], ),
                    sa.PrimaryKeyConstraint('run_id', 'iteration'))


def downgrade() -> None:
    op.drop_table('eval_outcomes')
    op.drop_table('eval_pairs')
