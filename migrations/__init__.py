"""The catalog's Alembic migrations, shipped in the package (``service.store.migrate`` finds them here)."""
