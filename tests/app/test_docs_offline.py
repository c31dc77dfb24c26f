"""The interactive docs in a real headless browser, on a machine cut off from the internet.

Debian's ``chromium`` loads ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc) from a real server,
runs their scripts (``--virtual-time-budget``) and dumps the resulting DOM (``--dump-dom``),
while its network log (``--log-net-log``) records every request the page made. The server is
reached by a made-up host name, ``cycletime.test``, that the browser resolves to 127.0.0.1 and
every other name to nothing (``--host-resolver-rules``): so the page is not on "localhost" (Swagger
UI treats localhost specially), and no request can reach the internet even if one were made.

Checks: every operation of the served ``/openapi.json`` is rendered, by its operation id, and
every request of the page went to the server itself. The same check run on the page FastAPI serves
by default (its assets on a public CDN) reports the CDN: the check sees such requests.

Skipped, saying so, where chromium is not installed (``.ci/run`` installs it).
"""

from __future__ import annotations

import functools
import http.server
import json
import shutil
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest
from fastapi.openapi.docs import get_swagger_ui_html

from tests.app._hardening import Server

HOST = "cycletime.test"
"""The server's name in the browser (resolved to 127.0.0.1 by the browser alone)."""

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Debian's chromium is not installed (apt-get install -y chromium; .ci/run does)",
)


@dataclass
class Page:
    """What the browser made of a page: the DOM after its scripts ran, and the URL of every
    request the page made (the browser's own background requests left out)."""

    dom: str
    requests: list[str]

    def off_machine(self) -> list[str]:
        """The requests to anywhere but the server."""
        return [u for u in self.requests if urlsplit(u).hostname != HOST]


def _page_requests(netlog: Path, origin: str) -> list[str]:
    """URLs of the requests in a Chromium network log that the page at ``origin`` made: the
    main frame, and those it initiated or that belong to its site (a cross-origin script
    included). The browser's own requests (component updates, accounts) belong to no site."""
    log = json.loads(netlog.read_text())
    start_job = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    site = f"{urlsplit(origin).scheme}://{urlsplit(origin).hostname}"
    urls = []
    for event in log["events"]:
        params = event.get("params", {})
        if event["type"] != start_job or "url" not in params:
            continue
        if (
            params.get("request_type") == "main frame"
            or params.get("initiator") == origin
            or str(params.get("network_isolation_key", "")).startswith(site)
        ):
            urls.append(params["url"])
    return urls


def _load(url: str, tmp_path: Path, port: int) -> Page:
    """Open ``url`` in headless chromium, run its scripts, return the DOM and its requests."""
    assert CHROMIUM is not None
    netlog = tmp_path / "netlog.json"
    profile = tmp_path / "profile"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        # The browser's own autofill service looks pages up; not the page's request.
        "--disable-features=AutofillServerCommunication",
        f"--user-data-dir={profile}",
        f"--host-resolver-rules=MAP {HOST} 127.0.0.1, MAP * ~NOTFOUND",
        f"--log-net-log={netlog}",
        "--virtual-time-budget=30000",
        "--dump-dom",
        url,
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return Page(out.stdout, _page_requests(netlog, f"http://{HOST}:{port}"))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A real server (paused queue) with an API key: the docs need none."""
    root = tmp_path_factory.mktemp("docs")
    server = Server(
        root / "data",
        root / "server.log",
        CYCLETIME_API_KEY="docs-secret-key",
        CYCLETIME_CONCURRENT_JOBS="0",
        CYCLETIME_LOG_LEVEL="WARNING",
    ).start()
    yield server
    server.stop()


@pytest.fixture(scope="module")
def operations(server: Server) -> list[tuple[str, str]]:
    """(first tag, operation id) of every operation of the served schema."""
    spec: dict[str, Any] = httpx.get(f"{server.url}/openapi.json", timeout=30).json()
    ops = [(op["tags"][0], op["operationId"]) for p in spec["paths"].values() for op in p.values()]
    assert len(ops) >= 13
    return ops


def test_swagger_ui_renders_every_operation_offline(
    server: Server, operations: list[tuple[str, str]], tmp_path: Path
) -> None:
    """/docs shows every operation, and loads its scripts, styles and schema from the server."""
    page = _load(f"http://{HOST}:{server.port}/docs", tmp_path, server.port)
    missing = [op for tag, op in operations if f'id="operations-{tag}-{op}"' not in page.dom]
    assert not missing, page.dom[-3000:]
    assert not page.off_machine(), page.off_machine()
    paths = {urlsplit(u).path for u in page.requests}
    assert {"/docs", "/docs-assets/swagger-ui-bundle.js", "/docs-assets/swagger-ui.css"} <= paths
    assert "/openapi.json" in paths


def test_redoc_renders_every_operation_offline(
    server: Server, operations: list[tuple[str, str]], tmp_path: Path
) -> None:
    """/redoc shows every operation, and loads its script and schema from the server."""
    page = _load(f"http://{HOST}:{server.port}/redoc", tmp_path, server.port)
    missing = [op for tag, op in operations if f'id="tag/{tag}/operation/{op}"' not in page.dom]
    assert not missing, page.dom[-3000:]
    assert not page.off_machine(), page.off_machine()
    paths = {urlsplit(u).path for u in page.requests}
    assert {"/redoc", "/docs-assets/redoc.standalone.js", "/openapi.json"} <= paths


def test_the_check_sees_a_page_that_loads_from_a_cdn(tmp_path: Path) -> None:
    """FastAPI's default /docs page (assets on a public CDN), served here, is reported: its
    CDN requests are in the log (and went nowhere: the browser resolves no other name)."""
    site = tmp_path / "site"
    site.mkdir()
    html = get_swagger_ui_html(openapi_url="/openapi.json", title="CDN docs").body
    (site / "index.html").write_bytes(bytes(html))
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    port = httpd.server_address[1]
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        page = _load(f"http://{HOST}:{port}/index.html", tmp_path, port)
    finally:
        httpd.shutdown()
        httpd.server_close()
    hosts = {urlsplit(u).hostname for u in page.off_machine()}
    assert "cdn.jsdelivr.net" in hosts, page.requests
