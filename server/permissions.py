"""Who may do what: roles mapped to permissions, in one table a reviewer can read at a glance.

operator: read everything a line needs, start and steer runs. qa: read all (audit log too), reissue,
revoke and export certificates, read the audit log, add procedure versions, release or reject runs that
await release (never a run they started themselves). admin: everything, plus stands and users. A machine's bearer token
has the role of the user it was made for.
"""

from __future__ import annotations

READ = "read"            # stands, sequences, runs, probes, certificates (JSON, PDF), verify
RUN = "run"              # start, pause, resume, abort runs
CERTIFY = "certify"      # reissue, revoke
EXPORT = "export"        # coefficient file, JSON export download
AUDIT = "audit"          # read the audit log
ADMIN = "admin"          # stands' records, users, tokens
PROCEDURES = "procedures"  # add a procedure version (QA owns what is measured and how it is judged)
RELEASE = "release"      # release or reject a run awaiting QA's release (never one's own run)

ROLE_PERMISSIONS: dict[str, frozenset[str]] = {
    "operator": frozenset({READ, RUN}),
    "qa": frozenset({READ, CERTIFY, EXPORT, AUDIT, PROCEDURES, RELEASE}),
    "admin": frozenset({READ, RUN, CERTIFY, EXPORT, AUDIT, ADMIN, PROCEDURES, RELEASE}),
}


def permissions_of(role: str) -> frozenset[str]:
    return ROLE_PERMISSIONS.get(role, frozenset())


def roles_with(permission: str) -> list[str]:
    return [role for role, granted in ROLE_PERMISSIONS.items() if permission in granted]
