"""The HTTP layer: routers, dependencies, error handlers, the request-body limit.

The only part of the service that speaks HTTP (FastAPI, Starlette, status codes, headers). May
import everything below it: :mod:`app.services`, :mod:`app.schemas`, :mod:`app.jobs`,
:mod:`app.core`.
"""
