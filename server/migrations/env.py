"""Alembic environment: runs on the connection ``regrow.server.migrate.upgrade`` hands it."""

from alembic import context

from regrow.server.models import Base

connection = context.config.attributes["connection"]
context.configure(connection=connection, target_metadata=Base.metadata,
                  render_as_batch=connection.dialect.name == "sqlite")
with context.begin_transaction():
    context.run_migrations()
