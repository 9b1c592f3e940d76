"""How the suite is run fast (scripts/test, README.md): side by side on pytest-xdist workers, a test
module at a time per worker, and then the tests marked `serial` one after another, alone.

`serial` marks a test whose assertions hold on wall-clock time (a watchdog's seconds, a reply within a
timeout of 0.1 s, sign-in taking the same time for every user): on a busy 2-core machine the other
workers' load would make such a test fail for no fault of the code. `--serial=skip` leaves them out (the
parallel pass), `--serial=only` runs only them (the serial pass); a plain `pytest` runs everything, as before.

The slowest modules are moved to the front so that, with modules dealt out to workers in collection order,
no worker starts a minute-long module when the others are already done.
"""

from __future__ import annotations

import pytest

#: The slowest modules first, from a `--durations` profile of the whole suite (about 20-90 s each); the
#: others keep their order. Only the schedule depends on this list, never a result.
SLOW_FIRST = (
    "test_wheel.py", "test_server_crash.py", "test_web_hardening.py", "test_procedures.py", "test_runner_e2e.py",
    "test_ui_i18n_layout.py", "test_runner_engine.py", "test_probe_formats.py", "test_qa_trend.py",
    "test_ui_station.py", "test_runner_magnetic.py", "test_schema.py", "test_signin.py", "test_faults_runner.py",
    "test_stations_one_format.py", "test_server_faults.py", "test_soak.py",
)


def pytest_addoption(parser):
    parser.addoption("--serial", choices=("include", "skip", "only"), default="include",
                     help="tests marked serial: run them with the others (include, the default), leave them out "
                          "(skip: the parallel pass of scripts/test) or run only them (only: its serial pass)")


def pytest_collection_modifyitems(config, items):
    which = config.getoption("--serial")
    if which != "include":
        keep, dropped = [], []
        for item in items:
            is_serial = item.get_closest_marker("serial") is not None
            (keep if is_serial == (which == "only") else dropped).append(item)
        if dropped:
            config.hook.pytest_deselected(items=dropped)
        items[:] = keep
    rank = {name: k for k, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each module keeps its order
