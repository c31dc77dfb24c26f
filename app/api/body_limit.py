"""A request-body size limit that never holds more than the limit in memory.

A declared ``Content-Length`` over the limit is refused before anything is read; otherwise the
body is read chunk by chunk, counting, and refused as soon as the count passes the limit (a
chunked upload cannot slip through). Bodies within the limit are handed on to the app.

A second bound caps the *structure* of a body: the bytes ``,``, ``{`` and ``[`` (an upper bound
of the JSON values in it, strings included). A megabyte of tiny JSON objects becomes some forty
megabytes of Python objects once parsed, while the one large thing a request legitimately
carries, a URDF, is a single string; so a body with more separators than any task of the
allowed size needs (``max_separators``) is refused before it is parsed, in a few milliseconds.

Routes whose body is a file rather than JSON (a mesh upload) have a bound of their own
(``raw_bodies``: by method and path) and no separator bound.
"""

from __future__ import annotations

from collections.abc import Mapping

from starlette.datastructures import Headers
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.errors import error_body

__all__ = ["BodyLimitMiddleware"]


class BodyLimitMiddleware:
    """Pure ASGI middleware answering 413 to request bodies over ``max_bytes``, or with more
    than ``max_separators`` JSON separators (``None``: no such bound); ``raw_bodies`` maps
    ``(method, path)`` to ``(bound, message)`` for the routes that take a file (``{bound}`` in
    the message is replaced by the bound)."""

    def __init__(
        self,
        app: ASGIApp,
        max_bytes: int,
        max_separators: int | None = None,
        separators_bound: str = "",
        raw_bodies: Mapping[tuple[str, str], tuple[int, str]] | None = None,
    ) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.max_separators = max_separators
        self.separators_bound = separators_bound
        self.raw_bodies = dict(raw_bodies or {})

    async def _refuse(
        self,
        scope: Scope,
        receive: Receive,
        send: Send,
        message: str | None = None,
        value: int | None = None,
        max_bytes: int | None = None,
    ) -> None:
        message = message or (
            f"the request body is larger than this service's bound of "
            f"{max_bytes or self.max_bytes} bytes (CYCLETIME_MAX_BODY_BYTES)"
        )
        response = JSONResponse(
            error_body(413, message, type="LimitError", field="body", value=value),
            status_code=413,
            headers={"Connection": "close"},
        )
        await response(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        max_bytes, separators, too_large_message = self.max_bytes, self.max_separators, None
        raw = self.raw_bodies.get((scope.get("method", ""), scope.get("path", "")))
        if raw is not None:
            max_bytes, separators = raw[0], None
            too_large_message = raw[1].replace("{bound}", str(raw[0]))
        declared = Headers(scope=scope).get("content-length")
        if declared is not None:
            try:
                too_large = int(declared) > max_bytes
            except ValueError:
                bad = error_body(400, "invalid Content-Length header", field="Content-Length")
                response = JSONResponse(bad, 400)
                await response(scope, receive, send)
                return
            if too_large:
                await self._refuse(
                    scope, receive, send, too_large_message, int(declared), max_bytes
                )
                return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > max_bytes:
                await self._refuse(scope, receive, send, too_large_message, None, max_bytes)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        if separators is not None:
            n = body.count(b",") + body.count(b"{") + body.count(b"[")
            if n > separators:
                await self._refuse(
                    scope,
                    receive,
                    send,
                    f"the request body has {n} JSON separators (',', '{{', '['), more than this "
                    f"service's bound of {separators}{self.separators_bound}",
                    n,
                )
                return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
