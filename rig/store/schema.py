"""The SQL of each schema version: plain tables, views and guard triggers a person can query.

Why plain SQL rather than sqlite-utils' table.create(): foreign keys, CHECK constraints, partial
indexes and the triggers that make history append-only are all part of the schema, and a person
reading this file (or `sqlite-utils schema calibrations.db`) should see every rule in one place.
docs/database.md describes each table and view.

History is never updated in place nor deleted: the journal, the readings, solutions, certificates,
revocations and the audit log refuse UPDATE and DELETE by trigger. A run's state is not a column:
it is the last 'state' event in its journal (view `run_status`).

One run per stand at a time is enforced by `stand_leases`: stand_id is its PRIMARY KEY, so a second
active run on the same stand fails on insert, whatever process or thread tries. A lease is not
history (the journal is): it is deleted when its run reaches a terminal state (trigger
`run_events_release_lease`) or waits for QA's release (awaiting_release). Its run_id is UNIQUE so a run holds one lease.
"""

from __future__ import annotations

from rig.store.run_states import RUN_STATES, STANDLESS_STATES  # the one table of run states
#: The states and terminal states as schema version 1 wrote them into its CHECK and trigger (never edited).
_V1_RUN_STATES = ("queued", "running", "paused", "suspended", "aborted", "failed", "completed")
_V1_TERMINAL_STATES = ("aborted", "failed", "completed")
ROLES = ("operator", "qa", "admin")


def _sql_list(values) -> str:
    return ", ".join(f"'{value}'" for value in values)


def _append_only(table: str) -> str:
    return f"""
CREATE TRIGGER {table}_no_update BEFORE UPDATE ON {table}
BEGIN SELECT RAISE(ABORT, '{table} is append-only history: add a new row instead of updating'); END;
CREATE TRIGGER {table}_no_delete BEFORE DELETE ON {table}
BEGIN SELECT RAISE(ABORT, '{table} is append-only history: rows are never deleted'); END;
"""


SCHEMA_V1 = f"""
CREATE TABLE stands (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    url TEXT,
    probe_url TEXT,
    model TEXT,
    reference_certificate TEXT,
    reference_due_date TEXT,               -- ISO date YYYY-MM-DD: the stand's own calibration is due
    reference_uncertainty_deg REAL NOT NULL DEFAULT 0.05,  -- the stand's attitude accuracy, ± degrees
    traceability TEXT,
    created_at TEXT NOT NULL,
    updated_at TEXT NOT NULL
);

CREATE TABLE probes (
    serial TEXT PRIMARY KEY,
    model TEXT,
    first_seen TEXT NOT NULL
);

CREATE TABLE runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stand_id TEXT NOT NULL REFERENCES stands(id),
    probe_serial TEXT NOT NULL REFERENCES probes(serial),
    sequence_name TEXT NOT NULL,
    sequence_sha256 TEXT NOT NULL,
    model TEXT NOT NULL,
    operator TEXT NOT NULL,
    poses_total INTEGER,
    software_version TEXT NOT NULL,
    created_at TEXT NOT NULL,
    options TEXT NOT NULL DEFAULT '{{}}' CHECK (json_valid(options))
);
CREATE INDEX runs_stand ON runs(stand_id, created_at);
CREATE INDEX runs_probe ON runs(probe_serial, created_at);

CREATE TABLE run_events (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    at TEXT NOT NULL,
    kind TEXT NOT NULL,
    state TEXT CHECK (state IS NULL OR state IN ({_sql_list(_V1_RUN_STATES)})),
    reason TEXT,
    pose_index INTEGER,
    detail TEXT NOT NULL DEFAULT '{{}}' CHECK (json_valid(detail)),
    CHECK (kind <> 'state' OR state IS NOT NULL)
);
CREATE INDEX run_events_run ON run_events(run_id, kind, id);
{_append_only("run_events")}

CREATE TABLE stand_leases (
    stand_id TEXT PRIMARY KEY REFERENCES stands(id),
    run_id INTEGER NOT NULL UNIQUE REFERENCES runs(id),
    acquired_at TEXT NOT NULL
);

CREATE TRIGGER run_events_release_lease AFTER INSERT ON run_events
WHEN NEW.kind = 'state' AND NEW.state IN ({_sql_list(_V1_TERMINAL_STATES)})
BEGIN DELETE FROM stand_leases WHERE run_id = NEW.run_id; END;

CREATE TABLE pose_readings (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    pose_index INTEGER NOT NULL CHECK (pose_index >= 0),
    attempt INTEGER NOT NULL DEFAULT 1 CHECK (attempt >= 1),
    position INTEGER,
    inclination_deg REAL NOT NULL,         -- commanded stand angles
    toolface_deg REAL NOT NULL,
    azimuth_deg REAL,
    stand_inclination_deg REAL,            -- the stand's readback when in position
    stand_toolface_deg REAL,
    stand_azimuth_deg REAL,
    ax REAL NOT NULL, ay REAL NOT NULL, az REAL NOT NULL,            -- mean, in the probe's unit (g)
    ax_std REAL, ay_std REAL, az_std REAL,                           -- sample standard deviation
    bx REAL, by REAL, bz REAL,                                       -- magnetometer mean, if read
    count INTEGER,                         -- samples averaged
    rejected_count INTEGER NOT NULL DEFAULT 0,
    raw_samples TEXT CHECK (raw_samples IS NULL OR json_valid(raw_samples)),
    temperature_c REAL,
    extra TEXT NOT NULL DEFAULT '{{}}' CHECK (json_valid(extra)),
    at TEXT NOT NULL,
    UNIQUE (run_id, pose_index, attempt)
);
{_append_only("pose_readings")}

CREATE TABLE solutions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    model TEXT NOT NULL,
    coefficients TEXT NOT NULL CHECK (json_valid(coefficients)),
    created_at TEXT NOT NULL
);
CREATE INDEX solutions_run ON solutions(run_id, id);
{_append_only("solutions")}

CREATE TABLE certificates (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    number TEXT NOT NULL UNIQUE,
    run_id INTEGER REFERENCES runs(id),
    probe_serial TEXT NOT NULL REFERENCES probes(serial),
    stand_id TEXT REFERENCES stands(id),
    issued_at TEXT NOT NULL,
    result TEXT NOT NULL CHECK (result IN ('pass', 'fail')),
    body TEXT NOT NULL CHECK (json_valid(body)),        -- the signed content, canonical JSON
    signature TEXT NOT NULL CHECK (json_valid(signature)),
    supersedes INTEGER REFERENCES certificates(id),
    reason TEXT,
    CHECK (supersedes IS NULL OR reason IS NOT NULL)
);
CREATE UNIQUE INDEX certificates_supersedes ON certificates(supersedes) WHERE supersedes IS NOT NULL;
CREATE INDEX certificates_probe ON certificates(probe_serial, issued_at);
CREATE INDEX certificates_issued ON certificates(issued_at);
{_append_only("certificates")}

CREATE TABLE revocations (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    certificate_id INTEGER NOT NULL UNIQUE REFERENCES certificates(id),
    at TEXT NOT NULL,
    by TEXT NOT NULL,
    reason TEXT NOT NULL CHECK (length(trim(reason)) > 0)
);
{_append_only("revocations")}

CREATE TABLE users (
    name TEXT PRIMARY KEY,
    role TEXT NOT NULL CHECK (role IN ({_sql_list(ROLES)})),
    password_hash TEXT,
    created_at TEXT NOT NULL,
    disabled INTEGER NOT NULL DEFAULT 0 CHECK (disabled IN (0, 1))
);

CREATE TABLE tokens (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    user TEXT NOT NULL REFERENCES users(name),
    token_hash TEXT NOT NULL UNIQUE,       -- sha256 hex of the token; the token itself is never stored
    label TEXT,
    created_at TEXT NOT NULL,
    revoked_at TEXT
);

CREATE TABLE audit_log (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    at TEXT NOT NULL,
    user TEXT,
    action TEXT NOT NULL,
    target TEXT,
    detail TEXT NOT NULL DEFAULT '{{}}' CHECK (json_valid(detail))
);
CREATE INDEX audit_log_at ON audit_log(at);
{_append_only("audit_log")}

CREATE VIEW run_status AS
SELECT
    r.id AS run_id,
    r.stand_id,
    r.probe_serial,
    r.sequence_name,
    r.model,
    r.operator,
    r.created_at,
    e.state,
    e.reason,
    e.at AS state_at,
    (SELECT COUNT(DISTINCT p.pose_index) FROM pose_readings p WHERE p.run_id = r.id) AS poses_done,
    r.poses_total,
    (SELECT COUNT(*) FROM pose_readings p WHERE p.run_id = r.id) AS readings_total,
    (SELECT l.stand_id FROM stand_leases l WHERE l.run_id = r.id) IS NOT NULL AS holds_stand
FROM runs r
LEFT JOIN run_events e ON e.id = (
    SELECT MAX(x.id) FROM run_events x WHERE x.run_id = r.id AND x.kind = 'state'
);

CREATE VIEW committed_pose_readings AS
SELECT p.* FROM pose_readings p
WHERE p.attempt = (
    SELECT MAX(q.attempt) FROM pose_readings q WHERE q.run_id = p.run_id AND q.pose_index = p.pose_index
);

CREATE VIEW certificate_status AS
SELECT
    c.id,
    c.number,
    c.run_id,
    c.probe_serial,
    c.stand_id,
    c.issued_at,
    c.result,
    c.supersedes,
    c.reason AS supersede_reason,
    n.id AS superseded_by,
    v.at AS revoked_at,
    v.by AS revoked_by,
    v.reason AS revoke_reason,
    CASE WHEN v.id IS NOT NULL THEN 'revoked'
         WHEN n.id IS NOT NULL THEN 'superseded'
         ELSE 'valid' END AS status
FROM certificates c
LEFT JOIN certificates n ON n.supersedes = c.id
LEFT JOIN revocations v ON v.certificate_id = c.id;

CREATE VIEW stand_status AS
SELECT
    s.id AS stand_id,
    s.name,
    s.reference_certificate,
    s.reference_due_date,
    s.reference_due_date IS NOT NULL AND s.reference_due_date < date('now') AS overdue,
    l.run_id AS active_run_id
FROM stands s
LEFT JOIN stand_leases l ON l.stand_id = s.id;
"""


# Version 4: procedures (versioned, append-only), the procedure each run followed, who ran it, and the
# release states: a run of a procedure with release = "qa" ends awaiting_release (the stand is free),
# then completed when QA releases it or rejected when QA rejects it. SQLite cannot change a CHECK in
# place, so run_events is rebuilt with the new state list (rows copied as they are).
SCHEMA_V4 = f"""
CREATE TABLE procedures (
    name TEXT NOT NULL,
    version INTEGER NOT NULL CHECK (version >= 1),
    sha256 TEXT NOT NULL,
    toml TEXT NOT NULL,                   -- the procedure's text, exactly as hashed
    source TEXT NOT NULL,                 -- where it came from: a shipped file's name, or 'api'
    created_by TEXT NOT NULL,
    created_at TEXT NOT NULL,
    PRIMARY KEY (name, version)
);
{_append_only("procedures")}

ALTER TABLE runs ADD COLUMN procedure_name TEXT;
ALTER TABLE runs ADD COLUMN procedure_version INTEGER;
ALTER TABLE runs ADD COLUMN procedure_sha256 TEXT;
ALTER TABLE runs ADD COLUMN procedure_overrides TEXT CHECK (procedure_overrides IS NULL OR json_valid(procedure_overrides));
ALTER TABLE runs ADD COLUMN operator_user TEXT;

DROP VIEW run_status;
DROP TRIGGER run_events_release_lease;
DROP TRIGGER run_events_no_update;
DROP TRIGGER run_events_no_delete;
CREATE TABLE run_events_v4 (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL REFERENCES runs(id),
    at TEXT NOT NULL,
    kind TEXT NOT NULL,
    state TEXT CHECK (state IS NULL OR state IN ({_sql_list(RUN_STATES)})),
    reason TEXT,
    pose_index INTEGER,
    detail TEXT NOT NULL DEFAULT '{{}}' CHECK (json_valid(detail)),
    CHECK (kind <> 'state' OR state IS NOT NULL)
);
INSERT INTO run_events_v4 (id, run_id, at, kind, state, reason, pose_index, detail)
    SELECT id, run_id, at, kind, state, reason, pose_index, detail FROM run_events;
DROP TABLE run_events;
ALTER TABLE run_events_v4 RENAME TO run_events;
CREATE INDEX run_events_run ON run_events(run_id, kind, id);
{_append_only("run_events")}

CREATE TRIGGER run_events_release_lease AFTER INSERT ON run_events
WHEN NEW.kind = 'state' AND NEW.state IN ({_sql_list(STANDLESS_STATES)})
BEGIN DELETE FROM stand_leases WHERE run_id = NEW.run_id; END;

CREATE VIEW run_status AS
SELECT
    r.id AS run_id,
    r.stand_id,
    r.probe_serial,
    r.sequence_name,
    r.model,
    r.operator,
    r.created_at,
    e.state,
    e.reason,
    e.at AS state_at,
    (SELECT COUNT(DISTINCT p.pose_index) FROM pose_readings p WHERE p.run_id = r.id) AS poses_done,
    r.poses_total,
    (SELECT COUNT(*) FROM pose_readings p WHERE p.run_id = r.id) AS readings_total,
    (SELECT l.stand_id FROM stand_leases l WHERE l.run_id = r.id) IS NOT NULL AS holds_stand,
    r.procedure_name,
    r.procedure_version,
    r.operator_user
FROM runs r
LEFT JOIN run_events e ON e.id = (
    SELECT MAX(x.id) FROM run_events x WHERE x.run_id = r.id AND x.kind = 'state'
);
"""
#: Migration 2: the installation's signing keys and the keys it trusts; the laboratory's identity.
SCHEMA_V2_KEYS_AND_LABORATORY = """
CREATE TABLE signing_keys (
    key_id TEXT PRIMARY KEY CHECK (length(key_id) = 64),   -- sha256 hex of the raw Ed25519 public key
    public_key TEXT NOT NULL,                              -- PEM (SubjectPublicKeyInfo); never a private key
    origin TEXT NOT NULL CHECK (origin IN ('own', 'foreign')),
    state TEXT NOT NULL CHECK (state IN ('current', 'retired', 'trusted', 'untrusted')),
    label TEXT,
    created_at TEXT NOT NULL,           -- own: first used to sign; foreign: first trusted
    retired_at TEXT,                    -- own: when it stopped signing; valid for what it signed before
    changed_at TEXT NOT NULL,
    CHECK ((origin = 'own' AND state IN ('current', 'retired', 'untrusted'))
           OR (origin = 'foreign' AND state IN ('trusted', 'untrusted'))),
    CHECK (state <> 'current' OR retired_at IS NULL),
    CHECK (state <> 'retired' OR retired_at IS NOT NULL)
);
CREATE UNIQUE INDEX signing_keys_one_current ON signing_keys(state) WHERE state = 'current';
CREATE TRIGGER signing_keys_no_delete BEFORE DELETE ON signing_keys
BEGIN SELECT RAISE(ABORT, 'signing_keys are kept as a record: untrust a key instead of deleting it'); END;
CREATE TRIGGER signing_keys_fixed BEFORE UPDATE OF key_id, public_key, origin, created_at ON signing_keys
BEGIN SELECT RAISE(ABORT, 'a key''s id, public key, origin and creation time never change'); END;

CREATE TABLE laboratory (
    id INTEGER PRIMARY KEY AUTOINCREMENT,   -- the newest row is the identity; older rows are its history
    name TEXT,
    address TEXT,
    code TEXT CHECK (code IS NULL OR (length(code) BETWEEN 2 AND 10 AND code NOT GLOB '*[^A-Z0-9]*')),
    set_at TEXT NOT NULL,
    set_by TEXT NOT NULL,
    source TEXT NOT NULL
);
""" + _append_only("laboratory")
# Migration 3 (sign-in hardening): the users and tokens tables are rebuilt, because SQLite cannot add
# a primary key or change a foreign key in place.
# - users.id is INTEGER PRIMARY KEY AUTOINCREMENT: an id is never handed out twice, even after the
#   user is deleted, so a token of a deleted user never works for a new user of the same name.
# - tokens.user_id names the user by that id (no foreign key: a token outlives a deleted user as a
#   dead row); tokens.user keeps the name it was made for, for listings. kind is 'session' (the
#   browser cookie) or 'bearer' (a machine token): each is accepted only the way it was made for.
#   expires_at: every token ends; tokens from before this migration get created_at + 365 days, and
#   sessions created_at + 12 h (the server's default session age).
SCHEMA_V3_USERS_TOKENS = f"""
CREATE TABLE users_v3 (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL UNIQUE,
    role TEXT NOT NULL CHECK (role IN ({_sql_list(ROLES)})),
    password_hash TEXT,
    full_name TEXT,
    created_at TEXT NOT NULL,
    disabled INTEGER NOT NULL DEFAULT 0 CHECK (disabled IN (0, 1))
);
INSERT INTO users_v3 (name, role, password_hash, full_name, created_at, disabled)
    SELECT name, role, password_hash, NULL, created_at, disabled FROM users ORDER BY created_at, name;

CREATE TABLE tokens_v3 (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    user_id INTEGER NOT NULL,              -- users.id when made; never reused, so never another user's
    user TEXT NOT NULL,                    -- the user's name when made (for listings)
    kind TEXT NOT NULL CHECK (kind IN ('session', 'bearer')),
    token_hash TEXT NOT NULL UNIQUE,       -- sha256 hex of the token; the token itself is never stored
    label TEXT,
    created_at TEXT NOT NULL,
    expires_at TEXT NOT NULL,
    revoked_at TEXT
);
INSERT INTO tokens_v3 (id, user_id, user, kind, token_hash, label, created_at, expires_at, revoked_at)
    SELECT t.id, u.id, t.user, CASE WHEN t.label = 'browser session' THEN 'session' ELSE 'bearer' END,
           t.token_hash, t.label, t.created_at,
           strftime('%Y-%m-%dT%H:%M:%fZ', t.created_at,
                    CASE WHEN t.label = 'browser session' THEN '+12 hours' ELSE '+365 days' END),
           t.revoked_at
    FROM tokens t JOIN users_v3 u ON u.name = t.user ORDER BY t.id;

DROP TABLE tokens;
DROP TABLE users;
ALTER TABLE users_v3 RENAME TO users;
ALTER TABLE tokens_v3 RENAME TO tokens;
CREATE INDEX tokens_user ON tokens(user_id, kind);
"""
