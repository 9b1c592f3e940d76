"""The API side of the run-engine process: starts it, asks it, relays its events, restarts it if it ends.

`RemoteEngine` is a RunControl (rig.runner.run_control) as rig.runner.RunEngine is, but the runs
execute in a child process (rig.runner.remote.host) with an interpreter lock of its own: the API's
load no longer delays a pose. Each request is its method's name and keyword arguments on the wire.
Live events arrive on the socket and are published on a local EventBus, so SSE streams and the
stand monitor subscribe exactly as they would to a RunEngine.

If the engine process ends while the server runs (killed, crashed), pending requests fail with
EngineUnavailable (503: try again), and a new one starts after a short backoff and resumes the runs
from their journals, as a restart of `rig serve` would.

A watchdog asks the engine for a heartbeat every quarter of ``watchdog_s`` (default 10 s,
$RIG_ENGINE_WATCHDOG_S): an engine that does not answer one within ``watchdog_s`` hangs (stopped,
deadlocked, its request threads all stuck) and is killed with SIGKILL, so the supervisor starts a
new one that resumes the runs. Killing loses nothing: the runs' state is in their journals. The same
bound holds when `rig serve` stops: an engine that has not ended within STOP_GRACE_S of the shutdown
message is killed, so a hung engine cannot hold a SIGTERM up.
"""

from __future__ import annotations

import itertools
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import asdict
from pathlib import Path

from rig.errors import ErrorKind, InvalidInput, RigError
from rig.runner import EventBus, Subscription
from rig.runner.stations import Station
from rig.runner.remote.wire import EngineUnavailable, decode, encode, error_from_payload

log = logging.getLogger("rig.server")

START_TIMEOUT_S = 60.0
REQUEST_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 20.0
#: How long `stop` lets the engine end by itself (its shutdown waits up to ENGINE_SHUTDOWN_S, host.py, for
#: its runs' threads) before it is killed: with the API's own shutdown, `rig serve` ends within 10 s of a SIGTERM.
STOP_GRACE_S = 6.0
#: No heartbeat answer within this many seconds: the engine hangs and is killed (env RIG_ENGINE_WATCHDOG_S).
WATCHDOG_S = 10.0
WATCHDOG_ENV = "RIG_ENGINE_WATCHDOG_S"
RESTART_BACKOFF_S = (0.5, 1.0, 2.0, 5.0, 10.0)
STABLE_RUN_S = 60.0
RESTARTING = "the run engine is restarting; try again in a few seconds"


class EngineStartError(RigError, RuntimeError):
    """The engine process could not start: the message says why (its stderr says more)."""
    error_kind = ErrorKind.UNAVAILABLE


class _Pending:
    def __init__(self):
        self.done = threading.Event()
        self.message: dict | None = None


class RemoteEngine:
    """A RunControl whose runs execute in the engine process it starts, supervises and watches."""

    def __init__(self, db_path: Path, stations: list[Station], resume_unfinished: bool = True,
                 bus: EventBus | None = None, watchdog_s: float | None = None):
        self.db_path = db_path
        self.stations = stations
        self.resume_unfinished = resume_unfinished
        self.bus = bus or EventBus()
        self.resumed: list[int] = []
        self.pid: int | None = None
        self.restarts = 0
        self._sock: socket.socket | None = None
        self._send_lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._pending_lock = threading.Lock()
        self._ids = itertools.count(1)
        self._stopping = threading.Event()
        self._ready = threading.Event()
        self._fatal: str | None = None
        self._supervisor: threading.Thread | None = None
        self._process: subprocess.Popen | None = None
        self.watchdog_s = _watchdog_s() if watchdog_s is None else float(watchdog_s)
        self.watchdog_kills = 0

    # ----- RunControl: each request goes to the engine process's method of the same name ------------
    def start_run(self, stand_id: str, probe_serial: str, sequence: str = "yan2017-36", operator: str = "",
                  options: dict | None = None, procedure: dict | None = None,
                  operator_user: str | None = None) -> int:
        return self.request("start_run", stand_id=stand_id, probe_serial=probe_serial, sequence=sequence,
                            operator=operator, options=options, procedure=procedure, operator_user=operator_user)

    def pause(self, run_id: int) -> str:
        return self.request("pause", run_id=run_id)

    def resume(self, run_id: int) -> str:
        return self.request("resume", run_id=run_id)

    def abort(self, run_id: int, by: str = "") -> str:
        return self.request("abort", run_id=run_id, by=by)

    def active_runs(self) -> list[int]:
        return self.request("active_runs")

    def poll_idle_stand(self, stand_id: str) -> dict:
        return self.request("poll_idle_stand", stand_id=stand_id)

    def identify_probe(self, stand_id: str) -> dict:
        return self.request("identify_probe", stand_id=stand_id)

    def subscribe(self, run_id: int | None = None) -> Subscription:
        return self.bus.subscribe(run_id)

    # ----- lifetime ----------------------------------------------------------------------------------
    def start(self) -> "RemoteEngine":
        """Start the engine process and wait until it has resumed the unfinished runs."""
        self._supervisor = threading.Thread(target=self._supervise, name="engine-supervisor", daemon=True)
        self._supervisor.start()
        threading.Thread(target=self._watch, name="engine-watchdog", daemon=True).start()
        # The supervisor thread forks the engine: PR_SET_PDEATHSIG fires when the forking THREAD ends,
        # so it must be the thread that lives as long as the server does.
        if not self._ready.wait(START_TIMEOUT_S) or self._fatal:
            reason = self._fatal or f"no answer in {START_TIMEOUT_S:g} s"
            self.stop()
            raise EngineStartError(f"the run engine process did not start: {reason}")
        return self

    def stop(self) -> None:
        """Ask the engine to stop its runs (they stay unfinished, to resume) and wait for it; idempotent."""
        self._stopping.set()
        try:
            self._send({"op": "shutdown"})
        except (OSError, EngineUnavailable):
            pass
        if self._supervisor is not None and self._supervisor is not threading.current_thread():
            self._supervisor.join(STOP_GRACE_S)
            if self._supervisor.is_alive():  # it hangs: its runs stay unfinished either way, to resume
                log.error("the run engine process did not stop within %.0f s: killed", STOP_GRACE_S)
                self._kill()
                self._supervisor.join(5.0)

    def request(self, op: str, **args):
        """Ask the engine process; raises the engine's own error, or EngineUnavailable."""
        return self._ask(op, args, REQUEST_TIMEOUT_S)

    def _ask(self, op: str, args: dict, timeout_s: float):
        if not self._ready.is_set():
            raise EngineUnavailable(RESTARTING)
        request_id = next(self._ids)
        pending = _Pending()
        with self._pending_lock:
            self._pending[request_id] = pending
        try:
            try:
                self._send({"id": request_id, "op": op, "args": args})
            except OSError:  # it ended between the check above and the send
                raise EngineUnavailable(RESTARTING) from None
            if not pending.done.wait(timeout_s):
                raise EngineUnavailable(f"the run engine did not answer {op} in {timeout_s:g} s; "
                                        "try again, and if it persists restart rig serve")
        finally:
            with self._pending_lock:
                self._pending.pop(request_id, None)
        message = pending.message
        if "error" in message:
            raise error_from_payload(message["error"])
        return message["result"]

    def _send(self, message: dict) -> None:
        sock = self._sock
        if sock is None:
            raise EngineUnavailable("the run engine is not running; try again in a few seconds")
        with self._send_lock:
            sock.sendall(encode(message))

    # ----- the watchdog: a hung engine is killed, and the supervisor starts a new one --------------------
    def _watch(self) -> None:
        interval_s = max(0.1, self.watchdog_s / 4)
        while not self._stopping.wait(interval_s):
            process = self._process
            if process is None or not self._ready.is_set():
                continue  # starting or restarting: the supervisor waits for it
            try:
                self._ask("ping", {}, self.watchdog_s)
            except EngineUnavailable:
                if self._stopping.is_set() or process is not self._process or not self._ready.is_set():
                    continue  # it ended or is stopping meanwhile: not a hang
                self.watchdog_kills += 1
                log.error("the run engine process (pid %s) did not answer its heartbeat in %g s: killed; a new one "
                          "starts and resumes the runs", process.pid, self.watchdog_s)
                self._kill(process)
            except Exception:  # noqa: BLE001 - an error answer is an answer: the engine is alive
                pass

    def _kill(self, process: subprocess.Popen | None = None) -> None:
        process = process or self._process
        if process is not None and process.poll() is None:
            try:
                process.kill()
            except OSError:
                pass

    # ----- the supervisor: one engine process at a time, restarted if it ends ---------------------------
    def _supervise(self) -> None:
        failures = 0  # in a row: an engine that ran a while starts the backoff over
        while True:
            started = time.monotonic()
            code = self._run_one()
            if self._fatal and self.restarts:
                log.error("the run engine process could not start again: %s; runs cannot be started or resumed "
                          "until rig serve is restarted (reads still work)", self._fatal)
            if self._stopping.is_set() or self._fatal:
                return
            self.restarts += 1
            if time.monotonic() - started > STABLE_RUN_S:
                failures = 0
            delay = RESTART_BACKOFF_S[min(failures, len(RESTART_BACKOFF_S) - 1)]
            failures += 1
            log.error("the run engine process ended (exit code %s); starting a new one in %.1f s, %s", code, delay,
                      "which resumes the runs" if self.resume_unfinished else "which leaves its runs as they are "
                      "(--no-resume: resume them one by one)")
            if self._stopping.wait(delay):
                return

    def _run_one(self) -> int | None:
        """Start one engine process, relay its messages until it ends; returns its exit code."""
        mine, theirs = socket.socketpair()
        try:
            process = subprocess.Popen(
                [sys.executable, "-m", "rig.runner.remote.host", "--fd", str(theirs.fileno()),
                 "--parent-pid", str(os.getpid())],
                pass_fds=[theirs.fileno()], stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self._sock, self.pid, self._process = mine, process.pid, process
        try:
            mine.sendall(encode({"db_path": str(self.db_path), "stations": [asdict(s) for s in self.stations],
                                 "resume_unfinished": self.resume_unfinished}))
            self._relay(mine.makefile("rb"))
        except OSError:
            pass
        finally:
            self._ready.clear()
            self._sock = None
            self._fail_pending()
            mine.close()
        try:
            return process.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            return process.wait(5.0)

    def _relay(self, reader) -> None:
        for line in reader:
            message = decode(line)
            if "event" in message:
                self.bus.publish(message["event"])
            elif "id" in message:
                with self._pending_lock:
                    pending = self._pending.get(message["id"])
                if pending is not None:
                    pending.message = message
                    pending.done.set()
            elif "ready" in message:
                self.resumed = list(message["ready"].get("resumed", []))
                self._ready.set()
            elif "fatal" in message:
                self._fatal = str(message["fatal"])
                self._ready.set()  # start() sees _fatal and raises

    def _fail_pending(self) -> None:
        with self._pending_lock:
            pending = list(self._pending.values())
        for item in pending:
            item.message = {"error": {"type": "EngineUnavailable",
                                      "message": "the run engine process ended during the request; its runs "
                                                 "resume when it restarts (in a few seconds): try again"}}
            item.done.set()


def _watchdog_s() -> float:
    """WATCHDOG_S, or $RIG_ENGINE_WATCHDOG_S (seconds, positive) where a test or a slow machine sets another."""
    text = os.environ.get(WATCHDOG_ENV, "").strip()
    if not text:
        return WATCHDOG_S
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not value > 0:
        raise InvalidInput(f"{WATCHDOG_ENV}={text!r}: give the engine watchdog's timeout as a positive number of seconds")
    return value
