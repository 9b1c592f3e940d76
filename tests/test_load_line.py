"""The load benchmark's pipeline, small: `rig serve` with the 4 simulated stands of a `rig sim` process
behind a stations file (Modbus TCP, RTU and ASCII mixed) runs one whole calibration on each at once while the client loop queries runs and certificates.
Asserts that it works end to end and that every certificate is committed; no timing asserts (the numbers
are benchmarks/line_load.py's, kept in docs/benchmarks-load.md)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import line_load  # noqa: E402

pytestmark = pytest.mark.timeout(120)


def test_four_stands_under_queries_all_complete_with_certificates(tmp_path):
    result = line_load.run_scenario(4, time_scale=50, rate=20, protocols="modbus_tcp,modbus_rtu,ascii",
                                    timeout_s=90, tmp=tmp_path, log=lambda *_: None, separate_sim=True)
    assert result["runs"] == 4
    assert result["completed"] == 4, result["final_states"]
    assert result["certificates"] == 4  # committed with each run's 'completed'
    assert result["duplicate_poses"] == 0 and result["integrity"] == "ok"
    assert result["poses"] >= 4 * 53  # every committed pose after each run's first has its overhead
    assert all(math.isfinite(result["overhead_ms"][q]) for q in (50, 99))
    assert result["requests"] > 20 and result["request_errors"] == 0
    assert set(result["statuses"]) == {200}, result["statuses"]
    assert result["cpu_percent"] > 0 and result["rss_mib_max"] > 10 and result["fds_max"] > 0
    # the runs execute in the engine process, a child of rig serve's API process, and both are measured
    assert result["processes"] == 2 and 0 < result["api_cpu_percent"] < result["cpu_percent"]
    assert result["server_exit"] in (0, 130) and not result["server_errors"], result["server_errors"]


def test_overhead_is_wall_time_minus_the_simulated_physics():
    # a 90° inclination move: 20 °/s, 40 °/s² -> 0.5 s ramps, 4.5 s at speed, 5 s in all, plus the overshoot's settling
    t = line_load.motion_time_s((0.0, 0.0, 0.0), (90.0, 0.0, 0.0))
    assert 5.0 < t < 5.2
    assert line_load.motion_time_s((10.0, 20.0, 0.0), (10.0, 20.0, 0.0)) == 0.0
    # the longest axis decides: toolface 180° at 30 °/s, 60 °/s² -> 6.5 s
    assert line_load.motion_time_s((0.0, 0.0, 0.0), (10.0, 180.0, 0.0)) > 6.5
