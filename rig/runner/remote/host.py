"""The run-engine process of `rig serve`: the runs' threads, their devices and the idle-stand polls.

Started by rig.runner.remote.client with one end of a socket pair as file descriptor --fd; it takes
its configuration as the first message, answers the API's requests through a table of operations
(the RunControl requests of its RunEngine, and the watchdog's ping) and forwards every live event
(messages: rig.runner.remote.wire). It holds no state the database does not: killing it loses
nothing, and the next one resumes the runs from their journals.

It dies with the API process: the kernel kills it when its parent ends (PR_SET_PDEATHSIG), so a
`kill -9` of `rig serve` stops the runs at once, as it did when they shared a process, and a
restart resumes them. SIGINT and SIGTERM are ignored: they reach the whole process group (Ctrl-C,
a service manager), and the API process then stops this one with a shutdown message. A closed
socket stops it the same way: its runs stay unfinished, to resume.
"""

from __future__ import annotations

import argparse
import ctypes
import logging
import os
import queue
import signal
import socket
import sys
import threading
from contextlib import closing
from typing import Callable

from rig.errors import ErrorKind, InvalidInput, kind_of
from rig.runner import RunEngine
from rig.runner.gc_pauses import freeze_startup_objects
from rig.runner.run_control import REQUESTS
from rig.runner.stations import Station, bindings
from rig.runner.remote.wire import decode, encode, error_payload

log = logging.getLogger("rig.engine")

#: Requests handled at once; the API's own thread pool bounds how many arrive.
REQUEST_WORKERS = 8
#: How long a shutdown waits for the runs' threads: the API process kills an engine that takes much longer
#: (rig.runner.remote.client.STOP_GRACE_S), so `rig serve` ends within 10 s of a SIGTERM.
ENGINE_SHUTDOWN_S = 4.0
PR_SET_PDEATHSIG = 1


class EngineHost:
    def __init__(self, sock: socket.socket):
        self._sock = sock
        self._send_lock = threading.Lock()
        self._stopping = threading.Event()
        self.engine: RunEngine | None = None
        #: operation name -> handler called with the request's args as keywords (made by _start).
        self.operations: dict[str, Callable] = {}

    def send(self, message: dict) -> None:
        self._send_bytes(encode(message))

    def _send_bytes(self, data: bytes) -> None:
        with self._send_lock:
            self._sock.sendall(data)

    def serve(self) -> int:
        reader = self._sock.makefile("rb")
        first = reader.readline()
        if not first:
            return 0  # the API process went away before it configured us
        try:
            self._start(decode(first))
        except Exception as error:  # noqa: BLE001 - the API prints it and exits: say what failed
            log.exception("the run engine could not start")
            self.send({"fatal": f"{type(error).__name__}: {error}"})
            return 1
        # A fixed pool, started now: a pool that grows on demand (ThreadPoolExecutor) adds a thread whenever
        # a request arrives before the last worker has marked itself idle, so the count would drift to its
        # maximum over a shift and a soak could not tell that from a leak.
        requests: queue.Queue = queue.Queue()
        workers = [threading.Thread(target=self._work, args=(requests,), name=f"engine-request-{k}", daemon=True)
                   for k in range(REQUEST_WORKERS)]
        for worker in workers:
            worker.start()
        try:
            for line in reader:
                message = decode(line)
                if message.get("op") == "shutdown":
                    break
                requests.put(message)
        finally:
            self._stopping.set()
            self.engine.shutdown(ENGINE_SHUTDOWN_S)  # runs stay unfinished and resume in the next engine
            for _ in workers:
                requests.put(None)
            for worker in workers:
                worker.join(5.0)
        return 0

    def _work(self, requests: queue.Queue) -> None:
        while (message := requests.get()) is not None:
            self._answer(message)

    def _start(self, config: dict) -> None:
        stations = [Station(**station) for station in config["stations"]]
        self.engine = RunEngine(config["db_path"], bindings(stations))
        self.operations = {**{op: getattr(self.engine, op) for op in REQUESTS}, "ping": self._ping}
        subscription = self.engine.subscribe(None)  # before any run starts, so no event falls outside it
        threading.Thread(target=self._forward_events, args=(subscription,), name="engine-events",
                         daemon=True).start()
        resumed = self.engine.resume_unfinished() if config.get("resume_unfinished", True) else []
        freeze_startup_objects()
        self.send({"ready": {"resumed": resumed, "pid": os.getpid()}})

    def _forward_events(self, subscription) -> None:
        while not self._stopping.is_set():
            event = subscription.get(0.5)
            if event is None:
                continue
            try:
                self.send({"event": event})
            except OSError:
                return  # the API process is gone; serve() ends on the closed socket
            except (TypeError, ValueError):  # a value JSON cannot hold: the live view loses it, the journal has it
                log.exception("a live %s event could not be sent to the API process", event.get("type"))

    def _answer(self, message: dict) -> None:
        request_id = message.get("id")
        try:  # encoded here, so that an answer JSON cannot hold is an error answer too
            data = encode({"id": request_id, "result": self._call(message.get("op"), message.get("args") or {})})
        except Exception as error:  # noqa: BLE001 - every failure goes back to the request that caused it
            if kind_of(error) is ErrorKind.INTERNAL:  # not a project error: a bug, logged with its trace
                log.exception("engine request %s failed", message.get("op"))
            data = encode({"id": request_id, "error": error_payload(error)})
        try:
            self._send_bytes(data)
        except OSError:
            pass  # the API process is gone

    def _call(self, op: str, args: dict):
        handler = self.operations.get(op)
        if handler is None:
            raise InvalidInput(f"unknown engine request {op!r}")
        return handler(**args)

    def _ping(self) -> dict:
        """The API's watchdog: answered by a request thread, through the engine's lock."""
        return {"pid": os.getpid(), "active_runs": len(self.engine.active_runs())}


def _die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent ends; a parent already gone: exit now."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the closed socket still ends this process
        pass
    if os.getppid() != parent_pid:
        os._exit(0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="the run-engine process of rig serve (started by it)")
    parser.add_argument("--fd", type=int, required=True, help="this end of the socket pair")
    parser.add_argument("--parent-pid", type=int, required=True)
    args = parser.parse_args(argv)
    _die_with_parent(args.parent_pid)
    # Ctrl-C, and a service manager's SIGTERM, reach the whole process group: the API process stops its
    # engine itself (a shutdown message), after its last request, so this one waits for that.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    logging.basicConfig(level=logging.WARNING, format="rig serve (engine): %(levelname)s %(message)s",
                        stream=sys.stderr)
    with closing(socket.socket(fileno=args.fd)) as sock:
        return EngineHost(sock).serve()


if __name__ == "__main__":
    sys.exit(main())
