"""GET /api/health: is the service up, how many stands, how many runs active (anonymous, read-only)."""

from fastapi import APIRouter, Request

from rig import __version__
from server.models import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Service health (no sign-in needed)")
def health(request: Request) -> Health:
    runtime = request.app.state.runtime
    return Health(status="ok", version=__version__, stands=len(runtime.stations), simulated=runtime.simulated,
                  active_runs=len(runtime.engine.active_runs()) if runtime.engine else 0)
