"""Ed25519 signatures over a canonical JSON form of the certificate; checking needs only this file.

Canonical form: the certificate without its "signature" member, serialised with sorted keys, no
whitespace, ensure_ascii=False, NaN refused, encoded as UTF-8. The signature block carries the
public key, so anyone can check that the content is what the key signed; whether the key is the
laboratory's is a separate question, answered by `trusted_public_keys` (its key id is the sha256 of
the raw 32-byte public key, printed on the certificate and published with the lab's public key).

This module imports nothing from rig on purpose: copy it next to a certificate and
`python signing.py CERT.json [--trust KEY.pub.pem]` checks it without the database or the project.

The private key is made at first use and kept outside the database, in a key folder: $RIG_KEY_DIR,
else `.rig/` beside the database. signing_key.pem (PKCS#8, mode 0600) and signing_key.pub.pem.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Iterable

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

ALGORITHM = "Ed25519"
CANONICALISATION = "json: sorted keys, separators (',', ':'), ensure_ascii false, utf-8, without 'signature'"
KEY_DIR_ENV = "RIG_KEY_DIR"
PRIVATE_KEY_FILE = "signing_key.pem"
PUBLIC_KEY_FILE = "signing_key.pub.pem"


def canonical_bytes(certificate: dict) -> bytes:
    """The bytes that are signed: the certificate minus "signature", canonically serialised."""
    body = {key: value for key, value in certificate.items() if key != "signature"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=False,
                      allow_nan=False).encode("utf-8")


def raw_public_key(key: Ed25519PublicKey) -> bytes:
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def key_id(key: Ed25519PublicKey) -> str:
    """sha256 (hex) of the raw public key: a short name for a key that cannot be faked."""
    return hashlib.sha256(raw_public_key(key)).hexdigest()


def public_key_pem(key: Ed25519PublicKey | Ed25519PrivateKey) -> str:
    if isinstance(key, Ed25519PrivateKey):
        key = key.public_key()
    return key.public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo).decode()


def default_key_dir(db_path: str | os.PathLike | None = None) -> Path:
    """$RIG_KEY_DIR, else .rig/ beside the database (db_path), else .rig/ in the working directory."""
    from_env = os.environ.get(KEY_DIR_ENV)
    if from_env:
        return Path(from_env)
    if db_path is not None:
        return Path(db_path).resolve().parent / ".rig"
    return Path.cwd() / ".rig"


def load_or_create_key(key_dir: str | os.PathLike | None = None, *, db_path=None) -> Ed25519PrivateKey:
    """The signing key in key_dir, made on first use (safe when two processes start at once)."""
    folder = Path(key_dir) if key_dir is not None else default_key_dir(db_path)
    path = folder / PRIVATE_KEY_FILE
    if not path.exists():
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        key = Ed25519PrivateKey.generate()
        pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
        fd, temporary = tempfile.mkstemp(dir=folder, prefix=".signing_key-")  # mkstemp makes it 0600
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(pem)
                handle.flush()
                os.fsync(handle.fileno())
            os.chmod(temporary, 0o600)
            try:
                os.link(temporary, path)  # atomic and never overwrites: the first process wins
            except FileExistsError:
                pass
        finally:
            os.unlink(temporary)
    if path.stat().st_mode & 0o077:
        raise PermissionError(f"{path} is readable by others; run `chmod 600 {path}` (it is the signing key)")
    key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    if not isinstance(key, Ed25519PrivateKey):
        raise ValueError(f"{path} is not an Ed25519 private key; move it away to have a new one made")
    public_path = folder / PUBLIC_KEY_FILE
    if not public_path.exists():
        public_path.write_text(public_key_pem(key))
    return key


def sign(certificate: dict, key: Ed25519PrivateKey, signed_at: str | None = None) -> dict:
    """A copy of the certificate with its "signature" block (any old one replaced)."""
    body = {k: v for k, v in certificate.items() if k != "signature"}
    public = key.public_key()
    signature = key.sign(canonical_bytes(body))
    block = {
        "algorithm": ALGORITHM,
        "key_id": key_id(public),
        "public_key": base64.b64encode(raw_public_key(public)).decode("ascii"),
        "canonicalisation": CANONICALISATION,
        "value": base64.b64encode(signature).decode("ascii"),
    }
    if signed_at is not None:
        block["signed_at"] = signed_at
    return {**body, "signature": block}


def _as_public_key(value) -> Ed25519PublicKey:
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


def verify(certificate: dict, trusted_public_keys: Iterable | None = None) -> tuple[bool, str]:
    """(ok, reason). ok means: the signature is intact, and (if trusted keys are given) made by one of them.

    trusted_public_keys: Ed25519 public (or private) keys, PEM text/bytes, paths of PEM files, raw or
    base64 keys. Without it only the integrity is checked, and the reason says so.
    """
    intact, trusted, reason = check(certificate, trusted_public_keys)
    return intact and trusted is not False, reason


def check(certificate: dict, trusted_public_keys: Iterable | None = None) -> tuple[bool, bool | None, str]:
    """(intact, trusted, reason) from one canonicalisation: trusted is None without trusted keys, and
    False for an intact certificate signed by another key (or one that is not intact)."""
    if not isinstance(certificate, dict):
        return False, False, "not a certificate: the JSON is not an object"
    try:
        signed = canonical_bytes(certificate)
    except ValueError as error:  # NaN and the like cannot be canonicalised
        return False, False, f"the certificate cannot be canonicalised: {error}"
    return check_signed(signed, certificate.get("signature"), trusted_public_keys)


def check_signed(signed: bytes, block, trusted_public_keys: Iterable | None = None) -> tuple[bool, bool | None, str]:
    """check() of bytes that are already canonical, such as a certificate's body as the database keeps it:
    the server verifies a stored certificate without parsing and re-serialising its 170 kB."""
    if not isinstance(block, dict):
        return False, False, "the certificate has no signature block"
    if block.get("algorithm") != ALGORITHM:
        return False, False, f"unsupported signature algorithm {block.get('algorithm')!r} (expected {ALGORITHM})"
    try:
        public = Ed25519PublicKey.from_public_bytes(base64.b64decode(block["public_key"], validate=True))
        signature = base64.b64decode(block["value"], validate=True)
    except (KeyError, ValueError, TypeError) as error:
        return False, False, f"the signature block is malformed: {error}"
    if block.get("key_id") != key_id(public):
        return False, False, "the signature's key_id does not match its public key"
    try:
        public.verify(signature, signed)
    except InvalidSignature:
        return False, False, "the signature does not match the content: the certificate was altered after signing"
    if trusted_public_keys is None:
        return True, None, (f"signature valid (key {block['key_id'][:16]}…, "
                            "not checked against a list of trusted keys)")
    try:
        trusted = {key_id(_as_public_key(key)) for key in trusted_public_keys}
    except (ValueError, TypeError) as error:
        return True, False, f"a trusted key could not be read: {error}"
    if block["key_id"] not in trusted:
        return True, False, f"the signature is intact but key {block['key_id'][:16]}… is not one of the trusted keys"
    return True, True, f"signature valid, by trusted key {block['key_id'][:16]}…"


def verify_file(path: str | os.PathLike, trusted_public_keys: Iterable | None = None) -> tuple[bool, str]:
    """verify() of a JSON certificate file; a file that is not JSON is (False, reason), not an exception."""
    try:
        certificate = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        return False, f"cannot read {path} as JSON: {error}"
    return verify(certificate, trusted_public_keys)


def main(argv: list[str] | None = None) -> int:
    """Standalone check: exit 0 if valid, 1 if not; one line of reason on stdout."""
    parser = argparse.ArgumentParser(description="Check the Ed25519 signature of a rig JSON certificate.")
    parser.add_argument("file", help="the certificate JSON file")
    parser.add_argument("--trust", action="append", metavar="PUBLIC_KEY_PEM",
                        help="a trusted public key file (repeatable); without it only integrity is checked")
    args = parser.parse_args(argv)
    ok, reason = verify_file(args.file, args.trust)
    print(("VALID: " if ok else "INVALID: ") + reason)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
