"""The sequencer: runs a plan on a stand with a probe, one thread a run, the journal as the truth.

Bluesky's RunEngine is the model: a plan is data (rig.runner.plan), and the engine owns pause,
resume, abort and cleanup. Every step appends to the journal in the database; where a run is, and
what it still has to do, is read back from there, never kept only in memory. So a run killed at
pose 23 resumes at pose 23 (`next_pose_index`), in this process or the next.

States: queued → running ⇄ paused / suspended → completed | failed | aborted.
- suspended: a device stopped answering (DeviceTimeout, LinkLost) or the database refused a write
  (disk full, read-only); the run asks again with a growing interval, or at once when an operator
  resumes it, and goes on where it stopped.
- failed: something a retry cannot fix (an alarm such as E-stop, a stand idle short of its target,
  a probe that never settles, the wrong probe, data that cannot determine the model), with the
  reason; and a device fault that comes back unchanged MAX_SAME_SUSPENSIONS times in a row with no
  pose measured in between (a cycle of suspend and resume is a fault, not a transient).
- aborted: an operator said so. Whatever ends a run, the stand is commanded to stop.
"""

from __future__ import annotations

import logging
import math
import re
import sqlite3
import threading
import time
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from rig.calibration.readings import (ACCELEROMETER, ACCELEROMETER_STD, CHANNELS, LIVE_FIELDS, PoseReading,
                                      stand_readback)
from rig.errors import ErrorKind, InvalidInput, RigError
from rig.probe.base import ACCEL_CHANNELS, DRIFT_LIMIT_G, SPREAD_LIMIT_G, Probe, ProbeNotSettled, ProbeSample, summarise
from rig.runner.events import EventBus, Subscription
from rig.runner.finish import finish_run, fit_calibration, outliers
from rig.runner.idle_stands import IdleStandPoller
from rig.runner.lock import RunLock, RunLocked
from rig.runner.options import RunOptions
from rig.runner.plan import PlannedPose, RunPlan, adaptive_count, remaining_s
from rig.runner.time_left import measured_pose_seconds
from rig.stand.base import Stand, WaitCancelled, alarm_error
from rig.stand.motion import DEFAULT_PROFILE, MotionProfile
from rig.store import (
    STANDLESS_STATES,
    append_event,
    attempts_by_pose,
    check_operation,
    create_run,
    next_pose_index,
    open_db,
    record_reading,
    get_run,
    run_state,
    unfinished_runs,
    utc_now,
)
from rig.store.errors import RunFinished
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost

log = logging.getLogger(__name__)

#: Errors after which the run waits and tries again, instead of failing.
TRANSIENT_ERRORS = (DeviceTimeout, LinkLost, sqlite3.OperationalError)
#: A device fault (timeout, lost link) that suspends the run this many times in a row, unchanged and with no
#: pose committed in between, fails the run (docs/runner.md): the stand or probe cycles, it does not recover.
MAX_SAME_SUSPENSIONS = 5
#: Shortest interval between two live readbacks published while the stand moves (the live view's angles).
LIVE_READBACK_S = 0.25
#: First and longest wait between two tries to open the database for a run thread, in seconds.
OPEN_RETRY_S, OPEN_RETRY_MAX_S = 0.2, 5.0


class Aborted(RigError):
    """An operator aborted the run."""
    error_kind = ErrorKind.STOPPED


@dataclass
class StandBinding:
    """How to reach one stand and the probe mounted on it: two factories, called per connection."""

    stand_id: str
    open_stand: Callable[[], Stand]
    open_probe: Callable[[], Probe]
    motion: MotionProfile = DEFAULT_PROFILE  # the stand's axes, for the time-left estimate
    #: A quick connection for the stand cards' poll of an idle stand; None: open_stand.
    open_idle_stand: Callable[[], Stand] | None = None


class _Control:
    """The operator's requests to one run's thread, and the wake-up that makes them prompt."""

    def __init__(self):
        self.pause = False
        self.abort = False
        self.abort_by = ""
        self.shutdown = False  # the engine stops: leave the run unfinished, to resume on restart
        self.wake = threading.Event()

    def wait(self, timeout_s: float) -> None:
        self.wake.wait(timeout_s)
        self.wake.clear()

    def raise_if_aborted(self) -> None:
        if self.abort:
            raise Aborted(f"aborted by {self.abort_by or 'an operator'}")
        if self.shutdown:
            raise _Shutdown()


class RunEngine:
    """The runs' threads in this process: a RunControl (rig.runner.run_control)."""

    def __init__(self, db_path: str | Path | None, stands: dict[str, StandBinding], bus: EventBus | None = None):
        self.db_path = db_path
        self.stands = stands
        self.bus = bus or EventBus()
        self._idle_stands = IdleStandPoller(stands)
        self._lock = threading.Lock()
        self._threads: dict[int, threading.Thread] = {}
        self._controls: dict[int, _Control] = {}

    # ----- operator commands -------------------------------------------------------------------
    def start_run(self, stand_id: str, probe_serial: str, sequence: str = "yan2017-36", operator: str = "",
                  options: dict | None = None, procedure: dict | None = None,
                  operator_user: str | None = None) -> int:
        """Create the run (queued, holding the stand) and start it in its own thread; returns its id.

        Raises StandBusy, StandCalibrationOverdue, NotFound (stand), SequenceError, or InvalidInput (a
        ValueError) for a bad serial, operator or option, before anything moves. procedure ({"name", "version", "sha256",
        "overrides"}) and operator_user are recorded with the run (rig.store.create_run).
        """
        if stand_id not in self.stands:
            raise InvalidInput(f"stand {stand_id!r} is not configured here; known stands: {', '.join(self.stands)}")
        serial = str(probe_serial or "").strip()
        if not serial or len(serial) > 64 or not serial.isprintable():
            raise InvalidInput("the probe serial is empty, too long or has control characters; scan or type it again")
        try:
            run_options = RunOptions.from_dict(options)
        except ValueError as error:  # the caller's options break a rule of RunOptions: its message says which
            raise InvalidInput(str(error)) from error
        plan = RunPlan.make(sequence, run_options)
        with closing(open_db(self.db_path)) as db:
            run_id = create_run(db, stand_id, serial, plan.calibration.name, plan.calibration.sha256,
                                run_options.calibration.model, operator, run_options.to_dict(),
                                poses_total=len(plan.poses), probe_model=run_options.line.probe_model or None,
                                procedure=procedure, operator_user=operator_user)
        self.bus.publish({"type": "state", "run_id": run_id, "stand_id": stand_id, "state": "queued"})
        self._spawn(run_id)
        return run_id

    def resume(self, run_id: int) -> str:
        """Resume a paused run, retry a suspended one now, or take up a run a crash left unfinished."""
        state = self._state(run_id)
        check_operation(run_id, state, "resume")
        with self._lock:
            control = self._controls.get(run_id)
            alive = run_id in self._threads and self._threads[run_id].is_alive()
        if alive and control:
            control.pause = False
            control.wake.set()
            return "running" if state == "paused" else state
        self._spawn(run_id)
        return "running"

    def pause(self, run_id: int) -> str:
        state = self._state(run_id)
        check_operation(run_id, state, "pause")
        control = self._control(run_id)
        control.pause = True
        control.wake.set()
        return "pausing"

    def abort(self, run_id: int, by: str = "") -> str:
        state = self._state(run_id)
        check_operation(run_id, state, "abort")
        with self._lock:
            alive = run_id in self._threads and self._threads[run_id].is_alive()
        if not alive:  # a crashed run nobody executes: end it here, and stop its stand
            lock = RunLock(self.db_path, run_id)
            lock.acquire()  # RunLocked if another process executes it: abort it there instead
            try:
                with closing(open_db(self.db_path)) as db:
                    run = get_run(db, run_id)
                    _stop_stand(db, run_id, run["stand_id"], self.stands.get(run["stand_id"]))
                    append_event(db, run_id, "state", "aborted", reason=f"aborted by {by or 'an operator'}")
            finally:
                lock.release()
            self.bus.publish({"type": "state", "run_id": run_id, "state": "aborted"})
            return "aborted"
        control = self._control(run_id)
        control.abort = True
        control.abort_by = by
        control.wake.set()
        return "aborting"

    def resume_unfinished(self) -> list[int]:
        """At start-up: take up every run a crash left queued, running, paused or suspended."""
        with closing(open_db(self.db_path)) as db:
            ids = [run_id for run_id in unfinished_runs(db) if get_run(db, run_id)["stand_id"] in self.stands]
        resumed = []
        for run_id in ids:
            try:
                self._spawn(run_id)
                resumed.append(run_id)
            except RunLocked as error:
                log.warning("%s", error)
        return resumed

    def subscribe(self, run_id: int | None = None) -> Subscription:
        return self.bus.subscribe(run_id)

    def wait(self, run_id: int, timeout_s: float | None = None) -> str:
        """Block until the run's thread ends (or the timeout); returns the run's state."""
        with self._lock:
            thread = self._threads.get(run_id)
        if thread is not None:
            thread.join(timeout_s)
        return self._state(run_id)

    def active_runs(self) -> list[int]:
        with self._lock:
            return [run_id for run_id, thread in self._threads.items() if thread.is_alive()]

    def poll_idle_stand(self, stand_id: str) -> dict:
        return self._idle_stands.poll(stand_id)

    def identify_probe(self, stand_id: str) -> dict:
        return self._idle_stands.identify_probe(stand_id)

    def shutdown(self, timeout_s: float = 10.0) -> None:
        """Stop the threads without ending their runs: they stay unfinished and resume on restart."""
        with self._lock:
            controls = list(self._controls.values())
            threads = list(self._threads.values())
        for control in controls:
            control.shutdown = True
            control.wake.set()
        deadline = time.monotonic() + timeout_s
        for thread in threads:
            thread.join(max(0.0, deadline - time.monotonic()))

    # ----- internals -----------------------------------------------------------------------------
    def _state(self, run_id: int) -> str:
        with closing(open_db(self.db_path)) as db:
            return run_state(db, run_id)

    def _control(self, run_id: int) -> _Control:
        with self._lock:
            return self._controls.setdefault(run_id, _Control())

    def _spawn(self, run_id: int) -> None:
        with self._lock:
            existing = self._threads.get(run_id)
            if existing is not None and existing.is_alive():
                return
            for ended in [r for r, t in self._threads.items() if r != run_id and not t.is_alive()]:
                del self._threads[ended]  # a long-lived engine must not keep every finished run's thread
                self._controls.pop(ended, None)
            lock = RunLock(self.db_path, run_id)
            lock.acquire()  # raises RunLocked when another process executes this run
            control = self._controls.setdefault(run_id, _Control())
            control.pause = False
            thread = threading.Thread(target=self._execute, args=(run_id, control, lock), daemon=True,
                                      name=f"run-{run_id}")
            self._threads[run_id] = thread
        thread.start()

    def _execute(self, run_id: int, control: _Control, lock: RunLock) -> None:
        try:
            db = self._open_db_when_possible(run_id, control)
            if db is None:  # the engine stopped while the database could not be opened: resumes on restart
                return
            with closing(db):
                _RunExecution(db, run_id, control, self.stands, self.bus).run()
        except Exception:  # the run's own handler failed to record an outcome: keep a trace
            log.exception("run %s: the executor stopped unexpectedly", run_id)
        finally:
            lock.release()

    def _open_db_when_possible(self, run_id: int, control: _Control):
        """The run thread's connection; while the database cannot be opened (read-only folder, full disk)
        the run waits and asks again, instead of ending its thread with the run left unfinished."""
        delay = OPEN_RETRY_S
        while True:
            try:
                return open_db(self.db_path)
            except sqlite3.OperationalError as error:
                self.bus.publish({"type": "retry", "run_id": run_id, "reason": _reason(error)})
                control.wait(delay)
                if control.shutdown:
                    return None
                delay = min(delay * 2, OPEN_RETRY_MAX_S)


def _stop_stand(db, run_id: int, stand_id: str, binding: StandBinding | None, stand: Stand | None = None) -> None:
    """Command the stand to stop: on the run's own connection, or on a new one (from its binding) if that is gone."""
    try:
        if stand is not None:
            stand.stop()
            return
        if binding is not None:
            fresh = binding.open_stand()
            try:
                fresh.stop()
            finally:
                fresh.close()
    except Exception as error:  # noqa: BLE001 - cleanup must not hide the run's outcome
        try:
            append_event(db, run_id, "note", detail={"note": f"stop command to stand {stand_id} failed: {error}"})
        except Exception:  # noqa: BLE001
            log.exception("run %s: could not note the failed stop", run_id)


class _RunExecution:
    """One thread's execution of one run; every decision reads the journal first.

    Given what it needs (the connection, the operator's control, the stands' bindings, the bus) rather than
    the engine; what it learns from the run's row (its stand, plan, options) is set when run() starts."""

    def __init__(self, db, run_id: int, control: _Control, stands: dict[str, StandBinding], bus: EventBus):
        self.db = db
        self.run_id = run_id
        self.control = control
        self.stands = stands
        self.bus = bus
        self.stand_id: str | None = None
        self.probe_serial: str | None = None
        self.options: RunOptions | None = None
        self.plan: RunPlan | None = None
        self.binding: StandBinding | None = None
        self.stand: Stand | None = None
        self.probe: Probe | None = None
        self.pose_seconds: list[float] = []
        self.measured_s: dict[int, float] = {}  # pose index -> wall seconds of its first attempt (time left)
        self.noise_estimate: float | None = None  # the probe's per-reading noise at the last pose (adaptive sampling)
        self.pose_started = time.monotonic()

    def run(self) -> None:
        run = get_run(self.db, self.run_id)
        if run["state"] in STANDLESS_STATES:
            return
        self.stand_id = run["stand_id"]
        self.probe_serial = run["probe_serial"]
        outcome = "failed"
        try:
            self.options = RunOptions.from_dict(run["options"])
            self.plan = RunPlan.make(run["sequence_name"], self.options, run["sequence_sha256"])
            self.binding = self.stands[self.stand_id]
            self.measured_s = measured_pose_seconds(self.db, self.run_id)
            self._checkpoint()
            self._write_when_possible(lambda: self._set_state(
                "running", detail={"resumed": run["state"] != "queued",
                                   "next_pose_index": next_pose_index(self.db, self.run_id)}), abortable=True)
            self._with_retries(self._measure_and_finish)
            outcome = "completed"
        except Aborted as error:
            outcome = "aborted"
            self._end("aborted", str(error))
        except _Shutdown:
            outcome = "shutdown"  # the engine stops; the run stays unfinished and resumes on restart
        except RunFinished:
            outcome = "finished elsewhere"
        except Exception as error:  # noqa: BLE001 - every other error fails the run with its reason
            self._end("failed", _reason(error))
        finally:
            if outcome not in ("completed", "shutdown"):
                _stop_stand(self.db, self.run_id, self.stand_id, self.stands.get(self.stand_id), self.stand)
            self._close_devices()

    # --- the steps -------------------------------------------------------------------------------
    def _measure_and_finish(self) -> None:
        self._open_devices()
        count = self.plan.calibration_count
        self._measure_from(next_pose_index(self.db, self.run_id), count)
        flagged = outliers(fit_calibration(self.db, self.run_id, self.plan, self.options))
        if self.options.sequencer.remeasure_outliers and flagged:
            attempts = attempts_by_pose(self.db, self.run_id)
            again = sorted({o["pose_index"] for o in flagged if attempts.get(o["pose_index"], 1) == 1})
            for index in again:
                append_event(self.db, self.run_id, "note", pose_index=index,
                             detail={"note": f"position {self.plan.poses[index].pose.position} flagged as an outlier: "
                                             "measured again"})
                self._measure(self.plan.poses[index], attempt=2)
        self._measure_from(next_pose_index(self.db, self.run_id), len(self.plan.poses))
        self._checkpoint()
        result = finish_run(self.db, self.run_id, self.plan, self.options)
        state = "awaiting_release" if result.get("awaiting_release") else "completed"
        self.bus.publish({"type": "state", "run_id": self.run_id, "state": state, **result})

    def _measure_from(self, start: int, stop: int) -> None:
        for index in range(start, stop):
            self._checkpoint()
            self._measure(self.plan.poses[index], attempt=1)

    def _measure(self, planned: PlannedPose, attempt: int) -> None:
        pose = planned.pose
        options = self.options
        knobs = options.sequencer
        started = self.pose_started = time.monotonic()
        self._publish_pose(planned, "moving")
        self.stand.move_to(pose.inclination_deg, pose.toolface_deg, pose.azimuth_deg)
        try:
            with _publishing_readbacks(self.stand, lambda moving: self._publish_pose(planned, "moving", **stand_readback(
                    moving.inclination_deg, moving.toolface_deg, moving.azimuth_deg))):
                state = self.stand.wait_in_position(knobs.move_timeout_s, knobs.position_tolerance_deg,
                                                    options.scaled(knobs.dwell_s),
                                                    cancel=lambda: self.control.abort or self.control.shutdown)
        except WaitCancelled:
            self.control.raise_if_aborted()
            raise
        in_position = time.monotonic()
        stand_angles = stand_readback(state.inclination_deg, state.toolface_deg, state.azimuth_deg)
        self._publish_pose(planned, "in_position", **stand_angles)
        sample = None
        for settle_attempt in range(1, knobs.settle_attempts + 1):
            self._checkpoint(pausable=False)
            sample = self._sample()
            if sample.stationary:
                break
            self._publish_pose(planned, "settling", spread_g=sample.spread_g, drift_g=sample.drift_g)
            self.control.wait(options.scaled(knobs.settle_wait_s))
        else:
            raise ProbeNotSettled(
                self.probe.name,
                f"never settled at position {pose.position} ({pose.inclination_deg:g}°, {pose.toolface_deg:g}°): "
                f"{knobs.settle_attempts} samples, last spread {sample.spread_g * 1e6:.0f} µg and drift "
                f"{sample.drift_g * 1e6:.0f} µg; check that the probe is clamped and the stand is not vibrating",
            )
        sampled = time.monotonic()
        reading = _reading(planned, attempt, sample, stand_angles, settle_attempt,
                           {"move_and_wait": in_position - started, "settle_and_sample": sampled - in_position})
        record_reading(self.db, self.run_id, planned.index, attempt, reading)
        committed = time.monotonic()
        self.pose_seconds.append(committed - started)
        if attempt == 1:
            self.measured_s[planned.index] = sampled - started
        self.bus.publish({"type": "timing", "run_id": self.run_id, "pose_index": planned.index,
                          "move_and_wait_s": in_position - started, "settle_and_sample_s": sampled - in_position,
                          "commit_s": committed - sampled})
        self._publish_pose(planned, "committed", attempt=attempt, **reading.values(LIVE_FIELDS))

    def _sample(self) -> ProbeSample:
        """One sample of a pose: samples_per_pose readings, or with adaptive sampling until the standard error
        of the mean reaches sampling_target_g·g0, taking at least samples_min and at most samples_max readings.

        The standard error is the accelerometer channels' pooled standard deviation over √n (pooled: three
        channels' worth of degrees of freedom, so a noisy estimate of it does not call for readings the mean
        does not need). The first request is sized from the noise the probe showed at the previous pose, with
        ADAPTIVE_MARGIN to spare, so most poses take one request; a pose whose noise is higher asks for the
        readings it still needs. The stationarity verdict is the probe's own rule over all the readings, so
        settle detection is what it was."""
        options = self.options
        knobs = options.sequencer
        if not knobs.adaptive_sampling:
            return self.probe.sample(knobs.samples_per_pose)
        target = knobs.sampling_target_g * options.calibration.g0
        first = knobs.samples_min if self.noise_estimate is None else adaptive_count(options, self.noise_estimate)
        sample = self.probe.sample(first)
        for _ in range(knobs.samples_max):  # each round adds at least one reading: bounded
            count = len(sample.raw)
            noise = _pooled_std(sample)
            if count >= knobs.samples_max or noise / math.sqrt(max(count, 1)) <= target:
                break
            more = min(knobs.samples_max - count, max(1, adaptive_count(options, noise) - count))
            sample = _merged(sample, self.probe.sample(more), self.probe)
        self.noise_estimate = _pooled_std(sample)
        return sample

    # --- control, devices, retries ---------------------------------------------------------------
    def _checkpoint(self, pausable: bool = True) -> None:
        """Between steps: honour an abort at once, and a pause (the stand holds still meanwhile)."""
        self.control.raise_if_aborted()
        if pausable and self.control.pause:
            self._set_state("paused", reason="paused by an operator")
            while self.control.pause:
                self.control.wait(1.0)
                self.control.raise_if_aborted()
            self._set_state("running", reason="resumed by an operator")

    def _with_retries(self, step: Callable[[], None]) -> None:
        """Run ``step``; on a transient fault suspend, wait for the devices (or the database), go on.

        A device fault whose cause comes back unchanged (same kind, same text but for its numbers)
        MAX_SAME_SUSPENSIONS times in a row, with no pose committed in between, fails the run.
        """
        last_cause, repeats = None, 0
        while True:
            try:
                return step()
            except TRANSIENT_ERRORS as error:
                self._close_devices()
                reason = _reason(error)
                if isinstance(error, DeviceError):
                    cause = (type(error).__name__, _NUMBERS.sub("#", reason), len(self.pose_seconds))
                    repeats = repeats + 1 if cause == last_cause else 1
                    last_cause = cause
                    if repeats >= MAX_SAME_SUSPENSIONS:
                        raise RepeatedFault(f"the same fault stopped the run {repeats} times in a row with no "
                                            f"pose measured in between: {reason}") from None
                self._suspend(reason)

    def _suspend(self, reason: str) -> None:
        suspended_at = utc_now()
        journaled = self._try_set_state("suspended", reason)
        delay = self.options.sequencer.retry_interval_s
        while True:
            self.control.wait(self.options.scaled(delay))
            self.control.raise_if_aborted()
            try:
                if self.stand is None:
                    self.stand = self.binding.open_stand()
                state = self.stand.read_state()
                if state.alarms:  # an E-stop while suspended (the probe away, say) ends the run now, not later
                    raise alarm_error(self.stand.name, state.alarms)
                self._open_devices()
                if not journaled:  # the database was the fault: the record gets the suspension now, in order
                    self._set_state("suspended", reason=reason,
                                    detail={"suspended_at": suspended_at, "journaled_late": True})
                    journaled = True
                self._set_state("running", reason="the devices and the database answer again")
                return
            except TRANSIENT_ERRORS as error:
                self._close_devices()
                delay = min(delay * 2, self.options.sequencer.retry_interval_max_s)
                self.bus.publish({"type": "retry", "run_id": self.run_id, "reason": _reason(error),
                                  "retry_in_s": self.options.scaled(delay)})

    def _try_set_state(self, state: str, reason: str) -> bool:
        """Journal a state if the database takes it; else publish it live only. True if journaled."""
        try:
            self._set_state(state, reason=reason)
            return True
        except sqlite3.OperationalError as error:  # the database itself is the fault: say so live
            self.bus.publish({"type": "state", "run_id": self.run_id, "state": state,
                                     "reason": f"{reason} (not journaled yet: {error})"})
            return False

    def _write_when_possible(self, write: Callable[[], None], abortable: bool) -> None:
        """A journal write the run cannot go on without: while the database refuses it, wait and ask again.

        An engine shutdown gives up (the run stays unfinished and resumes on restart); an abort does too
        when ``abortable`` (the aborted state is then written the same way).
        """
        delay = self.options.sequencer.retry_interval_s
        while True:
            try:
                return write()
            except sqlite3.OperationalError as error:
                self.bus.publish({"type": "retry", "run_id": self.run_id, "reason": _reason(error)})
                self.control.wait(self.options.scaled(delay))
                if self.control.shutdown:
                    raise _Shutdown() from None
                if abortable:
                    self.control.raise_if_aborted()
                delay = min(delay * 2, self.options.sequencer.retry_interval_max_s)

    def _open_devices(self) -> None:
        if self.stand is None:
            self.stand = self.binding.open_stand()
        if self.probe is None:
            self.probe = self.binding.open_probe()
            identity = self.probe.identify()
            if identity.serial != self.probe_serial:
                raise WrongProbe(
                    self.probe.name,
                    f"the probe on stand {self.stand_id} reports serial {identity.serial}, not {self.probe_serial}: "
                    "mount the right probe, or start a run with the serial on its label",
                )

    def _close_devices(self) -> None:
        for device in (self.stand, self.probe):
            if device is not None:
                try:
                    device.close()
                except Exception:  # noqa: BLE001 - closing a dead link must not mask the reason
                    pass
        self.stand = self.probe = None

    def _set_state(self, state: str, reason: str | None = None, detail: dict | None = None) -> None:
        append_event(self.db, self.run_id, "state", state, detail=detail or {}, reason=reason)
        self.bus.publish({"type": "state", "run_id": self.run_id, "state": state, "reason": reason, **(detail or {})})

    def _end(self, state: str, reason: str) -> None:
        try:
            self._write_when_possible(lambda: self._set_state(state, reason=reason), abortable=False)
        except RunFinished:
            pass
        except _Shutdown:  # the engine stops before the database took the outcome: resumes on restart
            log.warning("run %s: could not journal %s (%s) before shutdown", self.run_id, state, reason)

    def _publish_pose(self, planned: PlannedPose, stage: str, **extra) -> None:
        done = planned.index
        remaining = len(self.plan.poses) - done
        average = sum(self.pose_seconds) / len(self.pose_seconds) if self.pose_seconds else None
        self.bus.publish({
            "type": "pose", "run_id": self.run_id, "stand_id": self.stand_id, "stage": stage,
            "pose_index": planned.index, "position": planned.pose.position, "phase": planned.phase,
            "inclination_deg": planned.pose.inclination_deg, "toolface_deg": planned.pose.toolface_deg,
            "azimuth_deg": planned.pose.azimuth_deg, "poses_total": len(self.plan.poses),
            "eta_s": None if average is None else average * remaining,
            "remaining_s": self._remaining_s(planned, stage), **extra,
        })

    def _remaining_s(self, planned: PlannedPose, stage: str) -> float:
        """The time left (rig.runner.plan.remaining_s), as GET /api/runs/{id} computes it from the journal."""
        if stage == "committed":
            return remaining_s(self.plan, self.options, planned.index + 1, self.measured_s, 0.0, self.binding.motion)
        return remaining_s(self.plan, self.options, planned.index, self.measured_s,
                           time.monotonic() - self.pose_started, self.binding.motion)


@contextmanager
def _publishing_readbacks(stand: Stand, publish: Callable, interval_s: float = LIVE_READBACK_S):
    """While the run waits for the stand, publish its readbacks taken while it moves (at most one every
    interval_s), so the live view shows the angles during a move. Why by wrapping read_state:
    wait_in_position polls the stand anyway, so the live angles cost no extra request on the wire."""
    own = "read_state" in getattr(stand, "__dict__", {})
    read = stand.read_state
    last = [float("-inf")]

    def read_and_publish():
        state = read()
        now = time.monotonic()
        if state.moving and now - last[0] >= interval_s:
            last[0] = now
            publish(state)
        return state
    stand.read_state = read_and_publish
    try:
        yield
    finally:
        if own:
            stand.read_state = read
        else:
            del stand.read_state


class WrongProbe(DeviceError):
    """The probe on the stand is not the one the run is for."""


class _Shutdown(RigError):
    """The engine stops: the run stays unfinished, to resume on restart."""
    error_kind = ErrorKind.STOPPED


class RepeatedFault(RigError, RuntimeError):
    """A device fault came back unchanged MAX_SAME_SUSPENSIONS times in a row: the run fails instead of cycling."""
    error_kind = ErrorKind.DEVICE


_NUMBERS = re.compile(r"[-+]?\d+(?:\.\d+)?")
def _pooled_std(sample: ProbeSample) -> float:
    """The accelerometer channels' pooled standard deviation of one reading, in the probe's unit."""
    return math.sqrt(sum(sample.channels[c].std ** 2 for c in ACCEL_CHANNELS) / len(ACCEL_CHANNELS))


def _merged(first: ProbeSample, more: ProbeSample, probe: Probe) -> ProbeSample:
    """Two samples of one pose as one: the statistics and the stationarity verdict over all their readings."""
    names = list(first.channels)
    rejected = {key: first.rejected.get(key, 0) + more.rejected.get(key, 0) for key in {*first.rejected, *more.rejected}}
    return summarise(names, first.raw + more.raw, rejected, getattr(probe, "spread_limit_g", SPREAD_LIMIT_G),
                     getattr(probe, "drift_limit_g", DRIFT_LIMIT_G))


def _reading(planned: PlannedPose, attempt: int, sample: ProbeSample, stand_angles: dict, settle_attempts: int,
             timing_s: dict) -> PoseReading:
    """The pose's reading: the means of the channels the probe has, the accelerometer's spreads."""
    channels = sample.channels
    pose = planned.pose
    return PoseReading(
        pose_index=planned.index, attempt=attempt, position=pose.position, inclination_deg=pose.inclination_deg,
        toolface_deg=pose.toolface_deg, azimuth_deg=pose.azimuth_deg, **stand_angles,
        **{name: channels[name].mean for name in CHANNELS if name in channels},
        **{std: channels[name].std for name, std in zip(ACCELEROMETER, ACCELEROMETER_STD)},
        count=channels[ACCELEROMETER[0]].count, rejected_count=sum(sample.rejected.values()), raw_samples=sample.raw,
        phase=planned.phase, extra={"rejected": dict(sample.rejected), "settle_attempts": settle_attempts,
                                    "spread_g": sample.spread_g, "drift_g": sample.drift_g, "timing_s": timing_s})


def _reason(error: BaseException) -> str:
    text = str(error) or error.__class__.__name__
    if isinstance(error, sqlite3.OperationalError):
        code = getattr(error, "sqlite_errorname", "")
        return (f"the database refused a write ({text}{', ' + code if code else ''}); "
                "free disk space or fix its permissions")
    return text
