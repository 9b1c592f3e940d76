"""Solutions, certificates, supersessions and revocations: issued once, never changed.

A certificate row holds its signed body (canonical JSON, the bytes the signature covers) and its
signature block; rig.certificates makes and checks both, this module only keeps them. A reissue is a
new row whose `supersedes` names its predecessor, with a reason (a partial UNIQUE index lets each
certificate be superseded once, so the chain is a line). A revocation is a row in `revocations`.
The view `certificate_status` gives each certificate's status: valid, superseded or revoked.
"""

from __future__ import annotations

import json
import re
import sqlite3
from datetime import date, timedelta

import sqlite_utils

from rig import json_values
from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import CertificateConflict, NotFound

_NUMBER_PATTERN = re.compile(r"^(?P<prefix>[A-Z0-9]+)-(?P<year>\d{4})-(?P<serial>\d{6,})$")
_CODE_PATTERN = re.compile(r"^[A-Z0-9]{2,10}$")


def store_solution(db: sqlite_utils.Database, run_id, solution: dict) -> int:
    """Keep a fit (Solution.to_dict(), the coefficient file) for a run; returns its id."""
    if not isinstance(solution, dict) or "coefficients" not in solution:
        raise InvalidInput("store_solution wants Solution.to_dict() (a dict with 'model' and 'coefficients')")
    with write_transaction(db):
        return db.execute(
            "INSERT INTO solutions (run_id, model, coefficients, created_at) VALUES (?, ?, ?, ?)",
            [int(run_id), solution.get("model"), json_values.dumps(solution), utc_now()],
        ).lastrowid


def latest_solution(db: sqlite_utils.Database, run_id) -> dict | None:
    """The run's most recent solution (the coefficient file dict), or None."""
    row = db.execute("SELECT coefficients FROM solutions WHERE run_id = ? ORDER BY id DESC LIMIT 1",
                     [int(run_id)]).fetchone()
    return json.loads(row[0]) if row else None


def next_certificate_number(db: sqlite_utils.Database, year: int | None, prefix: str) -> str:
    """The next free number of the year for the laboratory code ``prefix``, e.g. STL-2026-000123.

    The code is the laboratory's (rig.runner.laboratory: set, or derived from the installation's
    first key id), so two installations do not count in the same series.

    Call it inside write_transaction(db) together with store_certificate, so that no other writer can
    take the same number between the two (the UNIQUE constraint is the backstop).
    """
    if not isinstance(prefix, str) or not _CODE_PATTERN.match(prefix):
        raise InvalidInput(f"the laboratory code {prefix!r:.40} must be 2 to 10 capital letters and digits")
    year = year or date.today().year
    like = f"{prefix}-{year:04d}-%"
    highest = 0
    for (number,) in db.execute("SELECT number FROM certificates WHERE number LIKE ?", [like]):
        match = _NUMBER_PATTERN.match(number)
        if match:
            highest = max(highest, int(match["serial"]))
    return f"{prefix}-{year:04d}-{highest + 1:06d}"


def store_certificate(db: sqlite_utils.Database, certificate: dict) -> int:
    """Store a signed certificate (its dict with a 'signature' block); returns the new row id.

    The row's columns (number, run_id, probe_serial, stand_id, issued_at, result, supersedes, reason)
    come from the body, so they always agree with what was signed. Raises CertificateConflict if the
    number is taken or the predecessor is already superseded or does not exist.
    """
    if "signature" not in certificate:
        raise InvalidInput("the certificate is not signed; sign it (rig.certificates.signing.sign) before storing")
    body = {k: v for k, v in certificate.items() if k != "signature"}
    supersedes = body.get("supersedes") or None
    supersedes_id = supersedes.get("id") if isinstance(supersedes, dict) else supersedes
    reason = supersedes.get("reason") if isinstance(supersedes, dict) else body.get("reason")
    stand = body.get("stand") or {}
    run = body.get("run") or {}
    row = [
        body["number"], run.get("id"), body["probe_serial"], stand.get("id"), body["issued_at"], body["result"],
        _canonical(body), _canonical(certificate["signature"]), supersedes_id, reason,
    ]
    with write_transaction(db):
        try:
            return db.execute(
                "INSERT INTO certificates (number, run_id, probe_serial, stand_id, issued_at, result, body, "
                "signature, supersedes, reason) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row).lastrowid
        except sqlite3.IntegrityError as error:
            text = str(error)
            if "certificates.number" in text:
                raise CertificateConflict(f"certificate number {body['number']} is already taken") from None
            if "certificates.supersedes" in text:
                newer = db.execute("SELECT number FROM certificates WHERE supersedes = ?", [supersedes_id]).fetchone()
                raise CertificateConflict(
                    f"certificate {supersedes_id} is already superseded by {newer[0] if newer else 'another'}; "
                    "reissue the newest certificate of the chain instead") from None
            if "FOREIGN KEY" in text:
                raise CertificateConflict(
                    "the certificate names a run, probe, stand or predecessor that is not in this database"
                ) from None
            raise


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


#: SQLite's largest integer: a larger id cannot exist (and would overflow the query).
_MAX_ROW_ID = 2**63 - 1


def _certificate_id(db, id_or_number) -> int:
    text = str(id_or_number)
    if isinstance(id_or_number, int) or (text.isascii() and text.isdigit()):  # "³".isdigit() is True too
        row_id = int(id_or_number)
        row = db.execute("SELECT id FROM certificates WHERE id = ?", [row_id]).fetchone() \
            if 0 <= row_id <= _MAX_ROW_ID else None
    else:
        row = db.execute("SELECT id FROM certificates WHERE number = ?", [str(id_or_number)]).fetchone()
    if row is None:
        raise NotFound(f"no certificate {id_or_number!r}; `rig certificates list` lists them",
                       code="certificate_not_found", certificate_id=id_or_number)
    return row[0]


def get_certificate(db: sqlite_utils.Database, id_or_number) -> dict:
    """{"id", "status", ..., "certificate": the signed dict exactly as issued} by id or number."""
    status, body, signature = stored_certificate(db, id_or_number)
    certificate = json.loads(body)
    certificate["signature"] = signature
    status["certificate"] = certificate
    return status


def stored_certificate(db: sqlite_utils.Database, id_or_number) -> tuple[dict, str, dict]:
    """(status row, body text, signature block) by id or number: the body as stored is the canonical text that
    was signed, so it can be verified (signing.check_signed) or sent as it is, without parsing it."""
    cert_id = _certificate_id(db, id_or_number)
    status = list(db.query("SELECT * FROM certificate_status WHERE id = ?", [cert_id]))[0]
    body, signature = db.execute("SELECT body, signature FROM certificates WHERE id = ?", [cert_id]).fetchone()
    return status, body, json.loads(signature)


def certificate_document(db: sqlite_utils.Database, id_or_number) -> dict:
    """Just the signed certificate dict (what the JSON export writes and verify() checks)."""
    return get_certificate(db, id_or_number)["certificate"]


def find_certificates(db: sqlite_utils.Database, serial: str | None = None, date_from: str | None = None,
                      date_to: str | None = None, stand_id: str | None = None, result: str | None = None, *,
                      status: str | None = None, run_id=None, q: str | None = None,
                      stand_ids: list[str] | None = None, limit: int | None = None,
                      offset: int = 0) -> list[dict]:
    """Rows of view certificate_status (no body), newest first. Dates are ISO; date_to is inclusive.

    ``q``: a case-insensitive substring of the certificate number or the probe serial ("sim0" finds
    SIM00001); ``stand_ids``: any of these stands. Each row also names its neighbours in the chain by
    number (supersedes_number, superseded_by_number), which people read where ids mean nothing.
    """
    clauses, params = [], []
    for column, value in (("probe_serial", serial), ("stand_id", stand_id), ("result", result),
                          ("status", status), ("run_id", run_id)):
        if value is not None:
            clauses.append(f"s.{column} = ?")
            params.append(value)
    if q:
        clauses.append("(instr(lower(s.number), lower(?)) > 0 OR instr(lower(s.probe_serial), lower(?)) > 0)")
        params += [q, q]
    if stand_ids:
        clauses.append(f"s.stand_id IN ({', '.join('?' for _ in stand_ids)})")
        params += list(stand_ids)
    if date_from:
        clauses.append("s.issued_at >= ?")
        params.append(date.fromisoformat(str(date_from)[:10]).isoformat())
    if date_to:
        clauses.append("s.issued_at < ?")
        params.append((date.fromisoformat(str(date_to)[:10]) + timedelta(days=1)).isoformat())
    sql = ("SELECT s.*, p.number AS supersedes_number, n.number AS superseded_by_number FROM certificate_status s "
           "LEFT JOIN certificates p ON p.id = s.supersedes LEFT JOIN certificates n ON n.id = s.superseded_by"
           + (" WHERE " + " AND ".join(clauses) if clauses else ""))
    sql += " ORDER BY s.issued_at DESC, s.id DESC"
    if limit is not None:
        sql += " LIMIT ? OFFSET ?"
        params += [int(limit), int(offset)]
    return list(db.query(sql, params))


def chain_numbers(db: sqlite_utils.Database, status: dict) -> dict:
    """A certificate_status row with supersedes_number and superseded_by_number added."""
    def number(row_id):
        row = db.execute("SELECT number FROM certificates WHERE id = ?", [row_id]).fetchone() if row_id else None
        return row[0] if row else None
    return {**status, "supersedes_number": number(status.get("supersedes")),
            "superseded_by_number": number(status.get("superseded_by"))}


def revoke_certificate(db: sqlite_utils.Database, id_or_number, by: str, reason: str) -> int:
    """Record a revocation (a row; the certificate stays as issued); returns the revocation id."""
    if not reason or not reason.strip():
        raise InvalidInput("a revocation needs a reason; say why the certificate is withdrawn")
    if not by or not str(by).strip():
        raise InvalidInput("a revocation needs the name of who revokes it")
    with write_transaction(db):
        cert_id = _certificate_id(db, id_or_number)
        try:
            return db.execute("INSERT INTO revocations (certificate_id, at, by, reason) VALUES (?, ?, ?, ?)",
                              [cert_id, utc_now(), by, reason.strip()]).lastrowid
        except sqlite3.IntegrityError:
            raise CertificateConflict(f"certificate {id_or_number} is already revoked") from None


def certificate_history(db: sqlite_utils.Database, serial: str) -> list[dict]:
    """All certificates of one probe, oldest first, with their status: its life on the stand."""
    return list(db.query("SELECT * FROM certificate_status WHERE probe_serial = ? ORDER BY issued_at, id",
                         [serial]))
