"""The FastAPI application: /api (REST + SSE), /openapi.json and /docs, and the browser UI at /.

`create_app(settings)` builds an app whose lifespan starts the runtime (stations, run engine,
resumed runs) and stops it; `rig serve` runs it on uvicorn. The UI is plain files in
server/static/ (HTML, ES modules, CSS): no build step.
"""

from __future__ import annotations

from contextlib import asynccontextmanager, closing
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from rig import __version__
from rig.store import open_db
from server.api import router
from rig.store.users import check_password_hash
from server.body_limit import BodySizeLimit
from server.config import ServerSettings
from server.errors import install_error_handlers
from server.rate_limit import LoginRateLimiter, restore_from_audit
from server.request_timeout import RequestBodyTimeout
from server.runtime import Runtime
from server.security_headers import SecurityHeaders, install_docs

STATIC_DIR = Path(__file__).parent / "static"

DESCRIPTION = """Calibration-stand automation for borehole survey probes.

Sign in as a person with `POST /api/session` (sets an HttpOnly cookie), or as a machine with
`Authorization: Bearer TOKEN` (`rig tokens create --user NAME`). Roles: operator (runs), qa
(certificates: reissue, revoke, export), admin (stands, users). Errors are `{"code", "params", "detail"}`,
the detail in the language of `Accept-Language` (zh-CN or en).
"""


def create_app(settings: ServerSettings | None = None, runtime: Runtime | None = None) -> FastAPI:
    settings = settings or ServerSettings()
    runtime = runtime or Runtime(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if runtime.engine is None:
            runtime.start()
        try:
            yield
        finally:
            runtime.stop()

    # docs_url/redoc_url None: FastAPI's pages load Swagger UI and ReDoc from a CDN; install_docs
    # serves Swagger UI from the swagger-ui-bundle package instead (server/security_headers.py).
    app = FastAPI(title="rig", version=__version__, description=DESCRIPTION, lifespan=lifespan,
                  docs_url=None, redoc_url=None)
    app.state.runtime = runtime
    app.state.login_limits = {
        "name": LoginRateLimiter(settings.login_max_failures_per_name, settings.login_window_s),
        "address": LoginRateLimiter(settings.login_max_failures_per_address, settings.login_window_s),
    }
    with closing(open_db(runtime.db_path)) as db:
        restore_from_audit(app.state.login_limits, db, settings.login_window_s)
    check_password_hash(None, "")  # make the dummy hash now, so the first unknown-user sign-in costs one scrypt
    install_error_handlers(app)
    # Outermost last: every answer (also a 408 or 413) gets the security headers.
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestBodyTimeout, timeout_s=settings.request_timeout_s)
    app.add_middleware(SecurityHeaders)
    app.include_router(router)
    install_docs(app)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    return app
