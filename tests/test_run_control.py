"""One run-control interface (rig.runner.run_control): the in-process engine and the engine process's client
offer the same methods with the same signatures, so the API cannot tell them apart."""

from __future__ import annotations

import inspect

import pytest

from rig.runner import RunEngine
from rig.runner.remote.client import RemoteEngine
from rig.runner.run_control import REQUESTS, RunControl

METHODS = [name for name, _ in inspect.getmembers(RunControl, inspect.isfunction) if not name.startswith("_")]


@pytest.mark.parametrize("implementation", [RunEngine, RemoteEngine])
def test_both_engines_implement_every_run_control_method_with_its_signature(implementation):
    assert set(REQUESTS) < set(METHODS) and set(METHODS) - set(REQUESTS) == {"subscribe"}
    for name in METHODS:
        assert inspect.signature(getattr(implementation, name)) == inspect.signature(getattr(RunControl, name)), name


def test_an_in_process_engine_is_a_run_control(tmp_path):
    assert isinstance(RunEngine(tmp_path / "x.db", {}), RunControl)
