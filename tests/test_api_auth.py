"""The API's access rules over HTTP, on a live `rig serve`: 401 without credentials, 403 for the
wrong role, success for the right one; sessions, tokens, users, the audit log and sign-in limits."""

from __future__ import annotations

import re
import subprocess

import httpx
import pytest

from tests.api_fixtures import RIG, REPO, ROLES, finished_run, server  # noqa: F401

READ = set(ROLES)
RUN = {"operator", "admin"}
CERTIFY = {"qa", "admin"}
ADMIN = {"admin"}


def endpoint_matrix(run_id: int, certificate_id: int, serial: str):
    """(method, path, json body, roles allowed, whether the allowed call may be repeated here)."""
    c = f"/api/certificates/{certificate_id}"
    return [
        ("GET", "/api/session", None, READ, True),
        ("GET", "/api/stands", None, READ, True),
        ("GET", "/api/stands/status", None, READ, True),
        ("GET", "/api/stands/sim-1", None, READ, True),
        ("GET", "/api/stands/sim-1/status", None, READ, True),
        ("PUT", "/api/stands/sim-2", {"traceability": "checked"}, ADMIN, True),
        ("GET", "/api/sequences", None, READ, True),
        ("GET", "/api/sequences/yan2017-36", None, READ, True),
        ("POST", "/api/runs", {"stand_id": "sim-1", "probe_serial": serial}, RUN, False),
        ("GET", "/api/runs", None, READ, True),
        ("GET", f"/api/runs/{run_id}", None, READ, True),
        ("POST", f"/api/runs/{run_id}/pause", None, RUN, False),
        ("POST", f"/api/runs/{run_id}/resume", None, RUN, False),
        ("POST", f"/api/runs/{run_id}/abort", None, RUN, False),
        ("GET", f"/api/runs/{run_id}/events", None, READ, True),
        ("GET", "/api/probes", None, READ, True),
        ("GET", f"/api/probes/{serial}", None, READ, True),
        ("GET", "/api/certificates", None, READ, True),
        ("GET", c, None, READ, True),
        ("GET", f"{c}/pdf", None, READ, True),
        ("GET", f"{c}/verify", None, READ, True),
        ("GET", f"{c}/coefficients", None, CERTIFY, True),
        ("GET", f"{c}/export", None, CERTIFY, True),
        ("POST", f"{c}/reissue", {"reason": "matrix"}, CERTIFY, False),
        ("POST", f"{c}/revoke", {"reason": "matrix"}, CERTIFY, False),
        ("GET", "/api/users", None, ADMIN, True),
        ("POST", "/api/users", {"name": "matrix", "role": "operator"}, ADMIN, False),
        ("PATCH", "/api/users/qa", {"disabled": False}, ADMIN, True),
        ("GET", "/api/users/qa/tokens", None, ADMIN, True),
        ("POST", "/api/users/qa/tokens", {"label": "matrix"}, ADMIN, False),
        ("DELETE", "/api/tokens/999999", None, ADMIN, False),
        ("GET", "/api/audit", None, CERTIFY, True),
    ]


def test_every_endpoint_by_role(server, finished_run):
    certificate_id = finished_run["certificates"][0]["id"]
    matrix = endpoint_matrix(finished_run["id"], certificate_id, finished_run["probe_serial"])
    for method, path, body, allowed, repeatable in matrix:
        anonymous = server.request(method, path, json=body)
        assert anonymous.status_code == 401, (method, path, anonymous.text)
        assert anonymous.headers.get("www-authenticate") == "Bearer"
        for role in ROLES:
            if role not in allowed:
                denied = server.request(method, path, role, json=body)
                assert denied.status_code == 403, (method, path, role, denied.text)
                assert role in denied.json()["detail"]
            elif repeatable:
                allowed_response = server.request(method, path, role, json=body)
                assert allowed_response.status_code == 200, (method, path, role, allowed_response.text)


def test_openapi_lists_every_route_and_no_write_is_anonymous(server, finished_run):
    schema = server.get("/openapi.json").json()
    ids = {"run_id": finished_run["id"], "certificate_id": finished_run["certificates"][0]["id"],
           "stand_id": "sim-1", "name": "qa", "serial": finished_run["probe_serial"], "token_id": 1}
    open_routes = {("get", "/api/health"), ("post", "/api/session")}
    checked = 0
    for path, operations in schema["paths"].items():
        concrete = re.sub(r"\{(\w+)\}", lambda m: str(ids[m.group(1)]), path)
        for method, operation in operations.items():
            assert "401" in operation["responses"] or (method, path) in open_routes, (method, path)
            if (method, path) in open_routes:
                continue
            response = server.request(method.upper(), concrete, json={})
            assert response.status_code == 401, (method, path, response.status_code)
            checked += 1
    assert checked >= 30
    assert "ErrorBody" in schema["components"]["schemas"]


def test_health_is_anonymous(server):
    health = server.get("/api/health").json()
    assert health["status"] == "ok" and health["stands"] == 2 and health["simulated"] is True


def test_session_cookie_sign_in_and_out(server):
    with httpx.Client(base_url=server.url) as browser:
        response = browser.post("/api/session", json={"name": "operator", "password": server.passwords["operator"]})
        assert response.status_code == 200, response.text
        assert response.json()["role"] == "operator" and response.json()["via"] == "session"
        cookie = response.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie and "rig_session=rig_" in cookie
        assert browser.get("/api/session").json()["name"] == "operator"
        assert browser.get("/api/stands").status_code == 200
        assert browser.get("/api/users").status_code == 403
        session_cookie = browser.cookies["rig_session"]
        assert browser.delete("/api/session").status_code == 204
    # the old cookie is dead server-side, even if a client kept it
    stale = httpx.get(server.url + "/api/session", cookies={"rig_session": session_cookie})
    assert stale.status_code == 401


def test_a_cookie_request_from_another_site_is_refused_and_a_token_is_not(server):
    with httpx.Client(base_url=server.url) as browser:
        signed_in = browser.post("/api/session", json={"name": "operator", "password": server.passwords["operator"]})
        assert signed_in.status_code == 200
        evil = {"Origin": "http://evil.example"}
        abort = browser.post("/api/runs/999999/abort", headers=evil)
        assert abort.status_code == 403 and "another site (http://evil.example)" in abort.json()["detail"]
        assert browser.post("/api/runs/999999/abort", headers={"Sec-Fetch-Site": "cross-site"}).status_code == 403
        assert browser.delete("/api/session", headers=evil).status_code == 403  # not signed out from elsewhere
        assert browser.get("/api/session", headers=evil).status_code == 200  # reading is not changing
        same = {"Origin": server.url}
        assert browser.post("/api/runs/999999/abort", headers=same).status_code == 404  # through to the run
        assert browser.post("/api/session", headers=evil,
                            json={"name": "operator", "password": server.passwords["operator"]}).status_code == 403
        assert browser.delete("/api/session", headers=same).status_code == 204
    token = server.tokens["operator"]  # a token is never sent by a browser on its own: no origin check
    response = httpx.post(server.url + "/api/runs/999999/abort",
                          headers={"Authorization": f"Bearer {token}", "Origin": "http://evil.example"})
    assert response.status_code == 404


def test_wrong_password_is_401_and_failures_are_rate_limited(server):
    wrong = server.post("/api/session", json={"name": "nobody-here", "password": "wrong"})
    assert wrong.status_code == 401 and "wrong" in wrong.json()["detail"]
    statuses = [server.post("/api/session", json={"name": "limited", "password": f"guess{i}"}).status_code
                for i in range(7)]
    assert statuses[:5] == [401] * 5
    assert statuses[5:] == [429, 429]
    limited = server.post("/api/session", json={"name": "limited", "password": "guess"})
    assert int(limited.headers["retry-after"]) > 0 and "try again" in limited.json()["detail"]
    # another name from the same address is not locked out by that
    assert server.post("/api/session", json={"name": "qa", "password": server.passwords["qa"]}).status_code == 200
    failures = server.get("/api/audit?action=session.sign_in_failed&target=limited", "admin").json()
    assert len(failures) == 5


def test_admin_manages_users_and_tokens(server):
    created = server.post("/api/users", "admin", json={"name": "lin.wei", "role": "qa"})
    assert created.status_code == 201, created.text
    password = created.json()["password"]
    assert len(password) >= 12 and created.json()["role"] == "qa"
    assert server.post("/api/users", "admin", json={"name": "lin.wei", "role": "qa"}).status_code == 409
    bad = server.post("/api/users", "admin", json={"name": "x y", "role": "boss"})
    assert bad.status_code == 422 and isinstance(bad.json()["detail"], str)
    signed_in = server.post("/api/session", json={"name": "lin.wei", "password": password})
    assert signed_in.status_code == 200

    token = server.post("/api/users/lin.wei/tokens", "admin", json={"label": "LIMS"}).json()
    assert token["token"].startswith("rig_") and token["label"] == "LIMS"
    headers = {"Authorization": f"Bearer {token['token']}"}
    assert httpx.get(server.url + "/api/audit", headers=headers).status_code == 200
    listed = server.get("/api/users/lin.wei/tokens", "admin").json()
    assert all("token" not in row and "token_hash" not in row for row in listed)
    assert server.request("DELETE", f"/api/tokens/{token['id']}", "admin").status_code == 204
    assert httpx.get(server.url + "/api/audit", headers=headers).status_code == 401
    assert server.request("DELETE", f"/api/tokens/{token['id']}", "admin").status_code == 404

    second = server.post("/api/users/lin.wei/tokens", "admin", json={}).json()["token"]
    disabled = server.request("PATCH", "/api/users/lin.wei", "admin", json={"disabled": True})
    assert disabled.status_code == 200 and disabled.json()["disabled"] is True
    assert httpx.get(server.url + "/api/stands", headers={"Authorization": f"Bearer {second}"}).status_code == 401
    assert server.request("PATCH", "/api/users/admin", "admin", json={"disabled": True}).status_code == 409
    assert server.request("PATCH", "/api/users/ghost", "admin", json={"disabled": True}).status_code == 404

    actions = {entry["action"] for entry in server.get("/api/audit?user=admin&limit=200", "admin").json()}
    assert {"user.add", "token.create", "token.revoke", "user.disable"} <= actions


def test_admin_updates_a_stand_record_with_audit(server):
    response = server.request("PUT", "/api/stands/sim-2", "admin", json={"reference_certificate": "NIM-2026-0042"})
    assert response.status_code == 200 and response.json()["reference_certificate"] == "NIM-2026-0042"
    bad = server.request("PUT", "/api/stands/sim-2", "admin", json={"reference_due_date": "31.12.2027"})
    assert bad.status_code == 422
    assert server.request("PUT", "/api/stands/nope", "admin", json={"name": "x"}).status_code == 404
    entry = server.get("/api/audit?action=stand.update&target=sim-2", "admin").json()[0]
    assert entry["user"] == "admin" and entry["at"].endswith("Z")
    assert entry["detail"]["changes"]["reference_certificate"]["to"] == "NIM-2026-0042"


def test_cli_users_add_generates_a_password_and_tokens_create_prints_it_last(server):
    added = subprocess.run([*RIG, "users", "add", "chen", "--role", "operator", "--db", str(server.db_path)],
                           env=server.env, capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=30,
                           cwd=REPO)
    assert added.returncode == 0, added.stderr
    password = added.stdout.split()[-1]
    assert "shown once" in added.stdout and len(password) >= 12
    assert server.post("/api/session", json={"name": "chen", "password": password}).status_code == 200
    duplicate = server.rig("users", "add", "chen", "--role", "operator", check=False)
    assert duplicate.returncode == 1 and "already exists" in duplicate.stderr

    token = server.rig("tokens", "create", "--user", "chen").stdout.split()[-1]
    me = httpx.get(server.url + "/api/session", headers={"Authorization": f"Bearer {token}"}).json()
    assert me == {"name": "chen", "role": "operator", "full_name": None, "via": "token", "permissions": ["read", "run"]}
    unknown = server.rig("tokens", "create", "--user", "ghost", check=False)
    assert unknown.returncode == 1 and "no user" in unknown.stderr


def test_secrets_are_stored_only_hashed(server):
    import sqlite3
    conn = sqlite3.connect(server.db_path)
    try:
        hashes = [row[0] for row in conn.execute("SELECT password_hash FROM users")]
        token_hashes = [row[0] for row in conn.execute("SELECT token_hash FROM tokens")]
    finally:
        conn.close()
    assert all(h.startswith("scrypt$") for h in hashes)
    assert server.passwords["operator"] not in hashes
    assert server.tokens["operator"] not in token_hashes and all(len(h) == 64 for h in token_hashes)


@pytest.mark.parametrize("header", ["Bearer nonsense", "Bearer rig_x", "Basic abc"])
def test_bad_credentials_are_401(server, header):
    response = httpx.get(server.url + "/api/stands", headers={"Authorization": header})
    assert response.status_code == 401 and isinstance(response.json()["detail"], str)
