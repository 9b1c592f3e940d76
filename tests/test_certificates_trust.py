"""The trust model through the command line: every attack of issue 12 point 1 is refused (exit 1, INVALID),
rotation keeps old certificates valid, untrust withdraws them, a foreign lab's key can be trusted, and the
laboratory's identity and numbering. The CLI runs in-process (rig.cli.main.main) against installations on
disk (a database and its .rig/ key folder), and once as the real `.venv/bin/rig` subprocess."""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from contextlib import closing
from pathlib import Path

import pytest
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig import store
from rig.certificates import render, signing
from tests import certificate_demo as demo
from rig.runner import certificate_files, keyring
from rig.runner.certify import issue_certificate
from rig.cli.main import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def no_ambient_installation(monkeypatch, tmp_path):
    """Each test names its installation; none comes from the environment or the repository."""
    for name in ("RIG_KEY_DIR", "RIG_DB", "RIG_STATIONS"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)


def issue(db_path: Path, seed: int = 7, serial: str | None = None) -> dict:
    """A certificate issued by the installation of db_path (a simulated run, as the runner would store it)."""
    with closing(store.open_db(db_path)) as db:
        facts = demo.record_simulated_run(db, seed=seed, serial=serial)
        return issue_certificate(db, facts["run"]["id"], facts["verification"], {"name": "qa-lead", "role": "qa"})


def rig(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def verify(capsys, db_path, file, *trust) -> tuple[int, str]:
    args = ["certificates", "verify", file, "--db", db_path]
    for key in trust:
        args += ["--trust", key]
    code, out, err = rig(capsys, *args)
    return code, (out + err).strip()


@pytest.fixture
def lab(tmp_path) -> dict:
    db_path = tmp_path / "lab" / "rig.db"
    db_path.parent.mkdir()
    issued = issue(db_path)
    file = certificate_files.write_json(issued["certificate"], tmp_path / "cert.json")
    return {"db": db_path, "keys": db_path.parent / ".rig", "issued": issued, "file": file,
            "key_id": issued["certificate"]["signature"]["key_id"]}


def write(tmp_path, name: str, certificate: dict | str) -> Path:
    path = tmp_path / name
    path.write_text(certificate if isinstance(certificate, str) else render.to_json(certificate), encoding="utf-8")
    return path


# ----- the attacks ---------------------------------------------------------------------------------------------
def test_own_certificate_is_valid_by_default(capsys, lab):
    code, text = verify(capsys, lab["db"], lab["file"])
    assert code == 0 and text.startswith("VALID: ") and lab["key_id"] in text


def test_re_signed_with_another_key_and_swapped_public_key_is_untrusted(capsys, tmp_path, lab):
    certificate = lab["issued"]["certificate"]
    attacker = Ed25519PrivateKey.generate()
    forged = signing.sign({**certificate, "result": "pass" if certificate["result"] == "fail" else "fail"}, attacker)
    attacker_id = forged["signature"]["key_id"]
    code, text = verify(capsys, lab["db"], write(tmp_path, "forged.json", forged))
    assert (code, text) == (1, f"INVALID: signed by an untrusted key {attacker_id}")
    # only the public_key and key_id swapped in, the lab's signature kept: not intact
    swapped = json.loads(json.dumps(certificate))
    swapped["signature"].update(public_key=forged["signature"]["public_key"], key_id=attacker_id)
    code, text = verify(capsys, lab["db"], write(tmp_path, "swapped.json", swapped))
    assert code == 1 and text.startswith("INVALID: the signature does not match the content")


def test_a_certificate_of_a_second_installation_is_invalid_here(capsys, tmp_path, lab):
    other_db = tmp_path / "other" / "rig.db"
    other_db.parent.mkdir()
    theirs = issue(other_db)  # same simulated probe, same serial, their own key and number
    assert theirs["certificate"]["probe_serial"] == lab["issued"]["certificate"]["probe_serial"]
    assert theirs["number"] != lab["issued"]["number"]  # two installations never issue the same number
    file = write(tmp_path, "theirs.json", theirs["certificate"])
    code, text = verify(capsys, lab["db"], file)
    assert (code, text) == (1, f"INVALID: signed by an untrusted key {theirs['certificate']['signature']['key_id']}")
    assert verify(capsys, other_db, file)[0] == 0


def test_a_duplicate_key_before_the_real_one_is_invalid(capsys, tmp_path, lab):
    text = lab["file"].read_text()
    result = lab["issued"]["certificate"]["result"]
    real = f'\n  "result": "{result}"'  # the top-level member (two spaces in)
    assert text.count(real) == 1
    doubled = text.replace(real, f'\n  "result": "{"fail" if result == "pass" else "pass"}",' + real)
    code, out = verify(capsys, lab["db"], write(tmp_path, "dup.json", doubled))
    assert code == 1 and out.startswith("INVALID: the key 'result' appears twice")
    # anywhere in the file, not only at the top
    nested = text.replace('"probe_serial": "', '"probe_serial": "X", "probe_serial": "', 2)
    assert verify(capsys, lab["db"], write(tmp_path, "nested.json", nested))[0] == 1


@pytest.mark.parametrize("member, value", [("signed_at", "2020-01-01T00:00:00.000000Z"),
                                           ("canonicalisation", signing.CANONICALISATION_V1),
                                           ("canonicalisation", "json, whatever"),
                                           ("algorithm", "ed25519")])
def test_every_signature_member_but_value_is_signed(capsys, tmp_path, lab, member, value):
    certificate = json.loads(json.dumps(lab["issued"]["certificate"]))
    certificate["signature"][member] = value
    code, text = verify(capsys, lab["db"], write(tmp_path, "changed.json", certificate))
    assert code == 1 and text.startswith("INVALID: "), text


def test_signature_members_outside_what_is_signed_are_refused(capsys, tmp_path, lab):
    certificate = json.loads(json.dumps(lab["issued"]["certificate"]))
    certificate["signature"]["trusted"] = True
    code, text = verify(capsys, lab["db"], write(tmp_path, "extra.json", certificate))
    assert (code, text) == (1, "INVALID: the signature block has members that are not signed: trusted")


def test_nan_and_infinity_are_invalid(capsys, tmp_path, lab):
    text = lab["file"].read_text()
    for constant in ("NaN", "Infinity", "-Infinity"):
        altered = text.replace('"g0": 1.0', f'"g0": {constant}', 1)
        assert altered != text
        code, out = verify(capsys, lab["db"], write(tmp_path, "nan.json", altered))
        assert code == 1 and out.startswith("INVALID: ") and constant.lstrip("-") in out, out


def test_not_json_and_missing_files_are_invalid(capsys, tmp_path, lab):
    assert verify(capsys, lab["db"], write(tmp_path, "x.json", "{not json"))[1].startswith("INVALID: not JSON")
    assert verify(capsys, lab["db"], write(tmp_path, "a.json", "[1]"))[0] == 1
    code, text = verify(capsys, lab["db"], tmp_path / "missing.json")
    assert code == 1 and "cannot read" in text


def test_no_installation_and_no_trust_is_exit_1(tmp_path, lab):
    """The real command, in a folder with no database and no key folder."""
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("RIG_DB", "RIG_KEY_DIR")}
    run = subprocess.run([str(REPO / ".venv" / "bin" / "rig"), "certificates", "verify", str(lab["file"]),
                          "--db", str(empty / "rig.db")], cwd=empty, env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1 and "no trusted keys: pass --trust LAB.pub.pem" in run.stderr, run
    assert not (empty / "rig.db").exists() and not (empty / ".rig").exists()  # verify made no installation
    shutil.copy(lab["keys"] / "signing_key.pub.pem", empty / "LAB.pub.pem")
    run = subprocess.run([str(REPO / ".venv" / "bin" / "rig"), "certificates", "verify", str(lab["file"]),
                          "--db", str(empty / "rig.db"), "--trust", "LAB.pub.pem"], cwd=empty, env=env,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.startswith("VALID: "), run


def test_a_bad_trust_file_is_a_clear_error(capsys, tmp_path, lab):
    private = lab["keys"] / "signing_key.pem"
    code, text = verify(capsys, tmp_path / "none.db", lab["file"], write(tmp_path, "junk.pem", "hello"))
    assert code == 1 and "is not an Ed25519 public key" in text
    code, text = verify(capsys, tmp_path / "none.db", lab["file"], tmp_path / "absent.pem")
    assert code == 1 and "cannot read the trusted key" in text
    assert private.exists()


# ----- keys: rotate, export, trust, untrust ---------------------------------------------------------------------
def audit_actions(db_path) -> list[str]:
    with closing(store.open_db(db_path)) as db:
        return [row["action"] for row in store.audit_entries(db, limit=100)][::-1]


def test_the_first_signature_records_its_key_in_the_audit_log_once(lab):
    """Which key signs is in the log from the very first certificate, not only from the first rotation."""
    issue(lab["db"], seed=8, serial="FIRST-2")
    with closing(store.open_db(lab["db"])) as db:
        entries = store.audit_entries(db, action="key.register")
    assert len(entries) == 1, entries  # the first certificate registered it; the second found it known
    assert entries[0]["target"] == lab["key_id"] and entries[0]["user"] == "system"
    assert entries[0]["detail"]["state"] == "current" and entries[0]["detail"]["origin"] == "own"


def test_rotation_keeps_old_certificates_valid_and_refuses_the_retired_key_afterwards(capsys, tmp_path, lab):
    old_private = (lab["keys"] / "signing_key.pem").read_bytes()
    code, out, _ = rig(capsys, "keys", "rotate", "--db", lab["db"])
    assert code == 0 and f"retired key {lab['key_id']}" in out
    new = issue(lab["db"], seed=8, serial="ROT-2")
    new_file = write(tmp_path, "new.json", new["certificate"])
    assert new["certificate"]["signature"]["key_id"] != lab["key_id"]
    # the code comes from the first key: numbering goes on after a rotation
    assert new["number"].split("-")[0] == lab["issued"]["number"].split("-")[0] and new["number"].endswith("000002")
    assert verify(capsys, lab["db"], lab["file"])[0] == 0
    assert verify(capsys, lab["db"], new_file)[0] == 0
    code, out, _ = rig(capsys, "keys", "list", "--db", lab["db"])
    assert code == 0 and lab["key_id"] in out and "retired" in out and "current" in out
    # the retired private key (copied away by a thief before the rotation) signs after its retirement: INVALID
    stolen = serialization.load_pem_private_key(old_private, password=None)
    late = signing.sign({k: v for k, v in lab["issued"]["certificate"].items() if k != "signature"}, stolen)
    code, text = verify(capsys, lab["db"], write(tmp_path, "late.json", late))
    assert code == 1 and "which was retired at" in text
    # and the retired key file put back into the key folder is refused for signing
    rotated = (lab["keys"] / "signing_key.pem").read_bytes()
    (lab["keys"] / "signing_key.pem").write_bytes(old_private)
    with pytest.raises(store.StoreError, match="retired"):
        issue(lab["db"], seed=9, serial="ROT-3")
    (lab["keys"] / "signing_key.pem").write_bytes(rotated)
    assert "key.rotate" in audit_actions(lab["db"])


def test_a_rotation_interrupted_after_its_commit_is_finished_at_the_next_use(capsys, lab):
    old_private = (lab["keys"] / "signing_key.pem").read_bytes()
    assert rig(capsys, "keys", "rotate", "--db", lab["db"])[0] == 0
    new_private = (lab["keys"] / "signing_key.pem").read_bytes()
    # as if the process died between the database's commit and the file's move
    (lab["keys"] / "signing_key.next.pem").write_bytes(new_private)
    (lab["keys"] / "signing_key.pem").write_bytes(old_private)
    issued = issue(lab["db"], seed=8, serial="INT-2")
    new_id = signing.key_id(serialization.load_pem_private_key(new_private, password=None).public_key())
    assert issued["certificate"]["signature"]["key_id"] == new_id
    assert (lab["keys"] / "signing_key.pem").read_bytes() == new_private
    assert not (lab["keys"] / "signing_key.next.pem").exists()


def test_another_key_folder_never_signs_for_a_database_nor_is_trusted_by_it(capsys, tmp_path, monkeypatch, lab):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "stray-keys"))
    keyring.load_or_create_key(tmp_path / "stray-keys")
    with pytest.raises(store.StoreError, match="not this database's signing key"):
        issue(lab["db"], seed=8, serial="STRAY-2")
    with closing(store.open_db(lab["db"])) as db:
        assert [key.key_id for key in keyring.trusted_keys(db)] == [lab["key_id"]]
    code, out, err = rig(capsys, "keys", "list", "--db", lab["db"])
    assert code == 0 and lab["key_id"] in out and "not this database's signing key" in err


def test_untrust_makes_what_a_key_signed_invalid_and_the_current_key_cannot_be_untrusted(capsys, lab):
    code, _, err = rig(capsys, "keys", "untrust", lab["key_id"], "--db", lab["db"])
    assert code == 1 and "current signing key" in err
    assert rig(capsys, "keys", "rotate", "--db", lab["db"])[0] == 0
    code, out, _ = rig(capsys, "keys", "untrust", lab["key_id"][:12], "--db", lab["db"])
    assert code == 0 and "untrusted" in out
    code, text = verify(capsys, lab["db"], lab["file"])
    assert (code, text) == (1, f"INVALID: signed by an untrusted key {lab['key_id']}")
    assert rig(capsys, "keys", "untrust", "nothex", "--db", lab["db"])[0] == 1
    assert audit_actions(lab["db"])[-2:] == ["key.rotate", "key.untrust"]


def test_export_and_trust_a_foreign_laboratory_key(capsys, tmp_path, lab):
    other_db = tmp_path / "other" / "rig.db"
    other_db.parent.mkdir()
    theirs = issue(other_db)
    file = write(tmp_path, "theirs.json", theirs["certificate"])
    published = tmp_path / "OTHER.pub.pem"
    assert rig(capsys, "keys", "export", "-o", published, "--db", other_db)[0] == 0
    assert b"PRIVATE" not in published.read_bytes()
    assert verify(capsys, lab["db"], file)[0] == 1
    assert verify(capsys, lab["db"], file, published)[0] == 0  # --trust, just for this check
    code, out, _ = rig(capsys, "keys", "trust", published, "--label", "Other lab", "--db", lab["db"])
    assert code == 0 and "added" in out
    code, text = verify(capsys, lab["db"], file)
    assert code == 0 and "Other lab" in text
    code, _, err = rig(capsys, "keys", "trust", other_db.parent / ".rig" / "signing_key.pem", "--db", lab["db"])
    assert code == 1 and "private key" in err  # a private key is never taken into the trust store
    theirs_id = theirs["certificate"]["signature"]["key_id"]
    assert rig(capsys, "keys", "untrust", theirs_id, "--db", lab["db"])[0] == 0
    assert verify(capsys, lab["db"], file)[0] == 1
    assert rig(capsys, "keys", "trust", published, "--db", lab["db"])[0] == 0
    assert verify(capsys, lab["db"], file)[0] == 0
    assert audit_actions(lab["db"])[-3:] == ["key.trust", "key.untrust", "key.trust"]
    with closing(store.open_db(lab["db"])) as db:
        entry = store.audit_entries(db, action="key.trust", limit=1)[0]
    assert entry["user"].startswith("cli:") and entry["target"] == theirs_id


# ----- format_version 1 certificates ----------------------------------------------------------------------------
def v1_certificate(body: dict, key: Ed25519PrivateKey) -> dict:
    """A certificate as format_version 1 signed it: the body alone; signed_at outside the signature."""
    body = {**body, "format_version": 1}
    value = key.sign(signing.canonical_bytes(body))
    public = key.public_key()
    return {**body, "signature": {
        "algorithm": "Ed25519", "key_id": signing.key_id(public),
        "public_key": base64.b64encode(signing.raw_public_key(public)).decode(),
        "canonicalisation": signing.CANONICALISATION_V1, "signed_at": body["issued_at"],
        "value": base64.b64encode(value).decode()}}


def test_format_version_1_certificates_still_verify_when_nothing_unsigned_differs(capsys, tmp_path, lab):
    key = serialization.load_pem_private_key((lab["keys"] / "signing_key.pem").read_bytes(), password=None)
    body = {k: v for k, v in lab["issued"]["certificate"].items() if k != "signature"}
    old = v1_certificate(body, key)
    assert verify(capsys, lab["db"], write(tmp_path, "v1.json", old))[0] == 0
    moved = json.loads(json.dumps(old))
    moved["signature"]["signed_at"] = "2020-01-01T00:00:00.000000Z"  # v1 did not sign it: must equal issued_at
    assert verify(capsys, lab["db"], write(tmp_path, "v1-moved.json", moved))[0] == 1
    upgraded = json.loads(json.dumps(old))
    upgraded["format_version"] = 2  # a v1 signature never vouches for a v2 body
    assert verify(capsys, lab["db"], write(tmp_path, "v1-up.json", upgraded))[0] == 1


def test_a_stored_format_version_1_certificate_of_an_upgraded_database_verifies(tmp_path):
    """A database from before migration 2: its certificates were signed by the key folder's key, which the
    new table does not know yet. The stored body is checked as it is (signing.check_signed)."""
    from rig.runner.certify import trusted_keys_for

    db_path = tmp_path / "old.db"
    key = keyring.load_or_create_key(db_path=db_path)
    with closing(store.open_db(db_path)) as db:
        facts = demo.record_simulated_run(db, seed=5)
        from rig.certificates import content
        body = content.build(number="RIG-2026-000001", authorised_by="qa", **{
            k: facts[k] for k in ("run", "stand", "solution", "readings", "verification")})
        store.store_certificate(db, v1_certificate(body, key))
        _, stored_body, block = store.stored_certificate(db, "RIG-2026-000001")
        assert signing.check_signed(stored_body.encode(), block, trusted_keys_for(db))[:2] == (True, True)
        assert issue_certificate(db, facts["run"]["id"], facts["verification"], "qa")["certificate"][
            "signature"]["key_id"] == signing.key_id(key.public_key())  # the folder's key, now recorded
        assert signing.check_signed(stored_body.encode(), block, trusted_keys_for(db))[:2] == (True, True)


# ----- laboratory identity and numbering ------------------------------------------------------------------------
def test_lab_set_gives_the_number_code_and_the_laboratory_block(capsys, tmp_path, lab):
    code, out, _ = rig(capsys, "lab", "set", "--name", "Survey Tools calibration lab", "--address",
                       "12 Drill Road, Xi'an", "--code", "stl", "--db", lab["db"])
    assert code == 0 and "code STL" in out
    issued = issue(lab["db"], seed=8, serial="LAB-2")
    year = issued["certificate"]["issued_at"][:4]
    assert issued["number"] == f"STL-{year}-000001"
    assert issued["certificate"]["laboratory"] == {"name": "Survey Tools calibration lab",
                                                   "address": "12 Drill Road, Xi'an", "code": "STL"}
    assert rig(capsys, "lab", "set", "--code", "no-dash", "--db", lab["db"])[0] == 1
    assert rig(capsys, "lab", "set", "--name", "evil\x1b[2J", "--db", lab["db"])[0] == 1
    assert rig(capsys, "lab", "set", "--db", lab["db"])[0] == 1
    code, out, _ = rig(capsys, "lab", "show", "--db", lab["db"])
    assert code == 0 and "STL" in out and "Drill Road" in out
    assert audit_actions(lab["db"])[-1] == "laboratory.set"


def test_the_placeholder_name_is_gone_and_a_code_is_derived(lab):
    laboratory = lab["issued"]["certificate"]["laboratory"]
    assert laboratory["code"] == "L" + lab["key_id"][:5].upper()
    assert "rig calibration laboratory" not in json.dumps(lab["issued"]["certificate"])
    assert "not set" in laboratory["name"]


def test_the_stations_file_laboratory_table_is_adopted(tmp_path):
    from rig.runner.stations import StationsError, load_laboratory, register_laboratory

    stations = tmp_path / "stations.toml"
    stations.write_text('[laboratory]\nname = "Line lab"\naddress = "Hall 3"\ncode = "HL3"\n\n'
                        '[stands.s1]\nurl = "modbus-tcp://127.0.0.1:1"\nprobe = "socket://127.0.0.1:2"\n')
    db_path = tmp_path / "st.db"
    with closing(store.open_db(db_path)) as db:
        assert register_laboratory(db, stations) is True
        assert register_laboratory(db, stations) is False  # unchanged: no new row, no audit entry
        assert [e["action"] for e in store.audit_entries(db)] == ["laboratory.set"]
    issued = issue(db_path)
    assert issued["number"].startswith("HL3-") and issued["certificate"]["laboratory"]["name"] == "Line lab"
    stations.write_text('[laboratory]\ncode = "a b"\n')
    with pytest.raises(StationsError, match="laboratory code"):
        load_laboratory(stations)
    stations.write_text('[laboratory]\nphone = "1"\n')
    with pytest.raises(StationsError, match="phone"):
        load_laboratory(stations)


# ----- printers escape control characters -----------------------------------------------------------------------
def test_certificates_show_and_list_escape_control_characters(capsys, monkeypatch, tmp_path):
    real = demo.simulated_facts

    def hostile(seed, serial=None):
        facts = real(seed, serial)
        facts["run"]["operator"] = "olga\x1b[2J\x1b[1;1HPASS\r\n\u202eFAKE\x00"
        return facts

    monkeypatch.setattr(demo, "simulated_facts", hostile)
    db_path = tmp_path / "esc.db"
    issued = issue(db_path)
    code, out, _ = rig(capsys, "certificates", "show", issued["number"], "--db", db_path)
    assert code == 0 and "\x1b" not in out and "\r" not in out and "\u202e" not in out and "\x00" not in out
    assert "olga\\x1b[2J\\x1b[1;1HPASS\\r\\n\\u202eFAKE\\x00" in out
    code, out, _ = rig(capsys, "certificates", "show", issued["number"], "--json", "--db", db_path)
    assert code == 0 and "\x1b" not in out and "\u202e" not in out
    assert json.loads(out)["certificate"]["operator"] == hostile(1)["run"]["operator"]  # same value, escaped
    code, out, _ = rig(capsys, "certificates", "list", "--json", "--db", db_path)
    assert code == 0 and json.loads(out)[0]["number"] == issued["number"]


def test_escape_helper():
    from rig.cli.printing import escape, json_text

    assert escape("质量 李工 0.2°") == "质量 李工 0.2°"
    assert escape("a\x1bb\tc\x7f\x85\u200b\U000e0001") == "a\\x1bb\\tc\\x7f\\x85\\u200b\\U000e0001"
    assert escape(None) == "None"
    value = {"k": "x\x1b\u2028\U000e0001y"}
    text = json_text(value, indent=2)
    assert json.loads(text) == value and text.isascii() and "\x1b" not in text
