"""The /api routers, one module per resource."""

from fastapi import APIRouter

from server.api import certificates, health, probes, procedures, runs, sequences, session, stands, users

router = APIRouter(prefix="/api")
for module in (health, session, stands, sequences, procedures, runs, probes, certificates, users):
    router.include_router(module.router)
