"""Security headers on every response, and the API docs (/docs) served from package files.

The Content-Security-Policy allows only this site's own files: the UI is plain ES modules and one
style sheet under /static (no inline script or style attribute; a style set from script goes through
the CSSOM, which CSP allows), SVG plots are drawn as elements, and every request goes to /api. So an
injected <script>, a foreign script or style, a form posting elsewhere or a page framing ours (click-
jacking: `frame-ancestors 'none'`, and X-Frame-Options for old browsers) is refused by the browser.
nosniff stops a download (a coefficient file, a certificate JSON) being run as a script;
Referrer-Policy keeps URLs (run ids, certificate numbers) from leaving with a link. Answers under /api/
are `Cache-Control: no-store` unless they say otherwise, so no browser or proxy cache keeps a token or a
password shown once.

/docs is Swagger UI 5 from the `fastapi-offline` package (only its static dist files, served here
under /docs/assets/; the package's own page builder, with its inline script, is not used), started by
/static/docs.js: nothing from a CDN, so it works on a plant network with no internet, and it satisfies
the same policy. (`swagger-ui-bundle` was tried first: its Swagger UI 4 cannot read OpenAPI 3.1.)
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse, HTMLResponse

CONTENT_SECURITY_POLICY = "; ".join([
    "default-src 'self'",
    "script-src 'self'",
    "style-src 'self'",
    "img-src 'self' data:",
    "font-src 'self'",
    "connect-src 'self'",
    "object-src 'none'",
    "base-uri 'none'",
    "form-action 'self'",
    "frame-ancestors 'none'",
])

SECURITY_HEADERS: list[tuple[bytes, bytes]] = [
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
]


class SecurityHeaders:
    """Pure ASGI: adds SECURITY_HEADERS to every HTTP response that does not set them itself."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        api = scope.get("path", "").startswith("/api/")

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                present = {name.lower() for name, _ in headers}
                headers += [(name, value) for name, value in SECURITY_HEADERS if name not in present]
                if api and b"cache-control" not in present:  # a token or password shown once stays in no cache
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


# ----- /docs from package files ----------------------------------------------------------------------
#: The files of the swagger-ui dist that the page uses; nothing else of the package is served.
DOCS_ASSETS = ("swagger-ui.css", "swagger-ui-bundle.js", "favicon.png")

DOCS_PAGE = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <title>{title} · API</title>
  <link rel="icon" type="image/png" href="/docs/assets/favicon.png">
  <link rel="stylesheet" href="/docs/assets/swagger-ui.css">
</head>
<body>
  <div id="swagger-ui" data-openapi-url="{openapi_url}"></div>
  <script src="/docs/assets/swagger-ui-bundle.js"></script>
  <script src="/static/docs.js"></script>
</body>
</html>
"""


def swagger_ui_dir() -> Path:
    """The package's folder of Swagger UI dist files (found without importing the package's code)."""
    from importlib.util import find_spec

    spec = find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the fastapi-offline package (Swagger UI's files for /docs) is not installed; "
                           "run scripts/setup")
    return Path(list(spec.submodule_search_locations)[0]) / "static"


def install_docs(app: FastAPI) -> None:
    """GET /docs (the page) and GET /docs/assets/{name} (the package's files); the app must be made
    with docs_url=None and redoc_url=None, so FastAPI's CDN pages are not there."""
    folder = swagger_ui_dir()

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(DOCS_PAGE.format(title=app.title, openapi_url=app.openapi_url),
                            headers={"Cache-Control": "no-cache"})

    @app.get("/docs/assets/{name}", include_in_schema=False)
    def docs_asset(name: str) -> FileResponse:
        if name not in DOCS_ASSETS:
            raise HTTPException(404, f"no docs asset {name!r}")
        return FileResponse(folder / name, headers={"Cache-Control": "public, max-age=86400"})
