"""The PDF rendering (checked with poppler's pdftotext) and a backup taken while another thread writes."""

from __future__ import annotations

import re
import shutil
import sqlite3
import subprocess
import threading

import pytest

from rig import store
from rig.certificates import signing
from tests.certificate_demo import record_simulated_run
from rig.runner import certificate_files
from rig.runner.certify import issue_certificate, trusted_keys_for
from rig.certificates.plots import error_plots_png


@pytest.fixture
def db(tmp_path, monkeypatch):
    monkeypatch.delenv("RIG_KEY_DIR", raising=False)
    database = store.open_db(tmp_path / "rig.db")
    yield database
    database.close()


def test_error_plots_are_png(db):
    facts = record_simulated_run(db, seed=3)
    assert error_plots_png(facts["verification"]).startswith(b"\x89PNG")


@pytest.mark.skipif(shutil.which("pdftotext") is None, reason="pdftotext (poppler-utils) is not installed")
def test_pdf_shows_number_serial_and_page_n_of_n(db, tmp_path):
    facts = record_simulated_run(db, seed=4)
    issued = issue_certificate(db, facts["run"]["id"], facts["verification"], "qa-lead")
    path = tmp_path / "cert.pdf"
    data = certificate_files.render_pdf(issued["certificate"], path)
    assert data.startswith(b"%PDF")
    text = subprocess.run(["pdftotext", "-layout", str(path), "-"], capture_output=True, text=True,
                          check=True, timeout=60).stdout
    pages = text.split("\f")
    pages = [page for page in pages if page.strip()]
    total = len(pages)
    assert total >= 2
    for n, page in enumerate(pages, start=1):
        assert f"Page {n} of {total}" in page
        assert issued["number"] in page  # the running header names the certificate on every page
    assert issued["certificate"]["probe_serial"] in text
    for item in ("Date of calibration", "Calibration stand", "Stand traceability", "Operator", "Authorised by",
                 "Decision rule", "U, k=2", "Environmental conditions", "Coefficients", "standard error",
                 "Verification points", "Key id"):
        assert item in text, item
    assert re.search(r"Result: (PASS|FAIL)", text)


def test_backup_while_another_thread_writes(tmp_path, monkeypatch):
    monkeypatch.delenv("RIG_KEY_DIR", raising=False)
    path = tmp_path / "live.db"
    db = store.open_db(path)
    facts = record_simulated_run(db, seed=5)
    issue_certificate(db, facts["run"]["id"], facts["verification"], "qa-lead")
    trusted = trusted_keys_for(db)
    db.close()
    stop = threading.Event()
    errors: list = []
    written = []

    def writer():
        conn = store.open_db(path)
        try:
            seed = 100
            while not stop.is_set():
                facts = record_simulated_run(conn, seed=seed, serial=f"BK{seed}")
                issue_certificate(conn, facts["run"]["id"], facts["verification"], "qa-lead")
                written.append(seed)
                seed += 1
        except Exception as error:
            errors.append(repr(error))
        finally:
            conn.close()

    thread = threading.Thread(target=writer)
    thread.start()
    try:
        while not written:  # back up while the writer is in the middle of its work
            threading.Event().wait(0.01)
        copies = [store.backup(path, tmp_path / f"backup-{i}.db") for i in range(3)]
    finally:
        stop.set()
        thread.join(60)
    assert errors == []
    for copy in copies:
        conn = sqlite3.connect(copy)
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        conn.close()
        backup_db = store.open_db(copy)
        certificates = store.find_certificates(backup_db)
        assert len(certificates) >= 2
        for row in certificates:
            ok, reason = signing.verify(store.certificate_document(backup_db, row["id"]), trusted)
            assert ok, reason
        backup_db.close()
    with pytest.raises(ValueError, match="itself"):
        store.backup(path, path)
