"""Certificates: content, Ed25519 signing and verification, reissue and revocation, firmware file."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys

import pytest
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig import store
from rig.certificates import content, firmware, render, signing
from tests.certificate_demo import record_simulated_run, simulated_facts
from rig.runner import certificate_files, keyring
from rig.runner.certify import PENDING_NUMBER, issue_certificate, reissue_certificate, trusted_keys_for


@pytest.fixture
def db(tmp_path, monkeypatch):
    monkeypatch.delenv("RIG_KEY_DIR", raising=False)
    database = store.open_db(tmp_path / "rig.db")
    yield database
    database.close()


@pytest.fixture
def issued(db):
    facts = record_simulated_run(db, seed=7)
    return issue_certificate(db, facts["run"]["id"], facts["verification"], {"name": "qa-lead", "role": "qa"})


def test_body_has_the_documented_top_level_and_reading_fields(issued):
    certificate = issued["certificate"]
    for field in ("number", "probe_serial", "coefficients", "readings", "verification", "result", "signature",
                  "format", "format_version", "item", "stand", "method", "issued_at", "calibration_date",
                  "operator", "conditions", "uncertainty", "decision_rule", "authorised_by", "supersedes",
                  "residuals", "units", "run", "laboratory"):
        assert field in certificate, field
    assert certificate["format"] == "rig-certificate" and certificate["format_version"] == 2
    # no laboratory code set: one derived from the installation's first key id, "L" + 5 hex digits
    code = "L" + certificate["signature"]["key_id"][:5].upper()
    assert certificate["laboratory"]["code"] == code
    assert issued["number"].startswith(code + "-") and issued["number"].endswith("-000001")
    assert certificate["result"] in ("pass", "fail")
    assert certificate["coefficients"]["format"] == "rig-coefficients"
    assert len(certificate["coefficients"]["coefficients"]) == 24
    assert len(certificate["readings"]) == 36
    for reading in certificate["readings"]:
        for key in ("position", "inclination_deg", "toolface_deg", "ax", "ay", "az", "ax_std", "count",
                    "raw_samples"):
            assert key in reading
    assert certificate["method"]["sequence_sha256"] and certificate["method"]["software_version"]
    assert certificate["stand"]["reference_due_date"]
    u = certificate["uncertainty"]["inclination"]
    assert u["coverage_factor"] == 2 and u["expanded_deg"] > 2 * 0.05 / 3**0.5


def test_uncertainty_combines_verification_rms_and_stand():
    u = content.expanded_uncertainty_deg(0.03, 0.05)
    assert u["expanded_deg"] == pytest.approx(2 * (0.03**2 + 0.05**2 / 3) ** 0.5)
    assert content.expanded_uncertainty_deg(None)["expanded_deg"] is None


def test_sign_verify_round_trip_and_key_kept_outside_the_database(db, issued, tmp_path):
    stored = store.certificate_document(db, issued["id"])
    assert stored == issued["certificate"]
    ok, reason = signing.verify(stored, trusted_keys_for(db))
    assert ok, reason
    key_file = tmp_path / ".rig" / "signing_key.pem"
    assert key_file.exists() and stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert (tmp_path / ".rig" / "signing_key.pub.pem").exists()
    dump = "\n".join(db.iterdump())
    assert "PRIVATE KEY" not in dump
    assert stored["signature"]["key_id"] == signing.key_id(keyring.load_or_create_key(tmp_path / ".rig").public_key())
    file = certificate_files.write_json(stored, tmp_path / "cert.json")
    assert signing.verify_file(file, [tmp_path / ".rig" / "signing_key.pub.pem"]) == (True, signing.verify(
        stored, [tmp_path / ".rig" / "signing_key.pub.pem"])[1])


def test_key_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    key = keyring.load_or_create_key(db_path=tmp_path / "x.db")
    assert (tmp_path / "keys" / "signing_key.pem").exists()
    assert signing.key_id(keyring.load_or_create_key().public_key()) == signing.key_id(key.public_key())


@pytest.mark.parametrize("needle", ['"probe_serial": "SIM', '"number": "L', '"k11": {', '"result": "'])
def test_one_character_altered_fails(tmp_path, issued, needle):
    text = render.to_json(issued["certificate"])
    start = text.index(needle) + len(needle)
    if needle == '"k11": {':
        start = text.index('"value": ', start) + len('"value": ') + 3  # a digit of the coefficient
    original = text[start]
    replacement = "X" if not original.isdigit() else str((int(original) + 1) % 10)
    altered = text[:start] + replacement + text[start + 1:]
    assert len(altered) == len(text) and altered != text
    ok, reason = signing.verify(json.loads(altered))
    assert not ok and "altered" in reason


def test_wrong_key_fails(issued):
    certificate = issued["certificate"]
    other = Ed25519PrivateKey.generate()
    ok, reason = signing.verify(certificate, [other.public_key()])
    assert not ok and reason == f"signed by an untrusted key {certificate['signature']['key_id']}"
    forged = signing.sign({**certificate, "result": "pass" if certificate["result"] == "fail" else "fail"}, other)
    assert signing.verify(forged)[0]  # intact, but by whom?
    assert not signing.verify(forged, [signing.public_key_pem(Ed25519PrivateKey.generate())])[0]
    swapped = json.loads(json.dumps(certificate))
    swapped["signature"]["public_key"] = forged["signature"]["public_key"]
    assert not signing.verify(swapped)[0]
    del swapped["signature"]
    assert signing.verify(swapped) == (False, "the certificate has no signature block")


def test_check_tells_intact_and_trusted_apart_in_one_pass(db, issued):
    certificate = issued["certificate"]
    assert signing.check(certificate, trusted_keys_for(db))[:2] == (True, True)
    assert signing.check(certificate, [Ed25519PrivateKey.generate().public_key()])[:2] == (True, False)
    assert signing.check(certificate)[:2] == (True, None)
    altered = {**certificate, "probe_serial": certificate["probe_serial"] + "X"}
    intact, trusted, reason = signing.check(altered, trusted_keys_for(db))
    assert (intact, trusted) == (False, False) and "altered after signing" in reason


def test_canonical_form_survives_non_ascii_and_reserialisation():
    facts = simulated_facts(2)
    body = content.build(number="RIG-2026-000009", authorised_by="质量 李工", laboratory={"name": "煤田地质 校准实验室"},
                         **facts)
    key = Ed25519PrivateKey.generate()
    signed = signing.sign(body, key)
    again = json.loads(json.dumps(signed, indent=4, ensure_ascii=True))
    assert signing.verify(again, [key])[0]
    assert "煤田".encode() in signing.canonical_bytes(signed)


def test_reissue_names_predecessor_and_leaves_it_intact(db, issued):
    before = db.execute("SELECT body, signature FROM certificates WHERE id = ?", [issued["id"]]).fetchone()
    new = reissue_certificate(db, issued["number"], "probe model was missing on the label", "qa-lead",
                              updates={"item": {**issued["certificate"]["item"], "model": "MWD-7"}})
    assert new["number"] != issued["number"]
    assert new["certificate"]["supersedes"] == {"id": issued["id"], "number": issued["number"],
                                                "reason": "probe model was missing on the label"}
    assert signing.verify(new["certificate"], trusted_keys_for(db))[0]
    after = db.execute("SELECT body, signature FROM certificates WHERE id = ?", [issued["id"]]).fetchone()
    assert after == before
    assert signing.verify(store.certificate_document(db, issued["id"]), trusted_keys_for(db))[0]
    old = store.get_certificate(db, issued["id"])
    assert (old["status"], old["superseded_by"]) == ("superseded", new["id"])
    assert store.get_certificate(db, new["id"])["status"] == "valid"
    with pytest.raises(store.CertificateConflict, match="already superseded"):
        reissue_certificate(db, issued["id"], "again", "qa-lead")
    with pytest.raises(ValueError, match="reason"):
        reissue_certificate(db, new["id"], " ", "qa-lead")


def test_revoke_is_a_row(db, issued):
    body_before = db.execute("SELECT body FROM certificates WHERE id = ?", [issued["id"]]).fetchone()
    store.revoke_certificate(db, issued["number"], by="qa-lead", reason="stand found out of tolerance")
    rows = list(db.query("SELECT * FROM revocations"))
    assert len(rows) == 1 and rows[0]["certificate_id"] == issued["id"]
    assert db.execute("SELECT body FROM certificates WHERE id = ?", [issued["id"]]).fetchone() == body_before
    status = store.get_certificate(db, issued["id"])
    assert (status["status"], status["revoke_reason"]) == ("revoked", "stand found out of tolerance")
    with pytest.raises(store.CertificateConflict, match="already revoked"):
        store.revoke_certificate(db, issued["id"], by="qa-lead", reason="twice")
    with pytest.raises(ValueError, match="reason"):
        store.revoke_certificate(db, issued["id"], by="qa-lead", reason="")
    import sqlite3
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("DELETE FROM certificates")
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("UPDATE revocations SET reason = 'x'")


def test_find_certificates(db, issued):
    other = record_simulated_run(db, seed=8)
    second = issue_certificate(db, other["run"]["id"], None, "qa-lead", result="fail")
    serial = issued["certificate"]["probe_serial"]
    assert [c["id"] for c in store.find_certificates(db, serial=serial)] == [issued["id"]]
    assert second["id"] in [c["id"] for c in store.find_certificates(db, result="fail")]
    assert issued["id"] not in [c["id"] for c in store.find_certificates(db, result="fail")] or \
        issued["certificate"]["result"] == "fail"
    today = issued["certificate"]["issued_at"][:10]
    assert len(store.find_certificates(db, date_from=today, date_to=today, stand_id="SIM-1")) == 2
    assert store.find_certificates(db, date_to="2000-01-01") == []
    assert second["number"].endswith("-000002")
    assert store.certificate_history(db, serial)[0]["number"] == issued["number"]


def test_firmware_file_round_trips(issued):
    certificate = issued["certificate"]
    text = firmware.certificate_coefficient_file(certificate)
    parsed = firmware.parse_coefficient_file(text)
    expected = {name: entry["value"] for name, entry in certificate["coefficients"]["coefficients"].items()}
    assert parsed["coefficients"] == expected  # exact, not approximately
    assert (parsed["serial"], parsed["certificate"], parsed["model"]) == (
        certificate["probe_serial"], certificate["number"], "yan2017")
    assert text.splitlines()[6].startswith("K11 ") and len(text.splitlines()) == 6 + 24 + 1
    corrupted = text.replace("K22 ", "K22 9", 1)
    with pytest.raises(firmware.FirmwareFileError, match="CRC32"):
        firmware.parse_coefficient_file(corrupted)
    with pytest.raises(firmware.FirmwareFileError, match="truncated"):
        firmware.parse_coefficient_file(text.rsplit("CRC32", 1)[0])


def test_firmware_file_of_a_linear_model_fills_zeros():
    solution = {"model": "linear6", "model_version": 1, "g0": 1.0, "unit": "g",
                "coefficients": {n: {"value": v} for n, v in
                                 {"k11": 1.01, "b1": 0.01, "k22": 0.99, "b2": -0.02, "k33": 1.0, "b3": 0.0}.items()}}
    parsed = firmware.parse_coefficient_file(firmware.coefficient_file(solution, "P-1"))
    assert parsed["coefficients"]["k12"] == 0.0 and parsed["coefficients"]["k11"] == 1.01
    assert parsed["certificate"] is None
    with pytest.raises(firmware.FirmwareFileError, match="serial"):
        firmware.coefficient_file(solution, "bad serial\nK11 5")


def test_standalone_verification_without_rig_or_database(tmp_path, issued):
    """The copied signing.py checks a file with the lab's published key, and refuses to judge without one."""
    cert_file = certificate_files.write_json(issued["certificate"], tmp_path / "cert.json")
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(signing.__file__, alone / "check_signature.py")
    shutil.copy(tmp_path / ".rig" / "signing_key.pub.pem", alone / "LAB.pub.pem")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RIG_DB")}

    def check(*args):
        return subprocess.run([sys.executable, "-I", "check_signature.py", *map(str, args)], cwd=alone, env=env,
                              capture_output=True, text=True, timeout=60)

    run = check(cert_file, "--trust", "LAB.pub.pem")
    assert run.returncode == 0 and run.stdout.startswith("VALID"), run.stderr
    run = check(cert_file)  # no trusted key: nothing can be valid
    assert run.returncode == 1 and "no trusted keys: pass --trust LAB.pub.pem" in run.stderr and not run.stdout
    other = alone / "OTHER.pub.pem"
    other.write_text(signing.public_key_pem(Ed25519PrivateKey.generate()))
    run = check(cert_file, "--trust", other)
    assert run.returncode == 1 and run.stdout.strip() == (
        f"INVALID: signed by an untrusted key {issued['certificate']['signature']['key_id']}")
    tampered = tmp_path / "tampered.json"
    tampered.write_text(cert_file.read_text().replace(issued["number"], issued["number"][:-1] + "9"))
    run = check(tampered, "--trust", "LAB.pub.pem")
    assert run.returncode == 1 and run.stdout.startswith("INVALID")
    assert signing.main([str(tmp_path / "missing.json"), "--trust", str(alone / "LAB.pub.pem")]) == 1


def test_concurrent_issues_get_distinct_numbers(tmp_path, monkeypatch):
    import threading

    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    path = tmp_path / "numbers.db"
    setup = store.open_db(path)
    runs = []
    for seed in range(4):
        facts = record_simulated_run(setup, seed=20 + seed, serial=f"N{seed}")
        runs.append((facts["run"]["id"], facts["verification"]))
    setup.close()
    barrier = threading.Barrier(len(runs))
    numbers, errors = [], []

    def issuer(run_id, verification):
        conn = store.open_db(path)
        try:
            barrier.wait()
            numbers.append(issue_certificate(conn, run_id, verification, "qa-lead")["number"])
        except Exception as error:
            errors.append(repr(error))
        finally:
            conn.close()

    threads = [threading.Thread(target=issuer, args=run) for run in runs]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert errors == []
    assert sorted(n[-6:] for n in numbers) == ["000001", "000002", "000003", "000004"]
    check = store.open_db(path)
    try:  # each body was built before its number was taken: the stored, signed body has the real one
        for row in check.execute("SELECT number, body FROM certificates"):
            assert json.loads(row[1])["number"] == row[0] and PENDING_NUMBER not in row[1]
        for number in numbers:
            assert signing.verify(store.get_certificate(check, number)["certificate"])[0]
    finally:
        check.close()
