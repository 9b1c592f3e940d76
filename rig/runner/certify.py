"""Issuing, reissuing and checking stored certificates: content + signature + store, in one transaction.

The number is taken, the body built and signed, and the row inserted inside one write transaction,
so two runs finishing at once cannot get the same number, and a certificate exists only if it was
committed whole. The signing key lives in the key folder (rig.runner.keyring.default_key_dir), never in the
database; rig.runner.keyring records it (and every retired key) in table signing_keys. The
number is CODE-YYYY-NNNNNN with the laboratory's code (rig.runner.laboratory), which the body's
laboratory block carries too.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig import store
from rig.certificates import content, signing
from rig.errors import InvalidInput
from rig.runner import keyring
from rig.runner import laboratory as lab
from rig.store.connection import write_transaction


def signing_key_for(db, key_dir=None) -> Ed25519PrivateKey:
    """The current signing key of this database: key_dir, else $RIG_KEY_DIR, else .rig/ beside the database
    (made at first use, recorded in signing_keys; a retired key there is refused)."""
    return keyring.current_signing_key(db, key_dir)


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
    key_dir: object = None


def prepare_certificate(db, run_id, verification: dict | None, authorised_by: str | dict, *,
                        key_dir=None, laboratory: dict | None = None,
                        result: str | None = None, conditions: dict | None = None,
                        solution: dict | None = None, issued_at: str | None = None,
                        include_raw_samples: bool = True) -> PreparedCertificate:
    """Everything of issuing that needs no write lock: read the run, build the body (readings, raw samples).

    Why apart from commit_certificate: building a 54-pose body takes tens of milliseconds, and inside
    the write transaction every other run's commit waited for it (docs/benchmarks-load.md).
    laboratory: name and address to print instead of the stored identity's (the code is always the stored
    or derived one, since the number is made of it).
    """
    key = signing_key_for(db, key_dir)
    laboratory = {**lab.certificate_block(db, key_dir), **{k: v for k, v in (laboratory or {}).items() if k != "code"}}
    run = store.get_run(db, run_id)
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
    return PreparedCertificate(body, issued_at, key, key_dir)


def commit_certificate(db, prepared: PreparedCertificate) -> dict:
    """Take the next number, sign and store, in one write transaction (or the caller's); returns
    {"id", "number", "certificate"}. Two runs finishing at once cannot get the same number."""
    with write_transaction(db):
        key = keyring.still_current(db, prepared.key, prepared.key_dir)  # a rotation since prepare: the new key
        number = store.next_certificate_number(db, int(prepared.issued_at[:4]), prepared.body["laboratory"]["code"])
        certificate = signing.sign({**prepared.body, "number": number}, key, signed_at=prepared.issued_at)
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
                        updates: dict | None = None, key_dir=None, issued_at: str | None = None) -> dict:
    """A new certificate superseding an old one (which stays as issued); returns {"id", "number", "certificate"}.

    The new body is the old one with a new number, issue date, authorisation and `supersedes`
    {id, number, reason}, plus the top-level ``updates`` (e.g. a corrected "item"). The laboratory block is
    the current identity (this laboratory issues the new certificate, and its code makes the number);
    an update of "laboratory" may change its name and address, not its code.
    """
    if not reason or not reason.strip():
        raise InvalidInput("a reissue needs a reason; say what was wrong with the certificate it replaces")
    forbidden = {"number", "issued_at", "supersedes", "signature", "format", "format_version"} & set(updates or {})
    if forbidden:
        raise InvalidInput(f"a reissue sets {', '.join(sorted(forbidden))} itself; leave them out of updates")
    signing_key_for(db, key_dir)  # made and recorded before the transaction, like prepare_certificate
    issued_at = issued_at or _now()
    with write_transaction(db):
        key = signing_key_for(db, key_dir)
        old = store.get_certificate(db, id_or_number)
        body = {k: v for k, v in old["certificate"].items() if k != "signature"}
        body.update(updates or {})
        laboratory = lab.certificate_block(db, key_dir)
        corrected = updates.get("laboratory") if isinstance((updates or {}).get("laboratory"), dict) else {}
        body["laboratory"] = {**laboratory, **{k: v for k, v in corrected.items() if k != "code"}}
        body["format_version"] = content.CERTIFICATE_FORMAT_VERSION  # signed the new way
        number = store.next_certificate_number(db, int(issued_at[:4]), laboratory["code"])
        authoriser = {"name": authorised_by} if isinstance(authorised_by, str) else dict(authorised_by)
        authoriser.setdefault("at", issued_at)
        body.update(number=number, issued_at=issued_at, authorised_by=authoriser,
                    supersedes={"id": old["id"], "number": old["number"], "reason": reason.strip()})
        certificate = signing.sign(body, key, signed_at=issued_at)
        certificate_id = store.store_certificate(db, certificate)
    return {"id": certificate_id, "number": number, "certificate": certificate}


def trusted_keys_for(db, key_dir=None) -> list:
    """What this installation trusts (signing.TrustedKey: own current and retired keys, the trust store's),
    for verify(..., trusted_public_keys=...). Makes the signing key if there is none yet."""
    signing_key_for(db, key_dir)
    return keyring.trusted_keys(db, key_dir)
