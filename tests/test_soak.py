"""A short soak (benchmarks/soak.py with 20 runs on 4 stands): no growth of open files or threads.

The full benchmark (200 runs) reports the RSS slope in docs/benchmarks-soak.md; here the check is
the one that must hold exactly: after the last round of runs the process has the file descriptors
and threads it had after the first round.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(120)


def load_soak():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
    spec = importlib.util.spec_from_file_location("soak_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_twenty_runs_on_four_stands_leak_no_files_or_threads(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    result = load_soak().soak(runs=20, stands=4, time_scale=200.0, timeout_s=90.0, db_dir=str(tmp_path))
    assert result["states"] == {"completed": 20}
    assert result["certificates"] == 20 and result["integrity"] == "ok"
    first, last = result["samples"][0], result["samples"][-1]
    assert last["fds"] == first["fds"], result["fds"]
    assert last["threads"] == first["threads"] == result["baseline"]["threads"], result["threads"]
    assert last["rss_kib"] - first["rss_kib"] < 16 * 1024  # a loose bound; the benchmark reports the slope
