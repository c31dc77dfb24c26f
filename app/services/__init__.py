"""What the routes do besides HTTP: conversions, service limits, robots, work offloaded to
helper processes.

May import: :mod:`app.schemas`, :mod:`app.jobs`, :mod:`app.core` and the planner; never the HTTP
layer or a web framework: an error is a :class:`app.core.errors.ServiceError`, which
:mod:`app.api.errors` answers (a test enforces it).
"""
