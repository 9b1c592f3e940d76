"""POST /api/certificates/verify against a live `rig serve`: a customer's file is judged as the CLI judges it.

Every attack of issue 12 point 1 is sent as the request body: a forged key, a second installation's
certificate, a duplicate key, a changed signed_at or canonicalisation, NaN; then a foreign lab's key is
trusted with `rig keys trust` and its certificate becomes valid.
"""

from __future__ import annotations

import json
from contextlib import closing

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig import store
from rig.certificates import render, signing
from tests import certificate_demo as demo
from rig.runner import keyring
from rig.runner.certify import issue_certificate
from tests.api_fixtures import finished_run, server  # noqa: F401

JSON = {"Content-Type": "application/json"}


def exported(server, finished_run) -> tuple[dict, str]:
    summary = finished_run["certificates"][0]
    response = server.get(f"/api/certificates/{summary['id']}/export", "qa")
    assert response.status_code == 200
    return response.json(), response.text


def check(server, content, role="operator"):
    body = content if isinstance(content, (bytes, str)) else render.to_json(content)
    return server.post("/api/certificates/verify", role, content=body, headers=JSON)


def test_its_own_certificate_is_valid_for_every_role(server, finished_run):
    certificate, text = exported(server, finished_run)
    for role in ("operator", "qa", "admin"):
        answer = check(server, text, role)
        assert answer.status_code == 200, answer.text
        assert answer.json() == {"valid": True, "intact": True, "trusted": True,
                                 "key_id": certificate["signature"]["key_id"], "reason": answer.json()["reason"]}
    assert server.post("/api/certificates/verify", None, content=text, headers=JSON).status_code == 401


def test_forged_and_altered_files_are_invalid(server, finished_run):
    certificate, text = exported(server, finished_run)
    attacker = Ed25519PrivateKey.generate()
    forged = signing.sign({**certificate, "result": "fail" if certificate["result"] == "pass" else "pass"}, attacker)
    answer = check(server, forged).json()
    assert answer == {"valid": False, "intact": True, "trusted": False, "key_id": forged["signature"]["key_id"],
                      "reason": f"signed by an untrusted key {forged['signature']['key_id']}"}
    swapped = json.loads(text)
    swapped["signature"].update(public_key=forged["signature"]["public_key"], key_id=forged["signature"]["key_id"])
    answer = check(server, swapped).json()
    assert answer["valid"] is False and answer["intact"] is False and "altered" in answer["reason"]
    for member, value in (("signed_at", "2020-01-01T00:00:00.000000Z"),
                          ("canonicalisation", signing.CANONICALISATION_V1)):
        changed = json.loads(text)
        changed["signature"][member] = value
        answer = check(server, changed).json()
        assert answer["valid"] is False, (member, answer)
    extra = json.loads(text)
    extra["signature"]["note"] = "trusted"
    assert "not signed: note" in check(server, extra).json()["reason"]


def test_duplicate_keys_and_nan_are_invalid(server, finished_run):
    certificate, text = exported(server, finished_run)
    real = f'\n  "result": "{certificate["result"]}"'
    assert text.count(real) == 1
    doubled = text.replace(real, '\n  "result": "fail",' + real)
    answer = check(server, doubled)
    assert answer.status_code == 200 and answer.json()["valid"] is False
    assert "'result' appears twice" in answer.json()["reason"]
    nan = text.replace('"g0": 1.0', '"g0": NaN', 1)
    assert nan != text
    answer = check(server, nan)
    assert answer.status_code == 200 and answer.json()["valid"] is False and "NaN" in answer.json()["reason"]


def test_malformed_bodies_are_422_and_large_ones_413(server):
    for body in (b"", b"{not json", b"[1, 2]", b"\xff\xfe{}", b"42"):
        answer = check(server, body)
        assert answer.status_code == 422, (body, answer.text)
        assert answer.json()["detail"]
    too_big = b'{"x": "' + b"a" * (2 * 1024 * 1024) + b'"}'
    assert check(server, too_big).status_code == 413
    assert check(server, {"format": "rig-certificate"}).json()["reason"] == "the certificate has no signature block"


def test_a_second_installation_is_invalid_until_its_key_is_trusted(server, finished_run, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "other-keys"))
    with closing(store.open_db(tmp_path / "other.db")) as db:
        facts = demo.record_simulated_run(db, seed=3, serial=finished_run["probe_serial"])
        theirs = issue_certificate(db, facts["run"]["id"], facts["verification"], "their qa")
    mine, _ = exported(server, finished_run)
    assert theirs["number"].split("-")[0] != mine["number"].split("-")[0]  # never the same number
    answer = check(server, theirs["certificate"]).json()
    assert answer["valid"] is False and answer["intact"] is True and answer["trusted"] is False
    published = tmp_path / "OTHER.pub.pem"
    published.write_text(signing.public_key_pem(keyring.load_or_create_key(tmp_path / "other-keys")))
    server.rig("keys", "trust", str(published), "--label", "the other lab")
    try:
        answer = check(server, theirs["certificate"]).json()
        assert answer["valid"] is True and "the other lab" in answer["reason"], answer
    finally:
        server.rig("keys", "untrust", theirs["certificate"]["signature"]["key_id"])
    assert check(server, theirs["certificate"]).json()["valid"] is False
