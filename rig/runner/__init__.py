"""The sequencer: runs a sequence on a stand with a probe, journals every step, resumes after a crash.

    engine = RunEngine(db_path, {"sim-1": StandBinding("sim-1", open_stand_fn, open_probe_fn)})
    run_id = engine.start_run("sim-1", "SIM00001", "yan2017-36", operator="ana")
    engine.pause(run_id); engine.resume(run_id); engine.abort(run_id, by="ana")
    with engine.subscribe(run_id) as events: events.get(timeout_s=1.0)
"""

from rig.runner.engine import Aborted, RunEngine, StandBinding, WrongProbe
from rig.runner.events import EventBus, Subscription
from rig.runner.lock import RunLocked
from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan
from rig.store.run_states import InvalidTransition

__all__ = ["Aborted", "EventBus", "InvalidTransition", "RunEngine", "RunLocked", "RunOptions", "RunPlan",
           "StandBinding", "Subscription", "WrongProbe"]
