"""The QA parts of rig.store on a real SQLite file: migration 5 on an existing database (each stand gets its
first reference row), reference history on change only, the audit search's filters, and the PDF of a
certificate from the demo, rendered in both languages with and without a stamp."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from rig import store
from rig.certificates.pdf import pdf_stamp
from rig.runner.certificate_files import render_pdf
from rig.store import migrations
from rig.store.audit_search import find_audit


def test_migration_5_gives_existing_stands_their_first_reference(tmp_path, monkeypatch):
    path = tmp_path / "old.db"
    monkeypatch.setattr(migrations, "MIGRATIONS", migrations.MIGRATIONS[:1])
    monkeypatch.setattr(migrations, "LATEST_VERSION", 1)
    db = store.open_db(path)
    db.execute("INSERT INTO stands (id, name, reference_certificate, reference_due_date, created_at, updated_at) "
               "VALUES ('s1', 'Stand 1', 'REF-1', '2030-01-01', '2026-01-01T00:00:00Z', '2026-01-02T00:00:00Z')")
    db.conn.commit()
    db.close()
    monkeypatch.undo()
    db = store.open_db(path)  # migrates to the latest version
    try:
        rows = store.stand_references(db, "s1")
        assert [(r["reference_certificate"], r["reference_due_date"], r["recorded_at"]) for r in rows] == [
            ("REF-1", "2030-01-01", "2026-01-02T00:00:00Z")]
        assert store.get_stand(db, "s1")["reference_id"] == rows[0]["id"]
        with pytest.raises(Exception, match="append-only"):
            db.execute("UPDATE stand_references SET reference_certificate = 'x'")
    finally:
        db.close()


def test_reference_history_grows_on_change_only(tmp_path):
    db = store.open_db(tmp_path / "rig.db")
    try:
        store.upsert_stand(db, "s1", name="Stand 1", reference_certificate="REF-1", by="admin")
        store.upsert_stand(db, "s1", name="Renamed")  # not a reference field
        store.upsert_stand(db, "s1", reference_certificate="REF-1")  # the same value
        assert len(store.stand_references(db, "s1")) == 1
        after = store.upsert_stand(db, "s1", reference_due_date="2031-05-01", by="olga")
        rows = store.stand_references(db, "s1")
        assert len(rows) == 2 and rows[0]["recorded_by"] == "olga" and rows[0]["reference_due_date"] == "2031-05-01"
        assert rows[1]["reference_due_date"] is None and after["reference_id"] == rows[0]["id"]
    finally:
        db.close()


def test_audit_search_by_family_and_dates(tmp_path):
    db = store.open_db(tmp_path / "rig.db")
    try:
        store.audit(db, "qa", "certificate.revoke", "RIG-2026-000001", {"reason": "x"})
        store.audit(db, "qa", "certificates.other", "t")
        store.audit(db, "admin", "user.add", "olga")
        assert [e["action"] for e in find_audit(db, action="certificate")] == ["certificate.revoke"]
        assert [e["target"] for e in find_audit(db, user="admin")] == ["olga"]
        today = find_audit(db)[0]["at"][:10]
        assert len(find_audit(db, date_from=today, date_to=today)) == 3
        assert find_audit(db, date_to="2000-01-01") == []
        assert find_audit(db, limit=1, offset=1)[0]["action"] == "certificates.other"
    finally:
        db.close()


@pytest.mark.skipif(not shutil.which("pdftotext"), reason="needs poppler-utils")
def test_render_in_both_languages_with_a_stamp(tmp_path, monkeypatch):
    from tests.certificate_demo import record_simulated_run
    from rig.runner.certify import issue_certificate
    monkeypatch.delenv("RIG_KEY_DIR", raising=False)
    db = store.open_db(tmp_path / "rig.db")
    try:
        facts = record_simulated_run(db, seed=2)
        cert = issue_certificate(db, facts["run"]["id"], facts["verification"], "qa-lead")["certificate"]
        assert cert["stand"]["reference_id"] == store.get_stand(db, cert["stand"]["id"])["reference_id"]
    finally:
        db.close()
    stamp = pdf_stamp({"status": "superseded", "superseded_by_number": "RIG-2026-000042"})
    for lang in ("en", "zh"):
        path = tmp_path / f"{lang}.pdf"
        render_pdf(cert, path, lang=lang, stamp=stamp)
        text = subprocess.run(["pdftotext", str(path), "-"], capture_output=True, text=True, check=True).stdout
        pages = [page for page in text.split("\f") if page.strip()]
        assert all("RIG-2026-000042" in page for page in pages)
        assert ("校准证书" in text) == (lang == "zh")
    assert pdf_stamp({"status": "valid"}) is None
    with pytest.raises(ValueError, match="language"):
        render_pdf(cert, lang="fr")
