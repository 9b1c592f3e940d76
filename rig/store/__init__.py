"""The calibration database: SQLite through sqlite-utils, plain tables and views (docs/database.md).

Open one connection per thread with `open_db()` (cheap; a Database is bound to its thread) and
close it when done. Every write function commits by itself, or joins the caller's
`write_transaction(db)` (so several calls can be made atomic together).
"""

from rig.store.backup import backup
from rig.store.certificates import (certificate_document, certificate_history, chain_numbers, find_certificates,
                                    get_certificate, latest_solution, next_certificate_number, stored_certificate,
                                    revoke_certificate, store_certificate, store_solution)
from rig.store.connection import open_db, resolve_db_path, utc_now, write_transaction
from rig.store.errors import (CertificateConflict, DuplicateReading, NotFound, RunFinished, SchemaTooNew,
                              StandBusy, StandCalibrationOverdue, StoreError)
from rig.store.migrations import LATEST_VERSION, MIGRATIONS, migrate, schema_version
from rig.store.runs import (all_readings, append_event, attempts_by_pose, committed_readings, committed_values,
                            create_run, get_run, list_runs, next_pose_index, record_reading,
                            run_events, run_state, superseded_values, unfinished_runs)
from rig.store.run_states import (ACTIVE_STATES, NEXT_STATES, OPERATIONS, RUN_STATES, STANDLESS_STATES,
                                  TERMINAL_STATES, InvalidTransition, allows, check_operation)
from rig.store.schema import ROLES
from rig.store.stands import (ensure_probe, get_probe, get_stand, last_runs, list_probes, list_stands,
                              stand_references, upsert_stand)
from rig.store.users import (BEARER, DEFAULT_TOKEN_DAYS, MIN_PASSWORD_LENGTH, SESSION, add_user, audit,
                             audit_entries, check_password_rule, clean_full_name, count_users, create_token,
                             delete_user, get_user, list_tokens, list_users, revoke_token, set_disabled,
                             set_full_name, set_password, user_for_token, verify_password)

__all__ = [name for name in dir() if not name.startswith("_")]
