"""cycletime's REST service (FastAPI app, durable job queue) and its command line."""
