"""Pydantic request and response models of the REST API (the only place they live).

May import: :mod:`app.jobs.models` (the job states the status models show), :mod:`app.core` and
the planner; never the services, the HTTP layer or FastAPI (a test enforces it).
"""
