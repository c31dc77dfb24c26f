"""The HTTP layer: routers, dependencies, error handlers, the request-body limit."""
