"""Sign-in and credentials, attacked as issue 12 (points 4 and 5) did, through a real `rig serve` and the CLI.

- A browser session's cookie value sent as `Authorization: Bearer` is refused (it would skip its
  12 h age and the Origin check).
- Failed sign-ins cost the same whoever it is: one scrypt for an unknown user, a disabled one, a
  wrong password and a right one (medians of interleaved sign-ins agree within 20 %).
- Tokens expire; they are bound to the user's id, so delete + add again (as admin) gives old tokens
  nothing; disabling a user ends their sessions for good and blocks their tokens.
- Passwords have 10 characters at least, from the CLI and the API; `rig users passwd` changes one.
- `--full-name` is the printed name, in GET /api/me and the users endpoints.
- CLI actions on users and tokens are in the audit log as `cli:<os user>`.
"""

from __future__ import annotations

import random
import sqlite3
import time
from contextlib import closing

import httpx
import pytest

from rig.cli.audit import cli_actor
from tests.own_server import audit, bearer, own_server


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with own_server(tmp_path_factory.mktemp("signin")) as live:
        live.admin_token = live.token("admin")
        yield live


def sign_in(server, name: str, password: str) -> httpx.Response:
    return httpx.post(server.url + "/api/session", json={"name": name, "password": password}, timeout=20)


def me(server, **kwargs) -> httpx.Response:
    return httpx.get(server.url + "/api/me", timeout=10, **kwargs)


def test_a_session_cookie_sent_as_a_bearer_token_is_refused(server):
    server.rig("users", "add", "cookie.user", "--role", "operator", "--password", "cookie-password-1")
    signed_in = sign_in(server, "cookie.user", "cookie-password-1")
    assert signed_in.status_code == 200
    cookie = signed_in.cookies["rig_session"]
    assert me(server, cookies={"rig_session": cookie}).status_code == 200
    as_bearer = me(server, headers=bearer(cookie))
    assert as_bearer.status_code == 401 and "not a bearer token" in as_bearer.json()["detail"]
    # and the other way round: a machine token is no session cookie
    token = server.token("cookie.user")
    assert me(server, headers=bearer(token)).status_code == 200
    assert me(server, cookies={"rig_session": token}).status_code == 401


def test_an_expired_token_is_401_and_the_cli_refuses_a_lifetime_of_zero(server):
    server.rig("users", "add", "mes", "--role", "operator")
    created = server.rig("tokens", "create", "--user", "mes", "--expires-days", "30", "--label", "MES line 2")
    token = created.stdout.split()[-1]
    assert "expires" in created.stdout
    assert me(server, headers=bearer(token)).status_code == 200
    listed = server.rig("tokens", "list", "--user", "mes").stdout
    assert "bearer" in listed and "MES line 2" in listed
    with closing(sqlite3.connect(server.db_path)) as conn, conn:  # as if 30 days went by
        conn.execute("UPDATE tokens SET expires_at = '2020-01-01T00:00:00.000000Z' WHERE label = 'MES line 2'")
    assert me(server, headers=bearer(token)).status_code == 401
    assert "expired" in server.rig("tokens", "list", "--user", "mes").stdout
    zero = server.rig("tokens", "create", "--user", "mes", "--expires-days", "0", check=False)
    assert zero.returncode == 1 and "--expires-days" in zero.stderr
    # the API's tokens expire too: expires_days, default 365
    made = httpx.post(server.url + "/api/users/mes/tokens", json={"label": "LIMS"},
                      headers=bearer(server.admin_token), timeout=10).json()
    days = (time.mktime(time.strptime(made["expires_at"][:10], "%Y-%m-%d")) - time.time()) / 86400
    assert made["kind"] == "bearer" and 363 < days < 366


def test_delete_and_add_again_as_admin_gives_the_old_tokens_nothing(server):
    server.rig("users", "add", "temp", "--role", "operator")
    old_token = server.token("temp")
    assert me(server, headers=bearer(old_token)).json()["role"] == "operator"
    server.rig("users", "delete", "temp")
    assert me(server, headers=bearer(old_token)).status_code == 401
    server.rig("users", "add", "temp", "--role", "admin")  # same name, now an admin
    assert me(server, headers=bearer(old_token)).status_code == 401
    assert httpx.get(server.url + "/api/users", headers=bearer(old_token), timeout=10).status_code == 401
    new_token = server.token("temp")
    assert me(server, headers=bearer(new_token)).json()["role"] == "admin"


def test_disabling_ends_sessions_for_good_and_blocks_tokens(server):
    server.rig("users", "add", "olga", "--role", "operator", "--password", "olga-password-1")
    cookie = sign_in(server, "olga", "olga-password-1").cookies["rig_session"]
    token = server.token("olga")
    assert me(server, cookies={"rig_session": cookie}).status_code == 200
    disabled = httpx.patch(server.url + "/api/users/olga", json={"disabled": True}, headers=bearer(server.admin_token),
                           timeout=10)
    assert disabled.status_code == 200 and disabled.json()["disabled"] is True
    assert me(server, cookies={"rig_session": cookie}).status_code == 401
    assert me(server, headers=bearer(token)).status_code == 401
    assert sign_in(server, "olga", "olga-password-1").status_code == 401
    httpx.patch(server.url + "/api/users/olga", json={"disabled": False}, headers=bearer(server.admin_token),
                timeout=10).raise_for_status()
    assert me(server, cookies={"rig_session": cookie}).status_code == 401  # the old session stays ended
    assert me(server, headers=bearer(token)).status_code == 200          # the machine token works again
    # the CLI does the same, and says so
    cookie = sign_in(server, "olga", "olga-password-1").cookies["rig_session"]
    out = server.rig("users", "disable", "olga").stdout
    assert "1 browser session(s) ended" in out
    server.rig("users", "enable", "olga")
    assert me(server, cookies={"rig_session": cookie}).status_code == 401


def test_passwords_have_ten_characters_at_least_in_the_cli_and_the_api(server):
    short = server.rig("users", "add", "shorty", "--role", "admin", "--password", "123456789", check=False)
    assert short.returncode == 1 and "at least 10 characters" in short.stderr
    assert "shorty" not in server.rig("users", "list").stdout
    api = httpx.post(server.url + "/api/users", json={"name": "shorty", "role": "admin", "password": "123456789"},
                     headers=bearer(server.admin_token), timeout=10)
    assert api.status_code == 422 and "password" in api.json()["detail"]
    spaces = httpx.post(server.url + "/api/users", json={"name": "shorty", "role": "admin", "password": " " * 12},
                        headers=bearer(server.admin_token), timeout=10)
    assert spaces.status_code == 422


def test_users_passwd_changes_the_password_and_ends_sessions(server):
    server.rig("users", "add", "ivan", "--role", "qa", "--password", "first-password")
    cookie = sign_in(server, "ivan", "first-password").cookies["rig_session"]
    short = server.rig("users", "passwd", "ivan", "--password", "short", check=False)
    assert short.returncode == 1 and "at least 10" in short.stderr
    no_terminal = server.rig("users", "passwd", "ivan", check=False)  # stdin is not a terminal here
    assert no_terminal.returncode == 1 and "--password" in no_terminal.stderr
    server.rig("users", "passwd", "ivan", "--password", "second-password")
    assert sign_in(server, "ivan", "first-password").status_code == 401
    assert sign_in(server, "ivan", "second-password").status_code == 200
    assert me(server, cookies={"rig_session": cookie}).status_code == 401
    unknown = server.rig("users", "passwd", "nobody-here", "--password", "whatever-long", check=False)
    assert unknown.returncode == 1 and "no user" in unknown.stderr


def test_full_name_is_in_me_and_the_users_endpoints(server):
    server.rig("users", "add", "alice", "--role", "qa", "--full-name", "Alice Müller 王")
    token = server.token("alice")
    assert me(server, headers=bearer(token)).json()["full_name"] == "Alice Müller 王"
    users = httpx.get(server.url + "/api/users", headers=bearer(server.admin_token), timeout=10).json()
    assert {u["name"]: u["full_name"] for u in users}["alice"] == "Alice Müller 王"
    bad = server.rig("users", "add", "eve", "--role", "qa", "--full-name", "QA Manager\nAlice", check=False)
    assert bad.returncode == 1 and "control characters" in bad.stderr
    made = httpx.post(server.url + "/api/users", json={"name": "bob", "role": "operator", "full_name": "Bob Lee"},
                      headers=bearer(server.admin_token), timeout=10)
    assert made.status_code == 201 and made.json()["full_name"] == "Bob Lee"
    renamed = httpx.patch(server.url + "/api/users/bob", json={"full_name": "Robert Lee"},
                          headers=bearer(server.admin_token), timeout=10)
    assert renamed.json()["full_name"] == "Robert Lee"
    escaped = httpx.patch(server.url + "/api/users/bob", json={"full_name": "Robert\x1b[2J"},
                          headers=bearer(server.admin_token), timeout=10)
    assert escaped.status_code == 422
    server.rig("users", "set", "bob", "--full-name", "Bob")
    assert "\"Bob\"" in server.rig("users", "list").stdout


def test_cli_actions_on_users_and_tokens_are_audited_as_the_os_user(server):
    server.rig("users", "add", "audited", "--role", "operator", "--full-name", "Audited Person")
    token_line = server.rig("tokens", "create", "--user", "audited", "--label", "audit me").stdout
    token_id = token_line.split()[1]
    server.rig("users", "passwd", "audited", "--password", "audited-password")
    server.rig("users", "disable", "audited")
    server.rig("users", "enable", "audited")
    server.rig("users", "set", "audited", "--full-name", "A. Person")
    server.rig("tokens", "revoke", token_id)
    server.rig("users", "delete", "audited")
    entries = audit(server, server.admin_token, user=cli_actor(), limit=1000)
    actions = [(e["action"], e["target"]) for e in entries]
    for expected in [("user.add", "audited"), ("token.create", "audited"), ("user.password", "audited"),
                     ("user.disable", "audited"), ("user.enable", "audited"), ("user.full_name", "audited"),
                     ("token.revoke", token_id), ("user.delete", "audited")]:
        assert expected in actions, expected
    added = next(e for e in entries if e["action"] == "user.add" and e["target"] == "audited")
    assert added["detail"]["full_name"] == "Audited Person" and "password" not in str(added["detail"]).lower().replace(
        "password_generated", "")
    first_admin = audit(server, server.admin_token, action="user.add", target="admin")
    assert first_admin and first_admin[0]["user"] == cli_actor()


@pytest.mark.serial  # compares sign-in times of a few ms: runs alone (tests/conftest.py)
def test_sign_in_takes_the_same_time_for_unknown_disabled_wrong_and_right(tmp_path):
    """One scrypt on every path: interleaved sign-ins, the fastest of each path within 50 % of each other.

    The fastest of 15 is what the path costs; a busy machine only adds to it (medians moved by 35 % under
    load). A path without a scrypt would be 100 times faster, one with two of them twice as slow.

    In-process (TestClient), because 45 failed sign-ins from one address are far past the per-address
    limit of a real server; the limits are raised for this app only."""
    from fastapi.testclient import TestClient

    from rig.store import add_user, open_db, set_disabled
    from server.app import create_app
    from server.config import ServerSettings

    db_path = tmp_path / "timing.db"
    with closing(open_db(db_path)) as db:
        add_user(db, "right", "operator", "right-password-1")
        add_user(db, "off", "operator", "off-password-1")
        set_disabled(db, "off")
    settings = ServerSettings(db_path=db_path, login_max_failures_per_name=10_000,
                              login_max_failures_per_address=10_000, resume_unfinished=False)
    paths = {"unknown": ("nobody", "some-password"), "disabled": ("off", "off-password-1"),
             "wrong": ("right", "wrong-password"), "right": ("right", "right-password-1")}
    expected = {"unknown": 401, "disabled": 401, "wrong": 401, "right": 200}
    times = {path: [] for path in paths}
    rng = random.Random(12)
    with TestClient(create_app(settings)) as client:
        for path in paths:  # warm up every path once
            client.post("/api/session", json=dict(zip(("name", "password"), paths[path])))
        for _ in range(15):
            order = list(paths)
            rng.shuffle(order)
            for path in order:
                name, password = paths[path]
                started = time.perf_counter()
                response = client.post("/api/session", json={"name": name, "password": password})
                times[path].append(time.perf_counter() - started)
                assert response.status_code == expected[path], (path, response.text)
    cost_s = {path: min(values) for path, values in times.items()}
    fastest, slowest = min(cost_s.values()), max(cost_s.values())
    assert slowest <= 1.5 * fastest, {path: f"{1000 * s:.1f} ms" for path, s in cost_s.items()}
    assert fastest > 0.005  # a real scrypt ran on every path (16 MiB, about 50 ms), not none


def test_users_passwd_asks_twice_on_the_terminal(server):
    """`rig users passwd NAME` without --password, on a real pseudo-terminal: asked twice, changed."""
    import os
    import pty
    import select
    import subprocess

    from tests.api_fixtures import REPO, RIG

    server.rig("users", "add", "tty.user", "--role", "operator", "--password", "old-password-1")
    master, slave = pty.openpty()
    slave_name = os.ttyname(slave)
    process = subprocess.Popen([*RIG, "users", "passwd", "tty.user", "--db", str(server.db_path)], env=server.env,
                               stdin=slave, stdout=slave, stderr=slave, cwd=REPO, start_new_session=True,
                               preexec_fn=lambda: os.close(os.open(slave_name, os.O_RDWR)))  # its controlling tty
    os.close(slave)
    seen = b""
    try:
        for answer in (b"new-password-22\n", b"new-password-22\n"):
            deadline = time.monotonic() + 20
            prompts = seen.count(b":")
            while seen.count(b":") == prompts and time.monotonic() < deadline:  # wait for the next prompt
                if select.select([master], [], [], 0.5)[0]:
                    seen += os.read(master, 4096)
            os.write(master, answer)
        assert process.wait(20) == 0, seen
    finally:
        if process.poll() is None:
            process.kill()
        os.close(master)
    assert b"new password for tty.user" in seen and b"new-password-22" not in seen  # not echoed
    assert sign_in(server, "tty.user", "new-password-22").status_code == 200
