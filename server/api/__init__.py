"""The /api routers, one module per resource."""

from fastapi import APIRouter

from server.api import (audit, certificates, fleet, health, probes, procedures, runs, sequences, session, stands,
                        user_password, users)

router = APIRouter(prefix="/api")
for module in (health, session, stands, sequences, procedures, runs, probes, certificates, audit, users, user_password,
               fleet):
    router.include_router(module.router)
