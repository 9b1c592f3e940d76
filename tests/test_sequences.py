"""Sequence files: Table 1 exactly, the sphere and verification sets, and clear refusals."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rig.plans import sequences
from rig.calibration.models import YAN2017
from rig.calibration.frames import gravity_vector
from rig.calibration.solver import fit
from rig.plans.sequences import SequenceError, fibonacci_sphere_angles, parse


def test_yan2017_36_is_table1_in_its_order():
    seq = sequences.load("yan2017-36")
    poses = [(p.inclination_deg, p.toolface_deg) for p in seq.poses]
    expected = [(float(t), 0.0) for t in [*range(-90, 0, 10), *range(10, 91, 10)]]
    expected += [(0.0, float(f)) for f in range(0, 360, 20)]
    assert poses == expected
    assert [p.position for p in seq.poses] == list(range(1, 37))
    assert len(seq.sha256) == 64


@pytest.mark.parametrize("count", [12, 24, 48])
def test_sphere_sets_are_the_documented_lattice_and_determine_the_model(count):
    seq = sequences.load(f"yan2017-sphere-{count}")
    assert [(p.inclination_deg, p.toolface_deg) for p in seq.poses] == fibonacci_sphere_angles(count)
    true_g = gravity_vector(seq.inclinations_deg, seq.toolfaces_deg)
    solution = fit(YAN2017, true_g, true_g)  # full rank, or fit raises
    assert all(a["rank"] == 8 for a in solution.diagnostics["axes"].values())
    # spread: every direction has a pose within 60°
    directions = np.random.default_rng(0).normal(size=(500, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    assert np.degrees(np.arccos(np.max(directions @ true_g.T, axis=1))).max() < 60


def test_verification_sets():
    fig4a = sequences.load("verify-fig4a")
    assert len(fig4a.poses) == 76 and set(fig4a.toolfaces_deg) == {0, 90, 180, 270}
    fig4b = sequences.load("verify-fig4b")
    assert len(fig4b.poses) == 180 and set(fig4b.inclinations_deg) == {-60, -30, 0, 30, 60}
    production = sequences.load("verify-production")
    assert 12 <= len(production.poses) <= 18 and production.purpose == "verification"
    table1 = {(p.inclination_deg, p.toolface_deg) for p in sequences.load("yan2017-36").poses}
    assert not table1 & {(p.inclination_deg, p.toolface_deg) for p in production.poses}


@pytest.mark.parametrize("text, message", [
    (b'name = "x"\nposes = []\n', "no poses"),
    (b'poses = [[0, 0, 0]]\n', "needs a 'name'"),
    (b'name = "x"\nposes = [[0, 0, 0], [10, 0, 0], [0, 0, 0]]\n', "position 3 repeats position 1"),
    (b'name = "x"\nposes = [[95, 0, 0]]\n', "outside"),
    (b'name = "x"\nposes = [[0, 360, 0]]\n', "360 is written 0"),
    (b'name = "x"\nposes = [[0, "a", 0]]\n', "finite number"),
    (b'name = "x"\nposes = [[0, nan, 0]]\n', "finite number"),
    (b'name = "x"\npurpose = "fun"\nposes = [[0, 0]]\n', "purpose"),
    (b'name = = "x"', "not valid TOML"),
])
def test_bad_sequence_files_are_refused_clearly(text, message):
    with pytest.raises(SequenceError, match=message):
        parse(text, "bad.toml")


def test_unknown_sequence_names_the_known_ones():
    with pytest.raises(SequenceError, match="yan2017-36"):
        sequences.load("no-such-sequence")


def test_extra_folder_on_the_search_path(tmp_path, monkeypatch):
    (tmp_path / "mine.toml").write_text('name = "mine"\nposes = [[0, 0], [10, 20, 30]]\n')
    monkeypatch.setenv("RIG_SEQUENCES_PATH", str(tmp_path))
    seq = sequences.load("mine")
    assert seq.poses[1].azimuth_deg == 30.0 and seq.poses[0].azimuth_deg == 0.0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-90, 90), st.floats(0, 359.99), st.floats(0, 359.99)), min_size=1, max_size=20,
                unique=True))
def test_any_valid_pose_list_parses(poses):
    text = 'name = "h"\nposes = [' + ", ".join(f"[{a!r}, {b!r}, {c!r}]" for a, b, c in poses) + "]\n"
    seq = parse(text.encode())
    assert [(p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in seq.poses] == list(poses)
