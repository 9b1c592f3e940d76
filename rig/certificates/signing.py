"""Ed25519 signatures over a certificate, and the check of one; checking needs only this file.

What is signed (format_version 2): the UTF-8 bytes of

    "rig-certificate-signature-2" LF canonical(signature block without "value") LF canonical(body)

where body is the certificate without its "signature" member and canonical(x) is JSON with sorted keys,
separators (",", ":"), ensure_ascii false, NaN refused (canonical JSON never holds a raw LF, so the three
parts cannot be confused). So everything of the signature block except "value" is signed: algorithm,
key_id, public_key, canonicalisation and signed_at. Certificates of format_version 1 signed canonical(body)
alone; they still verify, as long as their signature block holds nothing the body does not fix
(canonicalisation the v1 text, signed_at absent or equal to the signed issued_at).

The signature block carries the public key, so anyone can see that the content is what *that* key signed;
whether the key is the laboratory's is the question `trusted` answers: a certificate is valid only when
intact AND signed by a trusted key (for a retired key: signed before its retirement). Its key id is the
sha256 of the raw 32-byte public key, printed on the certificate and published with the lab's public key.

A file is read strictly (parse_certificate): a key twice in any object, NaN or Infinity, or a member of
the signature block outside the signed ones makes it INVALID, so what a reader sees is what was signed.

This module imports nothing from rig on purpose: copy it next to a certificate and
`python signing.py CERT.json --trust LAB.pub.pem` checks it without the database or the project
(--trust is required: without a trusted key nothing can be valid).

Signing takes a key object; where the key is kept (the key folder: $RIG_KEY_DIR, else `.rig/` beside the
database) is rig.runner.keyring's business, so this module reads and writes no file but in its role as
the standalone verifier (main(), read_certificate_file, verify_file, and a trusted key given as a path).
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import os
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterable

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from rig.errors import RigError

ALGORITHM = "Ed25519"
#: What format_version 1 signed (the body alone); still accepted when checking old certificates.
CANONICALISATION_V1 = "json: sorted keys, separators (',', ':'), ensure_ascii false, utf-8, without 'signature'"
#: What format_version 2 signs: the block without its value, then the body (see the module's docstring).
CANONICALISATION = ("rig-certificate-signature-2 LF canonical(signature without 'value') LF canonical(certificate "
                    "without 'signature'); canonical = json: sorted keys, separators (',', ':'), ensure_ascii "
                    "false, utf-8, no NaN")
SIGNED_PREFIX = b"rig-certificate-signature-2"
#: The members of a format_version 2 signature block: all signed except "value".
SIGNATURE_MEMBERS = frozenset({"algorithm", "key_id", "public_key", "canonicalisation", "signed_at", "value"})
#: Larger files are refused unread (the API's limit too): a certificate with raw samples is about 200 kB.
MAX_CERTIFICATE_BYTES = 8 * 1024 * 1024


def canonical_json(value) -> bytes:
    """Sorted keys, no whitespace, non-ASCII as is, NaN refused (ValueError), as UTF-8."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False).encode("utf-8")


def canonical_bytes(certificate: dict) -> bytes:
    """The certificate minus "signature", canonically serialised: the body part of what is signed."""
    return canonical_json({key: value for key, value in certificate.items() if key != "signature"})


def signed_message(body_canonical: bytes, block: dict) -> bytes:
    """The bytes a format_version 2 signature covers: prefix LF canonical(block minus value) LF body."""
    unsigned = {key: value for key, value in block.items() if key != "value"}
    return SIGNED_PREFIX + b"\n" + canonical_json(unsigned) + b"\n" + body_canonical


def raw_public_key(key: Ed25519PublicKey) -> bytes:
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def key_id(key: Ed25519PublicKey) -> str:
    """sha256 (hex) of the raw public key: a short name for a key that cannot be faked."""
    return hashlib.sha256(raw_public_key(key)).hexdigest()


def public_key_pem(key: Ed25519PublicKey | Ed25519PrivateKey) -> str:
    if isinstance(key, Ed25519PrivateKey):
        key = key.public_key()
    return key.public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo).decode()


def _utc_now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def sign(certificate: dict, key: Ed25519PrivateKey, signed_at: str | None = None) -> dict:
    """A copy of the certificate with its format_version 2 "signature" block (any old one replaced).

    signed_at (default now, UTC) is signed with the rest: it is what a retired key's trust is judged by.
    """
    body = {k: v for k, v in certificate.items() if k != "signature"}
    public = key.public_key()
    block = {
        "algorithm": ALGORITHM,
        "key_id": key_id(public),
        "public_key": base64.b64encode(raw_public_key(public)).decode("ascii"),
        "canonicalisation": CANONICALISATION,
        "signed_at": signed_at or _utc_now(),
    }
    _parse_time(block["signed_at"], "signed_at")
    block["value"] = base64.b64encode(key.sign(signed_message(canonical_json(body), block))).decode("ascii")
    return {**body, "signature": block}


# ----- reading a file strictly ---------------------------------------------------------------------------------
class CertificateFormatError(RigError, ValueError):
    """A file that is not a certificate as it was signed: not JSON, a duplicate key, NaN, too large."""


class UnsignableContent(CertificateFormatError):
    """JSON that no signed certificate holds (a key twice in one object, NaN, Infinity): INVALID, not garbage."""


def _refuse_duplicates(pairs: list) -> dict:
    seen: dict = {}
    for name, value in pairs:
        if name in seen:
            raise UnsignableContent(f"the key {name!r} appears twice in one object; a reader could see "
                                         "either value, so the file is refused")
        seen[name] = value
    return seen


def _refuse_constant(name: str):
    raise UnsignableContent(f"{name} is not a JSON number; a signed certificate never holds it")


def parse_certificate(data: bytes | str) -> dict:
    """The certificate of a file's bytes, read strictly: raises CertificateFormatError for anything a
    signature cannot vouch for (a key twice in an object, NaN/Infinity, not UTF-8, not an object, too big)."""
    if len(data) > MAX_CERTIFICATE_BYTES:
        raise CertificateFormatError(f"the file is {len(data)} bytes; a certificate is at most "
                                     f"{MAX_CERTIFICATE_BYTES} bytes")
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as error:
            raise CertificateFormatError(f"not UTF-8 text ({error.reason} at byte {error.start})") from None
    try:
        certificate = json.loads(data, object_pairs_hook=_refuse_duplicates, parse_constant=_refuse_constant)
    except json.JSONDecodeError as error:
        raise CertificateFormatError(f"not JSON: {error}") from None
    except RecursionError:
        raise CertificateFormatError("not a certificate: the JSON is nested too deeply") from None
    if not isinstance(certificate, dict):
        raise CertificateFormatError("not a certificate: the JSON is not an object")
    return certificate


# ----- trusted keys and the verdict ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrustedKey:
    """A public key whose signatures are accepted; a retired key only for what it signed before retired_at."""

    key_id: str
    public_key: Ed25519PublicKey
    retired_at: str | None = None
    label: str = ""

    @classmethod
    def of(cls, value, retired_at: str | None = None, label: str = "") -> "TrustedKey":
        if isinstance(value, TrustedKey):
            return value
        public = _as_public_key(value)
        return cls(key_id(public), public, retired_at, label)


@dataclass(frozen=True)
class Verdict:
    """valid = intact and trusted; trusted is None when no trusted keys were given (integrity only, and
    then valid is False: nothing is valid without a trusted key)."""

    valid: bool
    intact: bool
    trusted: bool | None
    key_id: str | None
    reason: str

    def as_dict(self) -> dict:
        return {"valid": self.valid, "intact": self.intact, "trusted": bool(self.trusted),
                "key_id": self.key_id, "reason": self.reason}


def _as_public_key(value) -> Ed25519PublicKey:
    if isinstance(value, TrustedKey):
        return value.public_key
    if isinstance(value, Ed25519PublicKey):
        return value
    if isinstance(value, Ed25519PrivateKey):
        return value.public_key()
    if isinstance(value, (str, os.PathLike)) and not str(value).lstrip().startswith("-----") \
            and Path(value).is_file():
        value = Path(value).read_bytes()
    if isinstance(value, str):
        value = value.encode("ascii")
    if isinstance(value, bytes):
        if value.lstrip().startswith(b"-----"):
            key = serialization.load_pem_public_key(value)
            if not isinstance(key, Ed25519PublicKey):
                raise ValueError("the trusted key is not an Ed25519 public key")
            return key
        raw = value if len(value) == 32 else base64.b64decode(value)
        return Ed25519PublicKey.from_public_bytes(raw)
    raise TypeError(f"cannot read a public key from a {type(value).__name__}")


def _parse_time(text, name: str) -> datetime:
    """An ISO 8601 time with its zone (2026-03-01T10:00:00.000000Z); ValueError otherwise."""
    if not isinstance(text, str):
        raise ValueError(f"{name} is not a time: {text!r:.40}")
    try:
        moment = datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(f"{name} {text!r:.40} is not an ISO 8601 time") from None
    if moment.tzinfo is None:
        raise ValueError(f"{name} {text!r:.40} has no time zone (write it in UTC, ending in Z)")
    return moment


def _refused(reason: str, kid: str | None = None) -> Verdict:
    return Verdict(False, False, False, kid, reason)


def verdict_signed(body_canonical: bytes, block, trusted_public_keys: Iterable | None = None, *,
                   body: dict | None = None) -> Verdict:
    """The verdict on a signature block over a body already in canonical form (as the database keeps it).

    body: the parsed body, if the caller has it (needed only for format_version 1, parsed otherwise).
    """
    if not isinstance(block, dict):
        return _refused("the certificate has no signature block")
    unknown = sorted(set(block) - SIGNATURE_MEMBERS, key=str)
    if unknown:
        return _refused("the signature block has members that are not signed: " + ", ".join(map(str, unknown)))
    if block.get("algorithm") != ALGORITHM:
        return _refused(f"unsupported signature algorithm {block.get('algorithm')!r:.40} (expected {ALGORITHM})")
    try:
        public = Ed25519PublicKey.from_public_bytes(base64.b64decode(block["public_key"], validate=True))
        signature = base64.b64decode(block["value"], validate=True)
    except (KeyError, ValueError, TypeError) as error:
        return _refused(f"the signature block is malformed: {error}")
    kid = key_id(public)
    if block.get("key_id") != kid:
        return _refused("the signature's key_id does not match its public key", kid)
    canonicalisation = block.get("canonicalisation")
    try:
        if canonicalisation == CANONICALISATION:
            signed_at = block.get("signed_at")
            _parse_time(signed_at, "signed_at")
            message = signed_message(body_canonical, block)
        elif canonicalisation == CANONICALISATION_V1:  # format_version 1: the body alone was signed
            if body is None:
                body = json.loads(body_canonical)
            if body.get("format_version") != 1:
                return _refused("the signature is of format_version 1 but the certificate is not", kid)
            signed_at = body.get("issued_at")
            _parse_time(signed_at, "issued_at")
            if block.get("signed_at", signed_at) != signed_at:
                return _refused("signed_at differs from the signed issued_at (format_version 1 did not sign it)",
                                kid)
            message = body_canonical
        else:
            return _refused(f"unknown canonicalisation {canonicalisation!r:.80}", kid)
    except ValueError as error:
        return _refused(f"the signature block is malformed: {error}", kid)
    try:
        public.verify(signature, message)
    except InvalidSignature:
        return _refused("the signature does not match the content: the certificate was altered after signing", kid)
    if trusted_public_keys is None:
        return Verdict(False, True, None, kid, f"signature intact (key {kid}), not checked against trusted keys")
    try:
        trusted = {key.key_id: key for key in map(TrustedKey.of, trusted_public_keys)}
    except (ValueError, TypeError, OSError) as error:
        return Verdict(False, True, False, kid, f"a trusted key could not be read: {error}")
    key = trusted.get(kid)
    if key is None:
        return Verdict(False, True, False, kid, f"signed by an untrusted key {kid}")
    if key.retired_at is not None and _parse_time(signed_at, "signed_at") >= _parse_time(key.retired_at, "retired_at"):
        return Verdict(False, True, False, kid, f"signed at {signed_at} by key {kid}, which was retired at "
                                                f"{key.retired_at}")
    named = f" ({key.label})" if key.label else ""
    return Verdict(True, True, True, kid, f"signature valid, by trusted key {kid}{named}")


def verdict(certificate, trusted_public_keys: Iterable | None = None) -> Verdict:
    """The verdict on a parsed certificate (see parse_certificate for reading a file strictly)."""
    if not isinstance(certificate, dict):
        return _refused("not a certificate: the JSON is not an object")
    try:
        body_canonical = canonical_bytes(certificate)
    except ValueError as error:  # NaN and the like cannot be canonicalised
        return _refused(f"the certificate cannot be canonicalised: {error}")
    body = {key: value for key, value in certificate.items() if key != "signature"}
    return verdict_signed(body_canonical, certificate.get("signature"), trusted_public_keys, body=body)


def verdict_of_file_bytes(data: bytes | str, trusted_public_keys: Iterable | None = None) -> Verdict:
    """The verdict on a certificate file's bytes: read strictly, then checked."""
    try:
        certificate = parse_certificate(data)
    except CertificateFormatError as error:
        return _refused(str(error))
    return verdict(certificate, trusted_public_keys)


def verify(certificate: dict, trusted_public_keys: Iterable | None = None) -> tuple[bool, str]:
    """(ok, reason). ok means: the signature is intact, and (if trusted keys are given) made by one of them.

    trusted_public_keys: TrustedKey, Ed25519 public (or private) keys, PEM text/bytes, paths of PEM files,
    raw or base64 keys. Without it only the integrity is checked, and the reason says so: a decision on
    a file from outside needs trusted keys (the commands refuse to run without any).
    """
    found = verdict(certificate, trusted_public_keys)
    return found.intact and found.trusted is not False, found.reason


def check(certificate: dict, trusted_public_keys: Iterable | None = None) -> tuple[bool, bool | None, str]:
    """(intact, trusted, reason) from one canonicalisation: trusted is None without trusted keys, and
    False for an intact certificate signed by another key (or one that is not intact)."""
    found = verdict(certificate, trusted_public_keys)
    return found.intact, found.trusted, found.reason


def check_signed(signed: bytes, block, trusted_public_keys: Iterable | None = None) -> tuple[bool, bool | None, str]:
    """check() of a body that is already canonical, such as a certificate's body as the database keeps it:
    the server verifies a stored certificate without parsing and re-serialising its 170 kB."""
    found = verdict_signed(signed, block, trusted_public_keys)
    return found.intact, found.trusted, found.reason


def read_certificate_file(path: str | os.PathLike) -> bytes:
    """A file's bytes, refused (CertificateFormatError) unread when larger than a certificate can be."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_CERTIFICATE_BYTES:
            raise CertificateFormatError(f"{path} is {size} bytes; a certificate is at most "
                                         f"{MAX_CERTIFICATE_BYTES} bytes")
        return path.read_bytes()
    except OSError as error:
        raise CertificateFormatError(f"cannot read {path}: {error.strerror or error}") from None


def verify_file(path: str | os.PathLike, trusted_public_keys: Iterable | None = None) -> tuple[bool, str]:
    """verify() of a JSON certificate file, read strictly; a bad file is (False, reason), not an exception."""
    try:
        found = verdict_of_file_bytes(read_certificate_file(path), trusted_public_keys)
    except CertificateFormatError as error:
        return False, str(error)
    return found.intact and found.trusted is not False, found.reason


NO_TRUSTED_KEYS = "no trusted keys: pass --trust LAB.pub.pem"


def main(argv: list[str] | None = None) -> int:
    """Standalone check: exit 0 if valid, 1 if not (or without --trust); one line of reason on stdout."""
    parser = argparse.ArgumentParser(description="Check the Ed25519 signature of a rig JSON certificate "
                                                 "against the laboratory public keys you trust.")
    parser.add_argument("file", help="the certificate JSON file")
    parser.add_argument("--trust", action="append", default=[], metavar="LAB.pub.pem",
                        help="a trusted public key file (repeatable, at least one: the laboratory's published key)")
    args = parser.parse_args(argv)
    if not args.trust:
        print(NO_TRUSTED_KEYS, file=sys.stderr)
        return 1
    try:
        found = verdict_of_file_bytes(read_certificate_file(args.file), args.trust)
    except CertificateFormatError as error:
        found = _refused(str(error))
    print(("VALID: " if found.valid else "INVALID: ") + found.reason)
    return 0 if found.valid else 1


if __name__ == "__main__":
    sys.exit(main())
