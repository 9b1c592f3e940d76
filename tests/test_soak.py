"""Short soaks (benchmarks/soak.py and soak_server.py, 20 runs on 4 stands): no growth of open files or threads.

The full benchmarks (200 runs) report the RSS slope in docs/benchmarks-soak.md and
docs/benchmarks-soak-server.md; here the check is the one that must hold exactly: after the last round
of runs each process has the file descriptors and threads it had after the first round.
"""

from __future__ import annotations

import pytest

from tests.benchmark_modules import load_benchmark

pytestmark = pytest.mark.timeout(120)


def test_twenty_runs_on_four_stands_leak_no_files_or_threads(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    result = load_benchmark("soak").soak(runs=20, stands=4, time_scale=200.0, timeout_s=90.0, db_dir=str(tmp_path))
    assert result["states"] == {"completed": 20}
    assert result["certificates"] == 20 and result["integrity"] == "ok"
    first, last = result["samples"][0], result["samples"][-1]
    assert last["fds"] == first["fds"], result["fds"]
    assert last["threads"] == first["threads"] == result["baseline"]["threads"], result["threads"]
    assert last["rss_kib"] - first["rss_kib"] < 16 * 1024  # a loose bound; the benchmark reports the slope


def test_twenty_runs_through_rig_serve_leak_no_files_or_threads_in_either_process(tmp_path):
    result = load_benchmark("soak_server").soak(runs=20, stands=4, time_scale=200.0, timeout_s=90.0, tmp=tmp_path)
    assert result["states"] == {"completed": 20}
    assert result["certificates"] == 20 and result["integrity"] == "ok" and result["engine_restarts"] == 0
    first, last = result["samples"][0], result["samples"][-1]
    for role in ("api", "engine"):
        assert last[role]["fds"] == first[role]["fds"], (role, result["fds"])
        assert last[role]["threads"] == first[role]["threads"], (role, result["threads"])
        assert last[role]["rss_kib"] - first[role]["rss_kib"] < 16 * 1024  # loose; the benchmark gives the slope
