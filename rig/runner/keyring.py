"""The installation's keys: the private key in the key folder, the record of every key in the database.

Where keys live (docs/security.md):
- the key folder ($RIG_KEY_DIR, else .rig/ beside the database): signing_key.pem, the one private key
  that signs (PKCS#8, 0600, made at first use), and signing_key.pub.pem, its public half; this module is
  the only one that reads or writes them (rig.certificates.signing signs with a key object, no file);
- table signing_keys: the public key, state (current, retired, trusted, untrusted) and retirement time
  of every key this installation signed with or trusts. Verification reads only the table (plus the
  key folder's key before its first use), so a retired key's private half is not needed and is not
  kept: rotation replaces signing_key.pem, and the old key can never sign again.

Which key signs is decided by both, and they must agree: a key found in the folder that the table does
not know is recorded as current only while the table has no current key (a new installation, or a
database older than the table); otherwise it is refused (another installation's key folder, or a
database moved without its key folder). A key found there that the table says is retired or untrusted
is refused too (an old key file restored from a backup must not sign), except in the one case a
rotation leaves behind when it is interrupted after its commit: then the new key, waiting in
signing_key.next.pem, is the table's current one, and it is moved into place.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from rig.certificates import signing
from rig.errors import ErrorKind, InvalidInput
from rig.store import keys as key_table
from rig.store.connection import db_path_of, resolve_db_path, utc_now, write_transaction
from rig.store.errors import StoreError
from rig.store.users import audit


class SigningKeyRefused(StoreError):
    """The key folder's key is not the database's current key (retired, untrusted, or another's): no signing."""
    error_kind = ErrorKind.REFUSED


KEY_DIR_ENV = "RIG_KEY_DIR"
PRIVATE_KEY_FILE = "signing_key.pem"
PUBLIC_KEY_FILE = "signing_key.pub.pem"
#: Where rotate() puts the new private key until the database has recorded it.
NEXT_KEY_FILE = "signing_key.next.pem"


# ----- the key folder's files --------------------------------------------------------------------------------
def default_key_dir(db_path: str | os.PathLike | None = None) -> Path:
    """$RIG_KEY_DIR, else .rig/ beside the database (db_path), else .rig/ in the working directory."""
    from_env = os.environ.get(KEY_DIR_ENV)
    if from_env:
        return Path(from_env)
    if db_path is not None:
        return Path(db_path).resolve().parent / ".rig"
    return Path.cwd() / ".rig"


def write_private_key(path: Path, key: Ed25519PrivateKey, *, overwrite: bool) -> None:
    """Write key to path (PKCS#8 PEM, 0600) whole or not at all: a temporary file, fsync, then a link that
    never overwrites (the first of two racing processes wins) or, with overwrite, a rename over path."""
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=".signing_key-")  # mkstemp makes it 0600
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(pem)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o600)
        if overwrite:
            os.replace(temporary, path)
        else:
            try:
                os.link(temporary, path)
            except FileExistsError:
                pass
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def load_or_create_key(key_dir: str | os.PathLike | None = None, *, db_path=None) -> Ed25519PrivateKey:
    """The signing key in key_dir, made on first use (safe when two processes start at once)."""
    folder = Path(key_dir) if key_dir is not None else default_key_dir(db_path)
    path = folder / PRIVATE_KEY_FILE
    if not path.exists():
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        write_private_key(path, Ed25519PrivateKey.generate(), overwrite=False)
    if path.stat().st_mode & 0o077:
        raise PermissionError(f"{path} is readable by others; run `chmod 600 {path}` (it is the signing key)")
    key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    if not isinstance(key, Ed25519PrivateKey):
        raise InvalidInput(f"{path} is not an Ed25519 private key; move it away to have a new one made")
    public_path = folder / PUBLIC_KEY_FILE
    if not public_path.exists():
        public_path.write_text(signing.public_key_pem(key))
    return key


# ----- the folder's key and the table's record ------------------------------------------------------------
def key_folder(db=None, key_dir=None) -> Path:
    """key_dir, else $RIG_KEY_DIR, else .rig/ beside the database."""
    if key_dir is not None:
        return Path(key_dir)
    return default_key_dir(db_path_of(db) if db is not None else None)


#: Who the audit log names for what the software does by itself (no person asked for it).
FIRST_USE_ACTOR = "system"


def _check_registered(db, key: Ed25519PrivateKey, folder: Path) -> Ed25519PrivateKey:
    public = key.public_key()
    kid = signing.key_id(public)
    known = key_table.get_key(db, kid)
    if known is not None and known["state"] == "current":  # the common case: a read, no write lock
        return key
    with write_transaction(db):
        row = key_table.get_key(db, kid)
        current = key_table.current_key(db)
        if row is None and current is None:  # first use: this folder's key becomes the installation's
            row = key_table.register_own_key(db, kid, signing.public_key_pem(public))
            # in the same commit: which key signs is a fact QA must find in the log, even the first one
            audit(db, FIRST_USE_ACTOR, "key.register", kid, {
                "origin": "own", "state": "current",
                "reason": "the first certificate of this installation (or of a database from before keys were "
                          "recorded) found this key in the key folder"})
    if row is not None and row["state"] == "current":
        return key
    finished = _finish_rotation(folder, current)
    if finished is not None:
        return finished
    if row is None:
        raise SigningKeyRefused(
            f"the signing key in {folder} (key {kid}) is not this database's signing key (key "
            f"{current['key_id']}); use the key folder that belongs to this database ($RIG_KEY_DIR)")
    raise SigningKeyRefused(
        f"the signing key in {folder} (key {kid}) is {row['state']}"
        + (f" since {row['retired_at']}" if row.get("retired_at") else "")
        + "; it must not sign again. Put the current key file back, or rotate the keys")


def _finish_rotation(folder: Path, current: dict | None) -> Ed25519PrivateKey | None:
    """The new key of a rotation interrupted after its commit, moved into place; None if there is none."""
    waiting = folder / NEXT_KEY_FILE
    try:
        data = waiting.read_bytes() if current is not None else None
    except FileNotFoundError:
        data = None
    if data is None:
        return None
    key = serialization.load_pem_private_key(data, password=None)
    if not isinstance(key, Ed25519PrivateKey) or signing.key_id(key.public_key()) != current["key_id"]:
        return None
    try:
        os.replace(waiting, folder / PRIVATE_KEY_FILE)
    except FileNotFoundError:  # another process finished the same move a moment ago
        pass
    _write_public(folder / PUBLIC_KEY_FILE, signing.public_key_pem(key))
    return key


def current_signing_key(db, key_dir=None) -> Ed25519PrivateKey:
    """The key that signs now: the key folder's (made at first use), recorded as current in the database."""
    folder = key_folder(db, key_dir)
    return _check_registered(db, load_or_create_key(folder), folder)


def still_current(db, key: Ed25519PrivateKey, key_dir=None) -> Ed25519PrivateKey:
    """Inside the issuing transaction: key if it is still the current key, else the key folder's current one
    (a rotation happened since the certificate was prepared)."""
    row = key_table.get_key(db, signing.key_id(key.public_key()))
    if row is not None and row["state"] == "current":
        return key
    return current_signing_key(db, key_dir)


def rotate(db, key_dir=None) -> tuple[dict | None, dict]:
    """A new signing key; the old one is retired now (trusted for what it signed before). (old row, new row).

    Order, so that a crash at any point leaves a state the next use understands: the new private key is
    written to signing_key.next.pem, the database records it as current (retiring the old one) and
    commits, then the file is moved over signing_key.pem, destroying the old private key. A crash before
    the commit leaves the old key current (the next.pem file is ignored and overwritten later); after it,
    the next use finishes the move (_finish_rotation).
    """
    folder = key_folder(db, key_dir)
    with write_transaction(db):
        current_signing_key(db, folder)  # the folder has a key, and it is the recorded current one
        old = key_table.current_key(db)
        key = Ed25519PrivateKey.generate()
        write_private_key(folder / NEXT_KEY_FILE, key, overwrite=True)
        new = key_table.register_own_key(db, signing.key_id(key.public_key()), signing.public_key_pem(key),
                                         utc_now())
    os.replace(folder / NEXT_KEY_FILE, folder / PRIVATE_KEY_FILE)
    _write_public(folder / PUBLIC_KEY_FILE, signing.public_key_pem(key))
    return old, new


def _write_public(path: Path, text: str) -> None:
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=".public-")
    with os.fdopen(fd, "w") as handle:
        handle.write(text)
    os.chmod(temporary, 0o644)
    os.replace(temporary, path)


def trusted_keys(db, key_dir=None) -> list[signing.TrustedKey]:
    """What this installation's verifier trusts: own current and retired keys (a retired one only for what it
    signed before its retirement), the trust store's foreign keys, and the key folder's key while the
    database records no current key (before its first certificate). Never makes a key, never writes."""
    found = {}
    for row in key_table.trusted_key_rows(db):
        retired_at = row["retired_at"] if row["state"] == "retired" else None
        label = row["label"] or ("this installation" if row["origin"] == "own" else "")
        found[row["key_id"]] = signing.TrustedKey.of(row["public_key"].encode("ascii"), retired_at, label)
    folder_key = _folder_public_key(key_folder(db, key_dir)) if key_table.current_key(db) is None else None
    if folder_key is not None:  # not recorded yet: the folder's key before its first certificate
        kid = signing.key_id(folder_key)
        if key_table.get_key(db, kid) is None:
            found[kid] = signing.TrustedKey(kid, folder_key, None, "this installation")
    return list(found.values())


def _folder_public_key(folder: Path):
    path = folder / PRIVATE_KEY_FILE
    try:
        data = path.read_bytes()
    except OSError:  # none yet, or not readable by this user: the recorded keys are what is trusted
        return None
    key = serialization.load_pem_private_key(data, password=None)
    if not isinstance(key, Ed25519PrivateKey):
        raise InvalidInput(f"{path} is not an Ed25519 private key")
    return key.public_key()


def installation_exists(db_path=None, key_dir=None) -> bool:
    """Is there an installation here to take trusted keys from: its database file, or its key folder's key?"""
    path = resolve_db_path(db_path)
    folder = Path(key_dir) if key_dir is not None else default_key_dir(path)
    return path.exists() or (folder / PRIVATE_KEY_FILE).exists()


def folder_trusted_keys(db_path=None, key_dir=None) -> list[signing.TrustedKey]:
    """The key folder's key alone, for an installation whose database file is missing."""
    folder = Path(key_dir) if key_dir is not None else default_key_dir(resolve_db_path(db_path))
    key = _folder_public_key(folder)
    return [] if key is None else [signing.TrustedKey(signing.key_id(key), key, None, "this installation")]
