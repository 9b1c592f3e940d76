"""GET /api/health: is the service up, how many stands, how many runs active (anonymous, read-only)."""

from fastapi import APIRouter, Request

from rig import __version__
from rig.runner.remote.wire import EngineUnavailable
from server.models import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Service health (no sign-in needed)")
def health(request: Request) -> Health:
    """'degraded' while the run-engine process restarts (it ended; its runs resume when it is back)."""
    runtime = request.app.state.runtime
    engine, remote = runtime.engine, runtime.remote
    try:
        active, status = (len(engine.active_runs()), "ok") if engine else (0, "degraded")
    except EngineUnavailable:
        active, status = 0, "degraded"
    return Health(status=status, version=__version__, stands=len(runtime.stations), simulated=runtime.simulated,
                  active_runs=active, engine_pid=remote.pid if remote else None,
                  engine_restarts=remote.restarts if remote else 0)
