"""The /api routers, one module per resource."""

from fastapi import APIRouter

from server.api import (audit, certificates, fleet, health, probes, procedures, runs, sequences, session, stands,
                        user_password, users)

# GET /api/audit is served by server.api.audit (it adds date filters); the older route in users.py is left
# out here so one route answers and the OpenAPI schema describes it.
users.router.routes[:] = [route for route in users.router.routes if getattr(route, "path", None) != "/audit"]

router = APIRouter(prefix="/api")
for module in (health, session, stands, sequences, procedures, runs, probes, certificates, audit, users, user_password,
               fleet):
    router.include_router(module.router)
