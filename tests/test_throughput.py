"""Throughput: the one motion model, `rig sequences design|order|time`, adaptive sampling, yan2017-fast.

The CLI tests run `rig` as a process; the runs talk to `rig sim` over 127.0.0.1 (tests/runner_fixtures.py).
"""

from __future__ import annotations

import math
import re
import sqlite3
import tomllib
from contextlib import closing
from pathlib import Path

import numpy as np
import pytest

from rig import store
from rig.plans import procedures, sequences
from rig.calibration.frames import angle_difference_deg, inclination_deg, toolface_deg
from rig.calibration.simprobe import SimulatedProbe
from rig.calibration.design import DesignError, angle_error_deg_per_100ug, d_optimal, i_optimal, rank_check
from rig.calibration.models import YAN2017
from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan, pose_times
from rig.sim.physics import AxisMotion
from rig.stand.motion import DEFAULT_PROFILE, profile_from_config
from tests.benchmark_modules import load_benchmark
from tests.runner_fixtures import calibrate_args, rig, sim_process

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(240)


# ----- the motion model -----------------------------------------------------------------------------------
def test_the_simulator_moves_by_the_motion_model():
    """A simulated axis settles exactly when the model says the move is done (one model, not two)."""
    for target in (0.5, 10.0, 90.0, 180.0):
        axis = AxisMotion("inclination", DEFAULT_PROFILE.inclination, 0.0)
        axis.command(target, 0.0)
        model_s = DEFAULT_PROFILE.move_s((0.0, 0.0, 0.0), (target, 0.0, 0.0))
        assert axis.motion_time_s() == pytest.approx(model_s)
        assert not axis.settled(model_s - 1e-3) and axis.settled(model_s + 1e-6)


def test_axes_move_together_and_the_slowest_decides():
    # toolface 180° at 30 °/s, 60 °/s²: 6.5 s; inclination 10° in 1 s: the move takes the toolface's time
    move = DEFAULT_PROFILE.move((0.0, 0.0, 0.0), (10.0, 180.0, 0.0))
    assert move.travel_s == pytest.approx(180 / 30 + 30 / 60)
    # a toolface on a cable turns the long way from 350° to 10°; one that wraps takes 20°
    cable = DEFAULT_PROFILE.move_s((0.0, 350.0, 0.0), (0.0, 10.0, 0.0))
    wrapping = profile_from_config({"toolface": {"wraps": True}}).move_s((0.0, 350.0, 0.0), (0.0, 10.0, 0.0))
    assert cable > 10.0 and wrapping < 2.0


def test_stations_motion_tables_are_checked():
    faster = profile_from_config({"inclination": {"speed_deg_s": 40, "accel_deg_s2": 80}})
    assert faster.inclination.speed_deg_s == 40 and faster.toolface == DEFAULT_PROFILE.toolface
    for bad, message in [({"tilt": {}}, "unknown axis"), ({"toolface": {"speed": 3}}, "unknown key"),
                         ({"toolface": {"speed_deg_s": -1}}, "positive"), ({"toolface": {"wraps": 1}}, "true or false")]:
        with pytest.raises(ValueError, match=message):
            profile_from_config(bad)


# ----- design -----------------------------------------------------------------------------------------------
def test_design_with_too_few_poses_is_refused_with_the_reason(tmp_path):
    out = tmp_path / "seven.toml"
    result = rig("sequences", "design", "--model", "yan2017", "--poses", "7", "-o", str(out))
    assert result.returncode == 1
    assert "8 coefficients per axis" in result.stderr and "at least 8 poses" in result.stderr
    assert not out.exists()
    with pytest.raises(DesignError, match="cannot determine"):
        d_optimal(YAN2017, 5)


def test_design_is_full_rank_within_the_range_and_reproducible(tmp_path):
    out = tmp_path / "mine-18.toml"
    result = rig("sequences", "design", "--model", "yan2017", "--poses", "18", "--seed", "3",
                 "--inclination-range", "-60", "60", "-o", str(out))
    assert result.returncode == 0, result.stderr
    designed = sequences.load(out)
    assert designed.name == "mine-18" and len(designed.poses) == 18
    assert np.all(np.abs(designed.inclinations_deg) <= 60)
    assert rank_check(YAN2017, designed.inclinations_deg, designed.toolfaces_deg) == (8, 8, 8)
    again = tmp_path / "again.toml"
    rig("sequences", "design", "--poses", "18", "--seed", "3", "--inclination-range", "-60", "60", "-o", str(again))
    assert [p for p in sequences.load(again).poses] == list(designed.poses)
    assert "I-optimal for the angle errors" in sequences.load(out).source  # the default criterion
    d_out = tmp_path / "mine-18-d.toml"
    result = rig("sequences", "design", "--poses", "18", "--seed", "3", "--inclination-range", "-60", "60",
                 "--criterion", "d", "-o", str(d_out))
    assert result.returncode == 0 and "D-optimal" in result.stdout, result.stderr
    d_design = d_optimal(YAN2017, 18, seed=3, inclination_range_deg=(-60.0, 60.0))
    assert sorted((p.inclination_deg, p.toolface_deg) for p in sequences.load(d_out).poses) == sorted(
        zip(d_design.inclination_deg.tolist(), d_design.toolface_deg.tolist()))


def test_rank_check_finds_a_set_that_cannot_determine_the_model():
    # Table 1's first half only: inclination sweep at toolface 0 leaves x's terms undetermined
    table1 = sequences.load("yan2017-36")
    ranks = rank_check(YAN2017, table1.inclinations_deg[:18], table1.toolfaces_deg[:18])
    assert min(ranks) < 8
    assert rank_check(YAN2017, table1.inclinations_deg, table1.toolfaces_deg) == (8, 8, 8)


def test_yan2017_fast_is_the_documented_design_in_travel_order():
    fast = sequences.load("yan2017-fast")
    design = d_optimal(YAN2017, 24, seed=1)
    assert sorted((p.inclination_deg, p.toolface_deg) for p in fast.poses) == sorted(
        zip(design.inclination_deg.tolist(), design.toolface_deg.tolist()))
    verify = sequences.load("verify-fast")
    assert verify.purpose == "verification" and len(verify.poses) >= 9
    assert np.all(np.abs(verify.inclinations_deg) <= 75) and len(set(verify.toolfaces_deg)) >= 3
    fast_30 = sequences.load("yan2017-fast-30")
    fitted = {(p.inclination_deg, p.toolface_deg)
              for p in (*fast.poses, *fast_30.poses, *sequences.load("yan2017-36").poses)}
    assert not fitted & {(p.inclination_deg, p.toolface_deg) for p in verify.poses}


def test_the_fast_procedure_measures_the_i_optimal_30_and_version_1_keeps_its_sequence():
    """Version 2 calibrates with yan2017-fast-30; yan2017-fast, which version 1's record names, never changes."""
    procedure = tomllib.loads((REPO / "procedures" / "yan2017-fast.toml").read_text())
    assert procedure["version"] == 2 and procedure["calibration"] == "yan2017-fast-30"
    # the sha256 version 1's runs and certificates recorded: a changed file would make them lie
    assert sequences.load("yan2017-fast").sha256 == "650df48c9223c5540d8f6bec8c2f4649107fe42a63d7c972781eb71234aeda66"
    fast_30 = sequences.load("yan2017-fast-30")
    design = i_optimal(YAN2017, 30, seed=1)
    assert sorted((p.inclination_deg, p.toolface_deg) for p in fast_30.poses) == sorted(
        zip(design.inclination_deg.tolist(), design.toolface_deg.tolist()))
    assert design.rank == (8, 8, 8)
    # the criterion it minimises is lower than the D-optimal design's of the same size
    d_30 = d_optimal(YAN2017, 30, seed=1)
    assert design.angle_error_deg_per_100ug < d_30.angle_error_deg_per_100ug
    assert angle_error_deg_per_100ug(YAN2017, d_30.inclination_deg, d_30.toolface_deg) == pytest.approx(
        d_30.angle_error_deg_per_100ug)


# ----- order and time ---------------------------------------------------------------------------------------
def _motion_s(sequence) -> float:
    return DEFAULT_PROFILE.path_s([(p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in sequence.poses])


def test_order_keeps_the_poses_and_reduces_the_modelled_motion_time(tmp_path):
    for name in ("verify-production", "yan2017-sphere-24"):
        out = tmp_path / f"{name}-travel.toml"
        result = rig("sequences", "order", name, "-o", str(out))
        assert result.returncode == 0, result.stderr
        before, after = sequences.load(name), sequences.load(out)
        angles = lambda seq: sorted((p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in seq.poses)  # noqa: E731
        assert angles(after) == angles(before)
        assert after.purpose == before.purpose and len(after.poses) == len(before.poses)
        assert _motion_s(after) < 0.7 * _motion_s(before), (name, _motion_s(before), _motion_s(after))
        was, now = (float(x) for x in re.search(r"motion ([\d.]+) s -> ([\d.]+) s", result.stdout).groups())
        assert now < was


def test_order_uses_the_stands_speeds_from_the_stations_file(tmp_path):
    stations = tmp_path / "stations.toml"
    stations.write_text('[stands.s1]\nurl = "modbus-tcp://127.0.0.1:1"\nprobe = "serial:///dev/null"\n'
                        '[stands.s1.motion]\ntoolface = { speed_deg_s = 60, accel_deg_s2 = 120, wraps = true }\n')
    out = tmp_path / "fast-table.toml"
    result = rig("sequences", "order", "verify-production", "--stations", str(stations), "--stand", "s1",
                 "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "stand s1" in result.stdout
    bad = rig("sequences", "order", "verify-production", "--stations", str(stations), "--stand", "nope",
              "-o", str(out))
    assert bad.returncode == 1 and "no stand 'nope'" in bad.stderr


def test_time_prints_the_table_of_motion_dwell_settle_sampling():
    result = rig("sequences", "time", "yan2017-36", "verify-production")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[1].split() == ["sequence", "poses", "motion_s", "dwell_s", "settle_s", "sampling_s", "total_s"]
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in lines[2:]}
    assert set(rows) == {"yan2017-36", "verify-production", "total"}
    for values in rows.values():
        assert values[-1] == pytest.approx(sum(values[1:5]), abs=0.11)
    assert rows["total"][0] == 54
    plan = RunPlan.make("yan2017-36", RunOptions())
    modelled = sum(t.total_s for t in pose_times([p.pose for p in plan.poses], RunOptions()))
    assert rows["total"][-1] == pytest.approx(modelled, abs=0.1)
    # dwell 0.2 s and 64 readings at 100 Hz a pose
    assert rows["yan2017-36"][2] == pytest.approx(36 * 0.2, abs=0.05)
    assert rows["yan2017-36"][4] == pytest.approx(36 * 0.64, abs=0.05)
    adaptive = rig("sequences", "time", "yan2017-fast-30", "verify-fast", "--option", "adaptive_sampling=true")
    fast_total = float(adaptive.stdout.splitlines()[-1].split()[-1])
    assert fast_total <= 0.5 * rows["total"][-1]
    bad = rig("sequences", "time", "yan2017-36", "--option", "samples_min=2")
    assert bad.returncode == 1 and "samples_min" in bad.stderr


# ----- runs: adaptive sampling, the fast procedure ----------------------------------------------------------
def _counts(db: Path) -> list[int]:
    with closing(sqlite3.connect(db)) as conn:
        return [row[0] for row in conn.execute("SELECT count FROM pose_readings ORDER BY id")]


@pytest.fixture(scope="module")
def sim():
    with sim_process(stands=1, seed=5) as endpoints:
        yield endpoints


@pytest.mark.parametrize("target_g, expected", [(1e-3, "floor"), (1e-6, "cap"), (75e-6, "between")])
def test_adaptive_sampling_stops_between_floor_and_cap(sim, tmp_path, target_g, expected):
    db = tmp_path / "adaptive.db"
    args = calibrate_args(sim, db, "modbus_tcp", 0, "--sequence", "yan2017-sphere-12", "--option", "verification=",
                          "--option", "adaptive_sampling=true", "--option", f"sampling_target_g={target_g}",
                          "--option", "samples_min=12", "--option", "samples_max=40", "--quiet")
    result = rig(*args, env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert result.returncode in (0, 3), result.stdout + result.stderr
    counts = _counts(db)
    assert counts and all(12 <= c <= 40 for c in counts)
    if expected == "floor":
        assert set(counts) == {12}
    elif expected == "cap":
        assert set(counts) == {40}
    else:  # 300 µg noise at a 75 µg target: 1.2·(300/75)² ≈ 20 readings, give or take the noise's own spread
        assert 12 < float(np.median(counts)) < 40


def test_yan2017_fast_through_rig_calibrate_completes_with_a_certificate(sim, tmp_path):
    """The procedure file's calibration, verification and run options, as `rig calibrate` runs them."""
    procedure = tomllib.loads((REPO / "procedures" / "yan2017-fast.toml").read_text())
    options = {key: procedure[key] for key in ("model", "samples_per_pose", "adaptive_sampling", "sampling_target_g",
                                               "samples_min", "samples_max")}
    options.update(procedure["decision"])
    options.pop("max_azimuth_error_deg")
    RunOptions.from_dict(options)  # every key the procedure sets is a run option
    db = tmp_path / "fast.db"
    extra = ["--sequence", procedure["calibration"], "--option", f"verification={procedure['verification'][0]}"]
    for key, value in options.items():
        extra += ["--option", f"{key}={str(value).lower() if isinstance(value, bool) else value}"]
    result = rig(*calibrate_args(sim, db, "modbus_tcp", 0, *extra), env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert result.returncode == 0, result.stdout + result.stderr
    assert "PASS" in result.stdout
    with closing(store.open_db(db)) as conn:
        (summary,) = store.find_certificates(conn, run_id=1)
        certificate = store.get_certificate(conn, summary["id"])["certificate"]
    calibration = sequences.load(procedure["calibration"])
    assert certificate["method"]["sequence_name"] == calibration.name == "yan2017-fast-30"
    assert certificate["method"]["sequence_sha256"] == calibration.sha256
    assert certificate["run"]["options"]["adaptive_sampling"] is True
    order = certificate["run"]["measured_order"]
    assert [index for index, _ in order] == list(range(30 + 9))  # the travel order, as the stand measured it
    counts = [r["count"] for r in certificate["readings"]]
    assert all(12 <= c <= 64 for c in counts) and float(np.median(counts)) < 40
    assert math.isfinite(certificate["uncertainty"]["inclination"]["expanded_deg"])


def test_a_database_that_recorded_version_1_keeps_it_and_new_runs_follow_version_2(tmp_path):
    """The upgrade from yan2017-fast version 1 (24 D-optimal poses) to 2 (yan2017-fast-30), on a database on disk."""
    from rig.store.procedures import get_procedure, sync_shipped

    shipped = (REPO / "procedures" / "yan2017-fast.toml").read_text()
    version_1 = shipped.replace("version = 2", "version = 1").replace('calibration = "yan2017-fast-30"',
                                                                      'calibration = "yan2017-fast"')
    recorded = procedures.parse(version_1, "version 1")
    with closing(store.open_db(tmp_path / "line.db")) as db:
        db.execute("INSERT INTO procedures (name, version, sha256, toml, source, created_by, created_at) "
                   "VALUES (?, 1, ?, ?, 'yan2017-fast.toml', 'shipped file', '2026-12-01T00:00:00.000Z')",
                   [recorded.name, recorded.sha256, recorded.text])
        db.conn.commit()
        assert sync_shipped(db) == []  # version 2 registers beside version 1; nothing was changed in place
        latest = get_procedure(db, "yan2017-fast")
        assert (latest.version, latest.calibration) == (2, "yan2017-fast-30")
        old = get_procedure(db, "yan2017-fast", 1)
        assert old.calibration == "yan2017-fast" and old.sha256 == recorded.sha256
    # a version-1 run resumes on the sequence it started with, by the sha256 it recorded
    fast = sequences.load("yan2017-fast")
    plan = RunPlan.make("yan2017-fast", RunOptions.from_dict(old.options()), fast.sha256)
    assert len([p for p in plan.poses if p.phase == "calibration"]) == 24


def test_order_before_a_verification_counts_the_move_to_its_first_pose(tmp_path):
    first = sequences.load("verify-fast").poses[0]
    end = (first.inclination_deg, first.toolface_deg, first.azimuth_deg)
    plain, before = tmp_path / "plain.toml", tmp_path / "before.toml"
    assert rig("sequences", "order", "yan2017-sphere-24", "-o", str(plain)).returncode == 0
    result = rig("sequences", "order", "yan2017-sphere-24", "--before", "verify-fast", "-o", str(before))
    assert result.returncode == 0, result.stderr
    assert "to the first pose of verify-fast" in before.read_text()
    with_end = lambda path: DEFAULT_PROFILE.path_s(  # noqa: E731
        [(p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in sequences.load(path).poses] + [end])
    angles = lambda path: sorted((p.inclination_deg, p.toolface_deg) for p in sequences.load(path).poses)  # noqa: E731
    assert angles(before) == angles("yan2017-sphere-24")
    assert with_end(before) <= with_end(plain) + 1e-6


# ----- the benchmark's accuracy (benchmarks/throughput.py) ------------------------------------------------
def test_the_benchmark_reads_a_probes_error_against_the_angles_the_stand_held():
    """The targets judge the probe's own error, so the reference must be the pose really held, past ±90° too."""
    throughput = load_benchmark("throughput")
    probe = SimulatedProbe.random(2001)
    rng = np.random.default_rng(7)
    commanded_inclination = np.array([-90.0, -60.0, 0.0, 45.0, 90.0])
    commanded_toolface = np.array([0.0, 120.0, 359.99, 200.0, 0.0])
    noiseless = 10**15  # samples: the mean's noise far below the angles compared
    readings, held_inclination, held_toolface = throughput.readings(
        probe, commanded_inclination, commanded_toolface, rng, np.zeros(3), noiseless, stand_sigma_deg=0.05)
    truly_corrected = probe.truth.correct(readings / throughput.G0_MS2)  # the probe's own truth: no fit error
    assert np.allclose(inclination_deg(truly_corrected), held_inclination, atol=1e-6)
    assert np.allclose(angle_difference_deg(toolface_deg(truly_corrected[1:4]), held_toolface[1:4]), 0.0, atol=1e-6)
    assert np.all(np.abs(held_inclination) <= 90.0)  # a pose pushed past the vertical is read the other side of it
    assert 0.0 < np.max(np.abs(held_inclination - commanded_inclination)) < 0.3  # the stand's error, not a copy


def test_the_benchmark_reports_both_readings_and_the_commanded_one_adds_the_sweeps_pose_error():
    throughput = load_benchmark("throughput")
    config = throughput.Config("default", "yan2017-36", "verify-production", False)
    result = throughput.accuracy(config, 1, Path("."), first_seed=2001)
    commanded = result[throughput.AS_COMMANDED]
    assert set(commanded) == {"inclination_deg", "toolface_deg", "worst_deg", "above"}
    # over 10 calibrations and 256 sweep poses each, the sweeps' own σ 0.02° shows in every mean
    assert result["inclination_deg"] < commanded["inclination_deg"]
    assert result["toolface_deg"] < commanded["toolface_deg"]
    assert 0.0 < result["worst_deg"] < 0.12
