"""The durable job queue: states, the SQLite store, the manager thread and one job's run."""
