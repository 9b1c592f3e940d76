"""The messages between rig serve's API process and its engine process (rig.runner.remote.wire), and its start."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rig.runner import InvalidTransition
from rig.store import NotFound, StandBusy
from rig.runner.remote.wire import EngineError, EngineUnavailable, decode, encode, error_from_payload, error_payload
from server.errors import _STATUS_OF


def round_trip(error: Exception) -> Exception:
    return error_from_payload(decode(encode({"error": error_payload(error)}))["error"])


@pytest.mark.parametrize("error", [StandBusy("sim-1", 7), InvalidTransition("run 3 is completed; it cannot be resumed"),
                                   NotFound("no run 9"), ValueError("bad option"),
                                   EngineUnavailable("restarting")])
def test_errors_the_api_has_a_status_for_keep_their_class_and_message(error):
    again = round_trip(error)
    assert type(again) is type(error) and str(again) == str(error)
    statuses = [status for cls, status in _STATUS_OF if isinstance(again, cls)]
    assert statuses == [status for cls, status in _STATUS_OF if isinstance(error, cls)]


def test_any_other_error_arrives_as_an_engine_error_naming_its_class():
    again = round_trip(ZeroDivisionError("division by zero"))
    assert type(again) is EngineError and str(again) == "ZeroDivisionError: division by zero"
    # a subclass of a carried class is not passed off as its base: KeyError is a LookupError, not NotFound
    assert type(round_trip(KeyError("x"))) is EngineError


def test_events_with_numpy_values_tuples_and_non_finite_floats_encode_as_plain_json():
    event = {"run_id": np.int64(3), "ax": np.float64(0.5), "angles": (1.0, 2.0), "std": np.array([1.0, 2.0]),
             "missing": float("nan"), "inf": float("inf"), "ok": True, "none": None}
    line = encode({"event": event})
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    assert json.loads(line)["event"] == {"run_id": 3, "ax": 0.5, "angles": [1.0, 2.0], "std": [1.0, 2.0],
                                         "missing": None, "inf": None, "ok": True, "none": None}


def test_a_line_that_is_not_an_object_is_refused():
    with pytest.raises(ValueError, match="not an object"):
        decode(b"[1, 2]\n")


def test_an_engine_process_that_cannot_start_says_why(tmp_path):
    """A real child process whose database path is a folder: it reports the failure, and start() raises it."""
    from rig.runner.remote.client import EngineStartError, RemoteEngine as EngineProcess

    engine = EngineProcess(tmp_path, stations=[])
    with pytest.raises(EngineStartError, match="the run engine process did not start: OperationalError"):
        engine.start()
    assert engine.restarts == 0  # a process that could not start is not started again and again
    with pytest.raises(EngineUnavailable):
        engine.active_runs()
