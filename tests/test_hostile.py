"""Hostile input through the web server: schemathesis with a token of each role (no 5xx, no role escape),
path traversal on the static files and every path parameter, oversized bodies, sign-in limits, and a
certificate altered by one byte.

Its own `rig serve --simulate 1` (schemathesis aborts runs, revokes and reissues certificates with the
ids it makes up). Role escape is checked against docs/api.md itself: its endpoint table gives each
route's permission and its role table gives each role's permissions, and every 2xx answer a role gets
must be for a route that role may use. Bounded: a few examples per operation, derandomised (a fixed
seed), per-request timeouts.
"""

from __future__ import annotations

import json
import re
import socket
import sys
from pathlib import Path

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings

from rig.certificates import signing

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import line_load  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(150)
ROLES = ("operator", "qa", "admin")
EXAMPLES = 4


# ----- docs/api.md as the rule book ------------------------------------------------------------------------
def documented_rules() -> tuple[dict[tuple[str, str], str], dict[str, set[str]]]:
    """({(METHOD, normalised path): permission}, {role: permissions}) from docs/api.md's tables."""
    text = (REPO / "docs" / "api.md").read_text()
    roles = {"operator": set(), "qa": set(), "admin": set()}
    for name, op, qa, admin in re.findall(r"^\| (\w+)\s*\| ([✓ ]) \| ([✓ ]) \| ([✓ ]) \|", text, re.M):
        for role, mark in zip(ROLES, (op, qa, admin)):
            if mark == "✓":
                roles[role].add(name)
    routes = {}
    for method, path, permission in re.findall(r"^\| (GET|POST|PUT|PATCH|DELETE) \| (\S[^|]*?) \| ([^|]+?) \|",
                                               text, re.M):
        path = re.sub(r"\[?\?.*$", "", path.strip())  # query strings: not part of the route
        base, *more = [p.strip() for p in path.split("·")]
        paths = [base] + [base.rsplit("/", 1)[0] + extra for extra in more]
        for p in paths:
            routes[(method, normalise(p))] = permission.strip()
    return routes, roles


def normalise(path: str) -> str:
    return re.sub(r"\{[^}]*\}", "{}", path.rstrip("/"))


def allowed(routes, roles, role: str, method: str, path: str) -> bool:
    permission = routes.get((method.upper(), normalise(path)))
    assert permission is not None, f"{method} {path} is not in docs/api.md's endpoint table"
    return permission in ("—", "any") or permission in roles[role]


def test_the_rule_book_is_read_from_the_docs():
    routes, roles = documented_rules()
    assert roles["operator"] == {"read", "run"} and "admin" in roles["admin"] and "run" not in roles["qa"]
    assert routes[("POST", "/api/runs/{}/abort")] == "run"
    assert routes[("GET", "/api/certificates/{}/export")] == "export"
    assert routes[("DELETE", "/api/tokens/{}")] == "admin"


# ----- the server ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile")
    server = line_load.start_server(tmp, 1, 50, "modbus_tcp", seed=3)
    try:
        server.tokens = line_load.make_tokens(server)
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.tokens['operator']}"},
                          timeout=20) as client:
            serial = client.get("/api/stands/status").json()[0]["probe_serial_hint"]
            run_id = client.post("/api/runs", json={"stand_id": "sim-1", "probe_serial": serial}).json()["id"]
            for _ in range(300):
                run = client.get(f"/api/runs/{run_id}").json()
                if run["state"] in ("completed", "failed", "aborted"):
                    break
                import time
                time.sleep(0.1)
            assert run["state"] == "completed", run
            server.certificate_id = run["certificates"][0]["id"]
            server.serial = serial
        yield server
    finally:
        server.stop()


def server_errors(server) -> list[str]:
    log = "".join(server.output)
    return [block[-3000:] for block in log.split("ERROR:")[1:]
            if "Traceback" in block and "anyio.BrokenResourceError" not in block]


@pytest.mark.parametrize("role", ROLES)
def test_schemathesis_by_role_no_server_error_and_no_role_escape(live, role):
    routes, roles = documented_rules()
    schema = schemathesis.openapi.from_url(live.url + "/openapi.json")
    headers = {"Authorization": f"Bearer {live.tokens[role]}"}
    failures: list[str] = []
    seen = {"requests": 0, "2xx": 0}
    for result in schema.get_all_operations():
        operation = result.ok()
        method, path = operation.method.upper(), operation.path
        if path.endswith("/events"):
            continue  # an endless stream for a live run; its 404s and auth are covered by the API tests
        if role == "admin" and (method, path) in (("DELETE", "/api/tokens/{token_id}"), ("PATCH", "/api/users/{name}")):
            continue  # the admin must not revoke its own token or disable itself half-way

        @settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                  phases=[Phase.explicit, Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(case=operation.as_strategy())
        def probe(case):
            response = case.call(base_url=live.url, headers=headers, timeout=15)
            seen["requests"] += 1
            where = f"{role}: {method} {case.formatted_path} -> {response.status_code}"
            if response.status_code >= 500:
                failures.append(f"{where}: {response.text[:300]}")
            if 200 <= response.status_code < 300:
                seen["2xx"] += 1
                if not allowed(routes, roles, role, method, path):
                    failures.append(f"role escape: {where}")

        probe()
    assert seen["requests"] > 60 and seen["2xx"] > 5, seen
    assert not failures, failures[:10]
    assert not server_errors(live), server_errors(live)[0]
    assert httpx.get(live.url + "/api/health", timeout=5).status_code == 200


# ----- path traversal -------------------------------------------------------------------------------------------
def raw_get(url: str, target: str, token: str | None = None) -> tuple[int, bytes]:
    """GET with the request target exactly as given (httpx would normalise ../ away)."""
    host, port = url.removeprefix("http://").split(":")
    auth = f"Authorization: Bearer {token}\r\n" if token else ""
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(f"GET {target} HTTP/1.1\r\nHost: x\r\n{auth}Connection: close\r\n\r\n".encode())
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data.split(b"\r\n\r\n", 1)[-1]


TRAVERSALS = ["../", "..%2f", "%2e%2e/", "%2e%2e%2f", "..%5c", "....//", "%252e%252e%252f", "..;/", "%c0%ae%c0%ae/"]
SECRETS = (b"[project]", b"import ", b"root:", b"BEGIN PRIVATE KEY", b"SQLite format")


def test_static_files_refuse_traversal(live):
    assert raw_get(live.url, "/static/app.js")[0] in (200, 404)
    for trick in TRAVERSALS:
        for target in (f"/static/{trick * 3}pyproject.toml", f"/static/{trick * 2}server/app.py",
                       f"/static/{trick * 8}etc/passwd", f"/{trick * 3}pyproject.toml", f"/static/{trick}{trick}rig.db"):
            status, body = raw_get(live.url, target)
            assert status in (400, 404), (target, status)
            assert not any(secret in body for secret in SECRETS), target


def test_every_path_parameter_refuses_traversal(live):
    schema = httpx.get(live.url + "/openapi.json").json()
    token = live.tokens["admin"]
    checked = 0
    for template, methods in schema["paths"].items():
        if "{" not in template or "get" not in methods or template.endswith("/events"):
            continue
        for trick in TRAVERSALS:
            value = f"{trick * 4}etc/passwd"
            target = re.sub(r"\{[^}]+\}", value, template)
            status, body = raw_get(live.url, target, token)
            assert status in (400, 404, 422), (target, status, body[:200])
            assert not any(secret in body for secret in SECRETS), target
            checked += 1
    assert checked >= 8 * len(TRAVERSALS)


# ----- oversized bodies ----------------------------------------------------------------------------------------
def test_oversized_bodies_are_refused_and_the_server_stays_up(live):
    headers = {"Authorization": f"Bearer {live.tokens['admin']}", "Content-Type": "application/json"}
    big = b'{"reason": "' + b"x" * (2 * 1024 * 1024) + b'"}'
    targets = [("POST", "/api/session"), ("POST", "/api/runs"), ("POST", f"/api/certificates/{live.certificate_id}/revoke"),
               ("PUT", "/api/stands/sim-1"), ("POST", "/api/users")]
    with httpx.Client(base_url=live.url, timeout=30) as client:
        for method, path in targets:
            response = client.request(method, path, content=big, headers=headers)
            assert response.status_code in (413, 422), (path, response.status_code)
            # chunked, without a Content-Length: counted as it arrives
            chunks = (b"x" * 65536 for _ in range(40))
            response = client.request(method, path, content=chunks, headers=headers)
            assert response.status_code in (413, 422), (path, response.status_code)
        assert client.get("/api/health").status_code == 200
        # a body under the limit still gets its ordinary answer
        ok = client.post(f"/api/certificates/{live.certificate_id}/verify", headers=headers, json={})
        assert ok.status_code == 405
        assert client.put("/api/stands/sim-1", headers=headers, json={"name": "x" * 1000}).status_code in (200, 422)
    assert not server_errors(live)


# ----- sign-in limits --------------------------------------------------------------------------------------------
def test_login_attempts_are_limited_as_documented(live):
    text = (REPO / "docs" / "api.md").read_text()
    per_name = int(re.search(r"(\d+) a minute per user name", text).group(1))
    with httpx.Client(base_url=live.url, timeout=10) as client:
        for attempt in range(per_name):
            response = client.post("/api/session", json={"name": "load-qa", "password": f"wrong-{attempt}"})
            assert response.status_code == 401, (attempt, response.text)
        limited = client.post("/api/session", json={"name": "load-qa", "password": "wrong-again"})
        assert limited.status_code == 429 and int(limited.headers["retry-after"]) > 0
        # the right password is refused too while the name is locked (no oracle), and other names are not locked
        assert client.post("/api/session", json={"name": "load-qa", "password": "qa-password-1"}).status_code == 429
        assert client.post("/api/session",
                           json={"name": "load-operator", "password": "operator-password-1"}).status_code == 200


def test_a_restart_does_not_reset_the_sign_in_limits(tmp_path):
    """The limits are replayed from the audit log at start: restarting the server gives a guesser nothing."""
    server = line_load.start_server(tmp_path, 1, 50, "modbus_tcp", seed=4)
    try:
        statuses = [httpx.post(server.url + "/api/session", json={"name": "admin", "password": f"guess-{i}"},
                               timeout=10).status_code for i in range(6)]
        assert statuses == [401] * 5 + [429], statuses
    finally:
        server.stop()
    again = line_load.start_server(tmp_path, 1, 50, "modbus_tcp", seed=4, db=server.db)
    try:
        limited = httpx.post(again.url + "/api/session", json={"name": "admin", "password": "guess-6"}, timeout=10)
        assert limited.status_code == 429 and int(limited.headers["retry-after"]) > 0, limited.text
        other = httpx.post(again.url + "/api/session", json={"name": "someone-else", "password": "x"}, timeout=10)
        assert other.status_code == 401  # only the guessed name is held, and the address is under its limit
    finally:
        again.stop()


# ----- a certificate altered by one byte ---------------------------------------------------------------------------
def test_a_certificate_altered_by_one_byte_fails_verification(live):
    headers = {"Authorization": f"Bearer {live.tokens['qa']}"}
    with httpx.Client(base_url=live.url, headers=headers, timeout=20) as client:
        verdict = client.get(f"/api/certificates/{live.certificate_id}/verify").json()
        assert verdict["valid_signature"] and verdict["trusted_key"]
        exported = client.get(f"/api/certificates/{live.certificate_id}/export").content
    document = json.loads(exported)
    assert signing.verify(document)[0]
    # one byte changed in a digit of a coefficient value, in a reading, and in the serial
    text = exported.decode()
    positions = [m.start(1) for m in re.finditer(r"\"value\": -?(\d)", text)][:3]
    positions += [text.index(live.serial) + len(live.serial) - 1]
    assert positions
    for at in positions:
        original = text[at]
        replacement = "7" if original != "7" else "3"
        if not original.isdigit():
            replacement = "X" if original != "X" else "Y"
        altered = text[:at] + replacement + text[at + 1:]
        intact, reason = signing.verify(json.loads(altered))
        assert not intact, (at, reason)
