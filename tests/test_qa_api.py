"""QA's workspace through the API on a live `rig serve --simulate 2`: certificate search (number or serial,
any case; stands by name; reversed dates), runs' reversed dates, the audit log's filters, the stand's reference
history and the certificate naming the reference it used, last_run on the stand records, and the PDF (status
stamp on every page, Chinese with an embedded CJK font, verification readings in their own table)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tests.api_fixtures import finished_run, server  # noqa: F401

needs_poppler = pytest.mark.skipif(not shutil.which("pdftotext") or not shutil.which("pdffonts"),
                                   reason="needs poppler-utils (scripts/setup installs it)")


def certificate_of(run: dict) -> dict:
    return run["certificates"][0]


def test_search_by_part_of_serial_or_number_in_any_case(server, finished_run):
    cert = certificate_of(finished_run)
    serial, number = cert["probe_serial"], cert["number"]
    for q in (serial.lower(), serial[:4].lower(), number.lower(), number[-6:]):
        found = server.get("/api/certificates", "qa", params={"q": q}).json()
        assert cert["id"] in [row["id"] for row in found], q
    assert server.get("/api/certificates", "qa", params={"q": "no-such-thing"}).json() == []


def test_stand_filter_takes_names_and_refuses_unknown_ones(server, finished_run):
    cert = certificate_of(finished_run)
    stands = {s["id"]: s["name"] for s in server.get("/api/stands", "qa").json()}
    name = stands[cert["stand_id"]]
    found = server.get("/api/certificates", "qa", params={"stand": [name.upper()]}).json()
    assert found and all(row["stand_id"] == cert["stand_id"] for row in found)
    both = server.get("/api/certificates", "qa", params={"stand": list(stands.values())}).json()
    assert len(both) >= len(found)
    refused = server.get("/api/certificates", "qa", params={"stand": [name, "Nowhere 9", "Atlantis"]})
    assert refused.status_code == 422
    assert "'Nowhere 9'" in refused.json()["detail"] and "'Atlantis'" in refused.json()["detail"]


@pytest.mark.parametrize("path", ["/api/certificates", "/api/runs", "/api/audit"])
def test_reversed_date_range_is_422(server, path):
    answer = server.get(path, "admin", params={"date_from": "2026-03-02", "date_to": "2026-03-01"})
    assert answer.status_code == 422 and "reversed" in answer.json()["detail"]
    assert server.get(path, "admin", params={"date_from": "2026-03-01", "date_to": "2026-03-01"}).status_code == 200


def test_audit_filters_by_user_action_family_target_and_date(server, finished_run):
    run_id = finished_run["id"]
    entries = server.get("/api/audit", "qa", params={"action": "run", "target": str(run_id)}).json()
    assert entries and all(e["action"].startswith("run.") and e["target"] == str(run_id) for e in entries)
    today = entries[0]["at"][:10]
    assert server.get("/api/audit", "qa", params={"date_from": today, "date_to": today}).json()
    assert server.get("/api/audit", "qa", params={"date_to": "2000-01-01"}).json() == []
    assert server.get("/api/audit", "qa", params={"user": "nobody-at-all"}).json() == []
    assert "run.start" in server.get("/api/audit/actions", "qa").json()
    assert server.get("/api/audit", "operator").status_code == 403


def test_stand_records_carry_the_last_run(server, finished_run):
    stand = server.get(f"/api/stands/{finished_run['stand_id']}", "operator").json()
    last = stand["last_run"]
    assert last["run_id"] >= finished_run["id"] and last["state"] in ("completed", "failed", "aborted")
    assert last["at"] and stand["out_of_control"] is False
    if last["run_id"] == finished_run["id"]:
        assert last["number"] == certificate_of(finished_run)["number"]


def test_a_stand_reference_change_adds_history_and_the_certificate_names_the_one_it_used(server, finished_run):
    stand_id = "sim-2"
    before = server.get(f"/api/stands/{stand_id}/references", "qa").json()
    assert before, "the stand has its first reference from when it was made"
    changed = server.request("PUT", f"/api/stands/{stand_id}", "admin", json={
        "reference_certificate": "NIM-2026-0042", "reference_due_date": "2099-01-31",
        "reference_uncertainty_deg": 0.04, "traceability": "NIM angle standard"})
    assert changed.status_code == 200, changed.text
    after = server.get(f"/api/stands/{stand_id}/references", "qa").json()
    assert len(after) == len(before) + 1
    assert after[0]["reference_certificate"] == "NIM-2026-0042" and after[0]["recorded_by"] == "admin"
    assert after[1:] == before  # the old reference stays as it was
    assert changed.json()["reference_id"] == after[0]["id"]
    # the same values again change nothing
    server.request("PUT", f"/api/stands/{stand_id}", "admin", json={"reference_certificate": "NIM-2026-0042"})
    assert len(server.get(f"/api/stands/{stand_id}/references", "qa").json()) == len(after)

    run = server.post("/api/runs", "operator", json={"stand_id": stand_id,
                                                     "probe_serial": server.probe_serials[stand_id]})
    assert run.status_code == 201, run.text
    done = server.wait_for_run(run.json()["id"], timeout_s=60)
    block = server.get(f"/api/certificates/{done['certificates'][0]['id']}", "qa").json()["certificate"]["stand"]
    assert block["reference_id"] == after[0]["id"] and block["reference_certificate"] == "NIM-2026-0042"
    assert server.get("/api/stands/nowhere/references", "qa").status_code == 404


def pdf_text(data: bytes, tmp_path, name: str) -> tuple[list[str], str]:
    path = tmp_path / f"{name}.pdf"
    path.write_bytes(data)
    text = subprocess.run(["pdftotext", "-layout", str(path), "-"], capture_output=True, text=True, check=True).stdout
    fonts = subprocess.run(["pdffonts", str(path)], capture_output=True, text=True, check=True).stdout
    return text.split("\f")[:-1] if text.endswith("\f") else text.split("\f"), fonts


@needs_poppler
def test_pdf_in_english_has_labelled_verification_readings_and_a_model_line(server, finished_run, tmp_path):
    cert = certificate_of(finished_run)
    answer = server.get(f"/api/certificates/{cert['id']}/pdf", "operator", params={"lang": "en"})
    assert answer.status_code == 200 and answer.headers["content-type"] == "application/pdf"
    pages, _ = pdf_text(answer.content, tmp_path, "en")
    text = "\n".join(pages)
    assert "Calibration readings" in text and "Verification readings" in text
    assert "model -:" not in text and re.search(r"model: \S", text)
    # the shared run's certificate may have been reissued by another test: the stamp follows its status now
    status = server.get(f"/api/certificates/{cert['id']}", "operator").json()["status"]
    assert ("REVOKED" in text) == (status == "revoked") and ("SUPERSEDED" in text) == (status == "superseded")
    assert server.get(f"/api/certificates/{cert['id']}/pdf", "operator", params={"lang": "fr"}).status_code == 422


@needs_poppler
def test_pdf_in_chinese_is_titled_and_embeds_its_font(server, finished_run, tmp_path):
    cert = certificate_of(finished_run)
    answer = server.get(f"/api/certificates/{cert['id']}/pdf", "operator", params={"lang": "zh"})
    assert answer.status_code == 200
    pages, fonts = pdf_text(answer.content, tmp_path, "zh")
    assert "校准证书" in pages[0] and "验证读数" in "\n".join(pages)
    cjk = [line for line in fonts.splitlines() if "CJK" in line]
    assert cjk and all(" yes " in line for line in cjk), fonts  # embedded


@needs_poppler
def test_pdf_stamps_every_page_while_the_signed_json_never_changes(server, finished_run, tmp_path):
    run = server.post("/api/runs", "operator", json={"stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"]})
    assert run.status_code == 201, run.text
    cert = server.wait_for_run(run.json()["id"], timeout_s=60)["certificates"][0]
    signed = server.get(f"/api/certificates/{cert['id']}/export", "qa").content
    new = server.post(f"/api/certificates/{cert['id']}/reissue", "qa", json={"reason": "typo in the operator"}).json()
    detail = server.get(f"/api/certificates/{cert['id']}", "qa").json()
    assert detail["superseded_by_number"] == new["number"]
    assert server.get(f"/api/certificates/{new['id']}", "qa").json()["supersedes_number"] == cert["number"]
    pages, _ = pdf_text(server.get(f"/api/certificates/{cert['id']}/pdf", "qa").content, tmp_path, "superseded")
    assert len(pages) > 1 and all(f"SUPERSEDED BY {new['number']}" in page for page in pages)

    assert server.post(f"/api/certificates/{new['id']}/revoke", "qa", json={"reason": "stand out of tolerance"}
                       ).status_code == 200
    pages, _ = pdf_text(server.get(f"/api/certificates/{new['id']}/pdf", "qa").content, tmp_path, "revoked")
    assert all("REVOKED" in page for page in pages)
    pages_zh, _ = pdf_text(server.get(f"/api/certificates/{new['id']}/pdf?lang=zh", "qa").content, tmp_path, "rzh")
    assert all("已撤销" in page for page in pages_zh)
    assert server.get(f"/api/certificates/{cert['id']}/export", "qa").content == signed


def test_fleet_of_a_probe_model_marks_outliers(server, finished_run):
    fleet = server.get("/api/fleet", "operator").json()
    assert fleet["models"] and fleet["model"] == fleet["models"][0]["model"]
    valid = [c for c in server.get("/api/certificates", "qa", params={"status": "valid", "limit": 1000}).json()]
    assert sum(m["certificates"] for m in fleet["models"]) == len(valid)
    assert set(fleet["groups"]) == {"bias", "scale", "misalignment"}
    b1 = fleet["coefficients"]["b1"]
    assert b1["count"] == len(fleet["certificates"]) and b1["min"] <= b1["median"] <= b1["max"]
    assert {v["certificate_id"] for v in b1["values"]} <= {c["id"] for c in fleet["certificates"]}
    missing = server.get("/api/fleet", "operator", params={"model": "NO-SUCH-MODEL"})
    assert missing.status_code == 404 and "models:" in missing.json()["detail"]
