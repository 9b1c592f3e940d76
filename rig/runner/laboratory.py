"""The laboratory block of a certificate and the code its numbers start with.

The identity is the database's (rig.store.laboratory: `rig lab set`, or a stations file's [laboratory]).
An installation that never set a code gets one derived from its first signing key's id: "L" and the
first five hex digits, upper case (e.g. L3FA09). Key ids are sha256 digests, so two installations
(each makes its own key) practically never share a code, and so never issue the same number; the
code stays the same when the key is rotated, because it comes from the first key.
"""

from __future__ import annotations

from rig.runner import keyring
from rig.store import keys as key_table
from rig.store.laboratory import laboratory_row

NAME_NOT_SET = "(laboratory name not set)"
ADDRESS_NOT_SET = "(laboratory address not set)"


def derived_code(key_id: str) -> str:
    return "L" + key_id[:5].upper()


def identity(db, key_dir=None) -> dict:
    """{"name", "address", "code", "code_source"} for the next certificate (records the first key if need be)."""
    row = laboratory_row(db) or {}
    code, source = row.get("code"), "set"
    if not code:
        first = key_table.first_own_key(db)
        if first is None:
            keyring.current_signing_key(db, key_dir)
            first = key_table.first_own_key(db)
        code, source = derived_code(first["key_id"]), "derived from the first signing key"
    return {"name": row.get("name") or NAME_NOT_SET, "address": row.get("address") or ADDRESS_NOT_SET,
            "code": code, "code_source": source}


def certificate_block(db, key_dir=None) -> dict:
    """The certificate's "laboratory" member: name, address, code."""
    found = identity(db, key_dir)
    return {"name": found["name"], "address": found["address"], "code": found["code"]}
