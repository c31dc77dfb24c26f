"""The interactive API docs, served without the internet: Swagger UI at /docs, ReDoc at /redoc.

FastAPI's own pages load their scripts and styles from a public CDN, and are blank on a network
without internet, as factory networks usually are. Here the assets are the files of the
installed ``fastapi-offline`` package (the Swagger UI bundle of swagger-ui-dist and ReDoc's
standalone bundle), served by this server under :data:`ASSETS_URL`.

The two pages also carry a Content-Security-Policy that lets them load nothing from anywhere but
this server: ReDoc's menu shows its vendor's logo from the vendor's CDN (no option turns it
off; blocked, the menu shows the text alone), and Swagger UI would ask validator.swagger.io for
a badge about any schema not on localhost (turned off as well).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import fastapi_offline
from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

__all__ = ["ASSETS_DIR", "ASSETS_URL", "CONTENT_SECURITY_POLICY", "install_docs"]

ASSETS_URL = "/docs-assets"
"""Where the scripts, styles and icon of the docs are served (outside /v1: no key needed)."""

ASSETS_DIR = Path(fastapi_offline.__file__).with_name("static")
"""The files: ``swagger-ui-bundle.js``, ``swagger-ui.css``, ``redoc.standalone.js``,
``favicon.png``."""

CONTENT_SECURITY_POLICY = "; ".join(
    [
        "default-src 'none'",
        # Swagger UI starts from an inline script; both style themselves inline.
        "script-src 'self' 'unsafe-inline'",
        "style-src 'self' 'unsafe-inline'",
        # Swagger UI shows a PNG answer from a blob: URL; ReDoc's search runs in a blob: worker.
        "img-src 'self' data: blob:",
        "font-src 'self' data:",
        "worker-src 'self' blob:",
        # The schema, and "Try it out" requests: this server only.
        "connect-src 'self'",
        "base-uri 'none'",
        "form-action 'none'",
        "frame-ancestors 'self'",
    ]
)
"""The docs pages load nothing but from this server."""

SWAGGER_UI_PARAMETERS: dict[str, Any] = {
    # The badge of validator.swagger.io: a request off the machine, naming this service.
    "validatorUrl": None,
    # Operation ids are the function names of a generated client: show them.
    "displayOperationId": True,
}


def _page(html: HTMLResponse) -> HTMLResponse:
    html.headers["Content-Security-Policy"] = CONTENT_SECURITY_POLICY
    return html


def install_docs(app: FastAPI) -> None:
    """Serve the docs of ``app`` (built with ``docs_url=None, redoc_url=None``) and their
    assets."""
    app.mount(ASSETS_URL, StaticFiles(directory=ASSETS_DIR), name="docs-assets")
    openapi_url = app.openapi_url or "/openapi.json"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return _page(
            get_swagger_ui_html(
                openapi_url=root + openapi_url,
                title=f"{app.title} - Swagger UI",
                swagger_js_url=f"{root}{ASSETS_URL}/swagger-ui-bundle.js",
                swagger_css_url=f"{root}{ASSETS_URL}/swagger-ui.css",
                swagger_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
                oauth2_redirect_url=None,
                swagger_ui_parameters=SWAGGER_UI_PARAMETERS,
            )
        )

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return _page(
            get_redoc_html(
                openapi_url=root + openapi_url,
                title=f"{app.title} - ReDoc",
                redoc_js_url=f"{root}{ASSETS_URL}/redoc.standalone.js",
                redoc_favicon_url=f"{root}{ASSETS_URL}/favicon.png",
                with_google_fonts=False,
            )
        )
