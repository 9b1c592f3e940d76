"""Certificates over HTTP: search, JSON, PDF (checked with pdftotext), coefficient file, JSON export,
signature check, and reissue / revoke with a reason by QA (never by an operator)."""

from __future__ import annotations

import sqlite3
import subprocess
from contextlib import closing
from datetime import date

from rig.store import get_certificate, open_db
from server.models import CertificateDetail
from tests.api_fixtures import finished_run, server  # noqa: F401


def test_search_by_serial_date_stand_and_result(server, finished_run):
    certificate = finished_run["certificates"][0]
    serial = finished_run["probe_serial"]
    today = date.today().isoformat()
    for params in ({"serial": serial}, {"stand_id": "sim-1"}, {"result": certificate["result"]},
                   {"date_from": today, "date_to": today}, {"run_id": finished_run["id"]}):
        found = server.get("/api/certificates", "operator", params=params).json()
        assert certificate["id"] in [row["id"] for row in found], params
    assert server.get("/api/certificates", "qa", params={"serial": "NOPE"}).json() == []
    assert server.get("/api/certificates", "qa", params={"date_from": "2000-01-01", "date_to": "2000-12-31"}).json() == []
    bad = server.get("/api/certificates", "qa", params={"date_from": "yesterday"})
    assert bad.status_code == 422 and "YYYY-MM-DD" in bad.json()["detail"]
    assert server.get("/api/certificates", "qa", params={"result": "maybe"}).status_code == 422


def test_get_json_pdf_coefficients_export_verify(server, finished_run, tmp_path):
    summary = finished_run["certificates"][0]
    row = server.get(f"/api/certificates/{summary['id']}", "operator").json()
    assert row["number"] == summary["number"] and row["certificate"]["probe_serial"] == finished_run["probe_serial"]
    by_number = server.get(f"/api/certificates/{summary['number']}", "operator").json()
    assert by_number["id"] == summary["id"]
    # The server splices the stored body into the answer; it must be what the response model gives.
    with closing(open_db(server.db_path)) as db:
        modelled = CertificateDetail.model_validate(get_certificate(db, summary["id"])).model_dump(mode="json")
    assert row == modelled
    assert server.get("/api/certificates/999999", "qa").status_code == 404
    assert server.get("/api/certificates/99999999999999999999999", "qa").status_code == 404

    pdf = server.get(f"/api/certificates/{summary['id']}/pdf", "operator")
    assert pdf.status_code == 200 and pdf.headers["content-type"] == "application/pdf"
    path = tmp_path / "certificate.pdf"
    path.write_bytes(pdf.content)
    text = subprocess.run(["pdftotext", str(path), "-"], capture_output=True, text=True, timeout=30).stdout
    assert summary["number"] in text and finished_run["probe_serial"] in text

    coefficients = server.get(f"/api/certificates/{summary['id']}/coefficients", "qa")
    assert coefficients.status_code == 200 and coefficients.text.startswith("RIGCOEF 1\n")
    assert f"SERIAL {finished_run['probe_serial']}" in coefficients.text
    assert "attachment" in coefficients.headers["content-disposition"]
    exported = server.get(f"/api/certificates/{summary['id']}/export", "qa")
    assert exported.json()["signature"]["algorithm"] == "Ed25519"

    check = server.get(f"/api/certificates/{summary['id']}/verify", "operator").json()
    assert check["valid_signature"] is True and check["trusted_key"] is True


def test_reissue_and_revoke_with_a_reason(server, finished_run):
    old = server.get("/api/certificates", "qa", params={"run_id": finished_run["id"], "status": "valid"}).json()[0]
    assert server.post(f"/api/certificates/{old['id']}/reissue", "operator", json={"reason": "typo"}).status_code == 403
    no_reason = server.post(f"/api/certificates/{old['id']}/reissue", "qa", json={})
    assert no_reason.status_code == 422 and "reason" in no_reason.json()["detail"]

    reissued = server.post(f"/api/certificates/{old['id']}/reissue", "qa", json={"reason": "customer name corrected"})
    assert reissued.status_code == 201, reissued.text
    new = reissued.json()
    assert new["supersedes"] == old["id"] and new["number"] != old["number"]
    assert server.get(f"/api/certificates/{old['id']}", "qa").json()["status"] == "superseded"
    new_row = server.get(f"/api/certificates/{new['id']}", "qa").json()
    assert new_row["certificate"]["supersedes"]["reason"] == "customer name corrected"
    again = server.post(f"/api/certificates/{old['id']}/reissue", "qa", json={"reason": "again please"})
    assert again.status_code == 409 and "superseded" in again.json()["detail"]

    revoked = server.post(f"/api/certificates/{new['id']}/revoke", "qa", json={"reason": "probe returned damaged"})
    assert revoked.status_code == 200 and revoked.json()["status"] == "revoked"
    row = server.get(f"/api/certificates/{new['id']}", "operator").json()
    assert row["status"] == "revoked" and row["revoked_by"] == "qa" and row["revoke_reason"] == "probe returned damaged"
    twice = server.post(f"/api/certificates/{new['id']}/revoke", "qa", json={"reason": "again please"})
    assert twice.status_code == 409
    # the revoked certificate still renders and still verifies: it is kept as issued
    assert server.get(f"/api/certificates/{new['id']}/verify", "qa").json()["valid_signature"] is True

    audit = server.get("/api/audit", "qa", params={"user": "qa"}).json()
    reissue_entry = next(e for e in audit if e["action"] == "certificate.reissue")
    assert reissue_entry["target"] == old["number"] and reissue_entry["detail"]["reason"] == "customer name corrected"
    assert any(e["action"] == "certificate.revoke" for e in audit)


def test_a_stored_certificate_altered_in_the_database_fails_verification(server, finished_run):
    # Someone edits the database by hand: drops the append-only trigger and changes one digit of the body.
    # The server checks the stored text itself (signing.check_signed), so the one byte is enough.
    certificate_id = finished_run["certificates"][0]["id"]
    conn = sqlite3.connect(server.db_path, timeout=10)
    try:
        body = conn.execute("SELECT body FROM certificates WHERE id = ?", (certificate_id,)).fetchone()[0]
        at = body.index('"probe_serial":"') + len('"probe_serial":"')
        altered = body[:at] + ("X" if body[at] != "X" else "Y") + body[at + 1:]
        trigger = conn.execute("SELECT sql FROM sqlite_master WHERE name = 'certificates_no_update'").fetchone()[0]
        with conn:
            conn.execute("DROP TRIGGER certificates_no_update")
            conn.execute("UPDATE certificates SET body = ? WHERE id = ?", (altered, certificate_id))
        try:
            check = server.get(f"/api/certificates/{certificate_id}/verify", "qa").json()
            assert check["valid_signature"] is False and check["trusted_key"] is False
            assert "altered" in check["reason"]
        finally:
            with conn:
                conn.execute("UPDATE certificates SET body = ? WHERE id = ?", (body, certificate_id))
                conn.execute(trigger)
        assert server.get(f"/api/certificates/{certificate_id}/verify", "qa").json()["valid_signature"] is True
    finally:
        conn.close()
