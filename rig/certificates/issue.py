"""Issuing, reissuing and checking stored certificates: content + signature + store, in one transaction.

The number is taken, the body built and signed, and the row inserted inside one write transaction,
so two runs finishing at once cannot get the same number, and a certificate exists only if it was
committed whole. The signing key lives in the key folder (signing.default_key_dir), never in the
database.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig import store
from rig.certificates import content, signing
from rig.store.connection import db_path_of, write_transaction


def signing_key_for(db, key_dir=None) -> Ed25519PrivateKey:
    """The signing key of this database: key_dir, else $RIG_KEY_DIR, else .rig/ beside the database."""
    return signing.load_or_create_key(key_dir, db_path=db_path_of(db))


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


#: The number a prepared body carries until commit_certificate gives it its real one.
PENDING_NUMBER = "(number given when committed)"


@dataclass(frozen=True)
class PreparedCertificate:
    """A certificate body built and checked, waiting for its number, its signature and its row."""

    body: dict
    issued_at: str
    key: Ed25519PrivateKey


def prepare_certificate(db, run_id, verification: dict | None, authorised_by: str | dict, *,
                        key: Ed25519PrivateKey | None = None, key_dir=None, laboratory: dict | None = None,
                        result: str | None = None, conditions: dict | None = None,
                        solution: dict | None = None, issued_at: str | None = None,
                        include_raw_samples: bool = True) -> PreparedCertificate:
    """Everything of issuing that needs no write lock: read the run, build the body (readings, raw samples).

    Why apart from commit_certificate: building a 54-pose body takes tens of milliseconds, and inside
    the write transaction every other run's commit waited for it (docs/benchmarks-load.md).
    """
    key = key or signing_key_for(db, key_dir)
    run = store.run_state(db, run_id)
    stand = store.get_stand(db, run["stand_id"])
    probe = store.get_probe(db, run["probe_serial"])
    solution = solution or store.latest_solution(db, run_id)
    if solution is None:
        raise content.CertificateContentError(f"run {run_id} has no stored solution; store_solution first")
    readings = store.committed_readings(db, run_id)
    issued_at = issued_at or _now()
    body = content.build(number=PENDING_NUMBER, run=run, stand=stand, solution=solution, readings=readings,
                         verification=verification, authorised_by=authorised_by, issued_at=issued_at,
                         probe_model=probe.get("model"), laboratory=laboratory, result=result,
                         conditions=conditions, include_raw_samples=include_raw_samples)
    return PreparedCertificate(body, issued_at, key)


def commit_certificate(db, prepared: PreparedCertificate) -> dict:
    """Take the next number, sign and store, in one write transaction (or the caller's); returns
    {"id", "number", "certificate"}. Two runs finishing at once cannot get the same number."""
    with write_transaction(db):
        number = store.next_certificate_number(db, int(prepared.issued_at[:4]))
        certificate = signing.sign({**prepared.body, "number": number}, prepared.key, signed_at=prepared.issued_at)
        certificate_id = store.store_certificate(db, certificate)
    return {"id": certificate_id, "number": number, "certificate": certificate}


def issue_certificate(db, run_id, verification: dict | None, authorised_by: str | dict, **options) -> dict:
    """Build, sign and store the certificate of a run; returns {"id", "number", "certificate"}.

    ``options`` are prepare_certificate's. solution defaults to the run's latest stored solution
    (store_solution). Pass or fail alike: every finished run gets one. Raises CertificateContentError
    when the run lacks readings or a solution.
    """
    return commit_certificate(db, prepare_certificate(db, run_id, verification, authorised_by, **options))


def reissue_certificate(db, id_or_number, reason: str, authorised_by: str | dict, *,
                        updates: dict | None = None, key: Ed25519PrivateKey | None = None, key_dir=None,
                        issued_at: str | None = None) -> dict:
    """A new certificate superseding an old one (which stays as issued); returns {"id", "number", "certificate"}.

    The new body is the old one with a new number, issue date, authorisation and `supersedes`
    {id, number, reason}, plus the top-level ``updates`` (e.g. a corrected "item" or "laboratory").
    """
    if not reason or not reason.strip():
        raise ValueError("a reissue needs a reason; say what was wrong with the certificate it replaces")
    forbidden = {"number", "issued_at", "supersedes", "signature", "format", "format_version"} & set(updates or {})
    if forbidden:
        raise ValueError(f"a reissue sets {', '.join(sorted(forbidden))} itself; leave them out of updates")
    key = key or signing_key_for(db, key_dir)
    issued_at = issued_at or _now()
    with write_transaction(db):
        old = store.get_certificate(db, id_or_number)
        body = {k: v for k, v in old["certificate"].items() if k != "signature"}
        body.update(updates or {})
        number = store.next_certificate_number(db, int(issued_at[:4]))
        authoriser = {"name": authorised_by} if isinstance(authorised_by, str) else dict(authorised_by)
        authoriser.setdefault("at", issued_at)
        body.update(number=number, issued_at=issued_at, authorised_by=authoriser,
                    supersedes={"id": old["id"], "number": old["number"], "reason": reason.strip()})
        certificate = signing.sign(body, key, signed_at=issued_at)
        certificate_id = store.store_certificate(db, certificate)
    return {"id": certificate_id, "number": number, "certificate": certificate}


def trusted_keys_for(db, key_dir=None) -> list:
    """The public key of this installation's signing key (for verify(..., trusted_public_keys=...))."""
    return [signing_key_for(db, key_dir).public_key()]
