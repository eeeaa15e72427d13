"""Campaigns: many runs on one engine (a local process pool or a Ray cluster), their results in SQLite as they end."""
