"""The one root error and its kinds (rig.errors): every class shares it, and the CLI's exit code, the API's
status and the engine wire derive from the kind; an unexpected exception is a bug, never a polite 422."""

from __future__ import annotations

import importlib
import inspect
import logging
import pkgutil
import tomllib
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

import rig
import server
from rig.cli.main import exit_code_of, report
from rig.errors import INTERNAL_EXIT_CODE, REGISTRY, ErrorKind, InvalidInput, RigError, kind_of
from rig.store import NotFound, StandBusy
from rig.store.run_states import (ACTIVE_STATES, NEXT_STATES, OPERATIONS, RUN_STATES, STANDLESS_STATES,
                                  TERMINAL_STATES, InvalidTransition, check_operation)
from rig.runner.remote.wire import EngineError, decode, encode, error_from_payload, error_payload
from server.errors import install_error_handlers

def _project_modules():
    for package in (rig, server):
        root = Path(package.__file__).parent
        for info in pkgutil.walk_packages([str(root)], prefix=package.__name__ + "."):
            yield info.name


def test_every_exception_class_of_rig_and_server_shares_the_root():
    outside = []
    for name in _project_modules():
        module = importlib.import_module(name)
        for _, value in inspect.getmembers(module, inspect.isclass):
            if (value.__module__ == name and issubclass(value, BaseException) and not issubclass(value, RigError)
                    and value.__name__ != "_TermiosError"):  # stands in for termios.error off POSIX
                outside.append(f"{name}.{value.__name__}")
    assert not outside, outside
    assert {"StandBusy", "NotFound", "SequenceError", "DeviceTimeout", "InvalidTransition"} <= set(REGISTRY)


def test_builtin_bases_stay_where_code_catches_them():
    from rig.plans.sequences import SequenceError
    from rig.resources import DataFolderMissing

    assert issubclass(SequenceError, ValueError) and issubclass(NotFound, LookupError)
    assert issubclass(InvalidInput, ValueError) and issubclass(DataFolderMissing, FileNotFoundError)


def test_the_kind_decides_exit_code_and_status():
    assert exit_code_of(StandBusy("sim-1", 3)) == 1 and exit_code_of(InvalidInput("bad serial")) == 1
    assert exit_code_of(FileNotFoundError("readings.csv")) == 1  # a file the user named
    assert exit_code_of(tomllib.TOMLDecodeError("not TOML")) == 1
    assert exit_code_of(ValueError("a bare ValueError")) == INTERNAL_EXIT_CODE  # the project's checks raise InvalidInput
    assert exit_code_of(KeyError("a bug")) == INTERNAL_EXIT_CODE and exit_code_of(EngineError("x")) == INTERNAL_EXIT_CODE
    assert kind_of(ZeroDivisionError()) is ErrorKind.INTERNAL
    assert [kind_of(e).http_status for e in (NotFound("no run 3"), StandBusy("s", 1), InvalidInput("x"))] == [
        404, 409, 422]


def test_an_unexpected_exception_in_the_cli_is_an_internal_error_with_its_trace(capsys):
    try:
        {}["missing"]
    except KeyError as error:
        assert report("runs", error) == INTERNAL_EXIT_CODE
    err = capsys.readouterr().err
    assert "Traceback" in err and "rig runs: internal error: KeyError" in err
    assert report("runs", StandBusy("sim-1", 3)) == 1
    assert capsys.readouterr().err.startswith("rig runs: error: stand 'sim-1' is busy with run 3")


def test_the_wire_keeps_class_kind_code_and_params():
    again = error_from_payload(decode(encode({"error": error_payload(
        NotFound("no run 9; `rig runs list` shows the runs", code="run_not_found", run_id=9))}))["error"])
    assert type(again) is NotFound and again.code == "run_not_found" and again.facts() == {"run_id": 9}
    busy = error_from_payload(decode(encode({"error": error_payload(StandBusy("sim-1", 7))}))["error"])
    assert type(busy) is StandBusy and busy.facts() == {"stand": "sim-1", "run_id": 7}
    unknown = error_from_payload({"kind": "busy", "type": "SomeNewError", "message": "held", "code": None,
                                  "params": {}})
    assert type(unknown) is RigError and unknown.error_kind is ErrorKind.BUSY and str(unknown) == "held"


def _app() -> FastAPI:
    app = FastAPI()
    install_error_handlers(app)

    @app.get("/bug")
    def bug():
        raise ValueError("an unexpected value deep inside")

    @app.get("/serial")
    def serial():
        raise InvalidInput("the probe serial is empty; scan or type it again")

    @app.get("/run")
    def run():
        raise InvalidTransition("run 4 is completed; it cannot be resumed", run_id=4, state="completed")

    @app.get("/busy")
    def busy():
        raise StandBusy("sim-1", 7)
    return app


def test_the_api_answers_a_project_error_by_its_kind_and_a_bug_with_500_and_a_log_line(caplog):
    client = TestClient(_app(), raise_server_exceptions=False)
    with caplog.at_level(logging.ERROR, logger="rig.server"):
        bug = client.get("/bug")
    assert bug.status_code == 500 and bug.json()["code"] == "server_error"
    assert "an unexpected value" not in bug.text and "unexpected error in GET /bug" in caplog.text
    serial = client.get("/serial")
    assert serial.status_code == 422 and serial.json() == {
        "code": "invalid_request", "params": {}, "detail": "the probe serial is empty; scan or type it again"}
    run = client.get("/run", headers={"Accept-Language": "zh"})
    assert run.status_code == 409 and run.json()["code"] == "run_state_conflict"
    assert run.json()["params"] == {"run_id": 4, "state": "completed"}
    assert client.get("/busy").json()["params"] == {"stand": "sim-1", "run_id": 7}


def test_the_run_state_table_derives_the_state_lists():
    assert RUN_STATES == ("queued", "running", "paused", "suspended", "awaiting_release", "aborted", "failed",
                          "rejected", "completed")
    assert TERMINAL_STATES == ("aborted", "failed", "rejected", "completed")
    assert ACTIVE_STATES == ("queued", "running", "paused", "suspended")
    assert STANDLESS_STATES == ("awaiting_release", *TERMINAL_STATES)
    assert all(set(following) <= set(RUN_STATES) and "queued" not in following for following in NEXT_STATES.values())
    assert all(set(states) <= set(RUN_STATES) for states in OPERATIONS.values())
    with pytest.raises(InvalidTransition, match="only a queued, running or suspended run can be paused") as refused:
        check_operation(3, "paused", "pause")
    assert refused.value.code == "run_state_conflict" and refused.value.facts() == {"run_id": 3, "state": "paused"}
    with pytest.raises(InvalidTransition, match="already awaiting_release; QA releases or rejects it"):
        check_operation(3, "awaiting_release", "abort")
    check_operation(3, "awaiting_release", "release")
