"""The installation's keys: the private key in the key folder, the record of every key in the database.

Where keys live (docs/security.md):
- the key folder ($RIG_KEY_DIR, else .rig/ beside the database): signing_key.pem, the one private key
  that signs (0600), and signing_key.pub.pem, its public half;
- table signing_keys: the public key, state (current, retired, trusted, untrusted) and retirement time
  of every key this installation signed with or trusts. Verification reads only the table (plus the
  key folder's key before its first use), so a retired key's private half is not needed and is not
  kept: rotation replaces signing_key.pem, and the old key can never sign again.

The key folder is the truth of which key signs: a key found there that the table does not know is
recorded as current (its first use, or a rotation whose database step was interrupted), retiring the
previous one. A key found there that the table says is retired or untrusted is refused: an old key
file restored from a backup must not sign.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig.certificates import signing
from rig.store import keys as key_table
from rig.store.connection import db_path_of, resolve_db_path, utc_now, write_transaction
from rig.store.errors import StoreError


class SigningKeyRefused(StoreError):
    """The key folder holds a key this installation retired or untrusted: it must not sign."""


def key_folder(db=None, key_dir=None) -> Path:
    """key_dir, else $RIG_KEY_DIR, else .rig/ beside the database."""
    if key_dir is not None:
        return Path(key_dir)
    return signing.default_key_dir(db_path_of(db) if db is not None else None)


def _check_registered(db, key: Ed25519PrivateKey, folder: Path) -> Ed25519PrivateKey:
    public = key.public_key()
    row = key_table.register_own_key(db, signing.key_id(public), signing.public_key_pem(public))
    if row["state"] != "current":
        raise SigningKeyRefused(
            f"the signing key in {folder} (key {row['key_id']}) is {row['state']}"
            + (f" since {row['retired_at']}" if row.get("retired_at") else "")
            + "; it must not sign again. Put the current key file back, or rotate the keys")
    return key


def current_signing_key(db, key_dir=None) -> Ed25519PrivateKey:
    """The key that signs now: the key folder's (made at first use), recorded as current in the database."""
    folder = key_folder(db, key_dir)
    return _check_registered(db, signing.load_or_create_key(folder), folder)


def still_current(db, key: Ed25519PrivateKey, key_dir=None) -> Ed25519PrivateKey:
    """Inside the issuing transaction: key if it is still the current key, else the key folder's current one
    (a rotation happened since the certificate was prepared)."""
    row = key_table.get_key(db, signing.key_id(key.public_key()))
    if row is not None and row["state"] == "current":
        return key
    return current_signing_key(db, key_dir)


def rotate(db, key_dir=None) -> tuple[dict | None, dict]:
    """A new signing key; the old one is retired now (trusted for what it signed before). (old row, new row).

    The new private key is written beside the old one and moved over it inside the database transaction
    that records it; if the process dies between the two, the next use of the key folder records the
    new key then (see the module's docstring), so the file and the table never disagree for long.
    """
    folder = key_folder(db, key_dir)
    current_signing_key(db, folder)  # the folder has a key, and it is the recorded current one
    old = key_table.current_key(db)
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd, temporary = tempfile.mkstemp(dir=folder, prefix=".signing_key-")  # mkstemp makes it 0600
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(pem)
            handle.flush()
            os.fsync(handle.fileno())
        with write_transaction(db):
            new = key_table.register_own_key(db, signing.key_id(key.public_key()),
                                             signing.public_key_pem(key), utc_now())
            os.replace(temporary, folder / signing.PRIVATE_KEY_FILE)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    _write_public(folder / signing.PUBLIC_KEY_FILE, signing.public_key_pem(key))
    return old, new


def _write_public(path: Path, text: str) -> None:
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=".public-")
    with os.fdopen(fd, "w") as handle:
        handle.write(text)
    os.chmod(temporary, 0o644)
    os.replace(temporary, path)


def trusted_keys(db, key_dir=None) -> list[signing.TrustedKey]:
    """What this installation's verifier trusts: own current and retired keys (a retired one only for what it
    signed before its retirement), the trust store's foreign keys, and the key folder's key if not yet
    recorded. Never makes a key, never writes."""
    found = {}
    for row in key_table.trusted_key_rows(db):
        retired_at = row["retired_at"] if row["state"] == "retired" else None
        label = row["label"] or ("this installation" if row["origin"] == "own" else "")
        found[row["key_id"]] = signing.TrustedKey.of(row["public_key"].encode("ascii"), retired_at, label)
    folder_key = _folder_public_key(key_folder(db, key_dir))
    if folder_key is not None:
        kid = signing.key_id(folder_key)
        if key_table.get_key(db, kid) is None:  # not recorded yet: the folder's key before its first certificate
            found[kid] = signing.TrustedKey(kid, folder_key, None, "this installation")
    return list(found.values())


def _folder_public_key(folder: Path):
    path = folder / signing.PRIVATE_KEY_FILE
    try:
        data = path.read_bytes()
    except OSError:  # none yet, or not readable by this user: the recorded keys are what is trusted
        return None
    key = serialization.load_pem_private_key(data, password=None)
    if not isinstance(key, Ed25519PrivateKey):
        raise ValueError(f"{path} is not an Ed25519 private key")
    return key.public_key()


def installation_exists(db_path=None, key_dir=None) -> bool:
    """Is there an installation here to take trusted keys from: its database file, or its key folder's key?"""
    path = resolve_db_path(db_path)
    folder = Path(key_dir) if key_dir is not None else signing.default_key_dir(path)
    return path.exists() or (folder / signing.PRIVATE_KEY_FILE).exists()


def folder_trusted_keys(db_path=None, key_dir=None) -> list[signing.TrustedKey]:
    """The key folder's key alone, for an installation whose database file is missing."""
    folder = Path(key_dir) if key_dir is not None else signing.default_key_dir(resolve_db_path(db_path))
    key = _folder_public_key(folder)
    return [] if key is None else [signing.TrustedKey(signing.key_id(key), key, None, "this installation")]
