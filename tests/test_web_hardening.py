"""The web side of issue 12 (points 4 and 6), attacked through a real `rig serve` on 127.0.0.1.

- X-Forwarded-For is believed only from `--forwarded-allow-ips`: rotating it does not get round the
  per-address sign-in limit, and the audit log stores the peer's address.
- Every answer has a Content-Security-Policy (with frame-ancestors 'none'), X-Frame-Options DENY,
  nosniff and a Referrer-Policy; the UI and /docs load in Chromium with no CSP violation, and /docs
  uses only this server's own files (no CDN).
- A download's Content-Disposition survives any probe serial: non-latin-1 is no 500, `"` injects
  no parameter (RFC 6266 filename*).
- A request whose headers or body do not arrive within --request-timeout-s gets 408 and its
  connection closed; a live-event stream that runs longer is not cut.
"""

from __future__ import annotations

import re
import socket
import subprocess
import time
from contextlib import closing
from pathlib import Path
from urllib.parse import unquote

import httpx
import pytest

from server.downloads import content_disposition
from tests.api_fixtures import RIG, REPO, finished_run, server  # noqa: F401
from tests.own_server import audit, bearer, own_server

SECURITY_HEADERS = {"x-content-type-options": "nosniff", "x-frame-options": "DENY", "referrer-policy": "no-referrer"}
HOSTILE_SERIAL = '探头-"7"; filename=evil.exe'


# ----- proxy headers ---------------------------------------------------------------------------------
def test_rotating_x_forwarded_for_does_not_beat_the_address_limit_nor_reach_the_audit_log(tmp_path):
    with own_server(tmp_path) as live:
        token = live.token()
        statuses = []
        for i in range(22):  # the per-address limit is 20 a minute; each name is tried once
            response = httpx.post(live.url + "/api/session", json={"name": f"guess{i}", "password": "x" * 12},
                                  headers={"X-Forwarded-For": f"198.51.100.{i + 1}"}, timeout=20)
            statuses.append(response.status_code)
        assert statuses[:20] == [401] * 20 and statuses[20:] == [429, 429], statuses
        failures = audit(live, token, action="session.sign_in_failed", limit=100)
        assert len(failures) == 20 and {entry["detail"]["address"] for entry in failures} == {"127.0.0.1"}


def test_x_forwarded_for_is_believed_from_a_listed_proxy_and_cookies_can_be_secure(tmp_path):
    with own_server(tmp_path, "--forwarded-allow-ips", "127.0.0.1,::1", "--secure-cookies") as live:
        token = live.token()
        live.rig("users", "add", "olga", "--role", "operator", "--password", "olga-password-1")
        wrong = httpx.post(live.url + "/api/session", json={"name": "olga", "password": "wrong-password"},
                           headers={"X-Forwarded-For": "203.0.113.9"}, timeout=20)
        assert wrong.status_code == 401
        right = httpx.post(live.url + "/api/session", json={"name": "olga", "password": "olga-password-1"},
                           headers={"X-Forwarded-For": "203.0.113.9", "X-Forwarded-Proto": "https"}, timeout=20)
        assert right.status_code == 200
        cookie = right.headers["set-cookie"].lower()
        assert "secure" in cookie and "httponly" in cookie and "samesite=strict" in cookie
        entries = audit(live, token, target="olga", limit=10)
        assert {e["detail"].get("address") for e in entries if e["action"].startswith("session.")} == {"203.0.113.9"}


@pytest.mark.parametrize("value", ["*", "proxy.example", "10.0.0.0/33"])
def test_forwarded_allow_ips_takes_addresses_only(value, tmp_path):
    result = subprocess.run([*RIG, "serve", "--port", "0", "--db", str(tmp_path / "x.db"),
                             "--forwarded-allow-ips", value], capture_output=True, text=True, timeout=30, cwd=REPO)
    assert result.returncode == 1 and "--forwarded-allow-ips" in result.stderr


# ----- security headers, /docs, the UI in Chromium ---------------------------------------------------------
def test_every_answer_has_the_security_headers(server):
    answers = [server.get("/"), server.get("/static/js/app.js"), server.get("/static/style.css"),
               server.get("/api/health"), server.get("/api/stands"), server.get("/api/nope"),
               server.get("/docs"), server.get("/openapi.json"), server.get("/api/stands", "operator"),
               server.post("/api/session", json={"name": 1})]
    assert [a.status_code for a in answers] == [200, 200, 200, 200, 401, 404, 200, 200, 200, 422]
    for answer in answers:
        for name, value in SECURITY_HEADERS.items():
            assert answer.headers.get(name) == value, (answer.url, name)
        policy = answer.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in policy and "script-src 'self'" in policy, answer.url
        assert "unsafe-inline" not in policy and "unsafe-eval" not in policy
    assert answers[3].headers["cache-control"] == "no-store"  # an API answer is never cached
    made = server.post("/api/users/qa/tokens", "admin", json={"label": "cache check"})
    assert made.status_code == 201 and made.headers["cache-control"] == "no-store"


def test_docs_use_only_this_servers_own_files(server):
    page = server.get("/docs")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    urls = re.findall(r'(?:src|href)="([^"]+)"', page.text)
    assert len(urls) >= 3 and "swagger-ui-bundle.js" in page.text
    for url in urls:
        assert url.startswith("/") and not url.startswith("//"), url
        asset = server.get(url)
        assert asset.status_code == 200 and len(asset.content) > 0, url
    assert "<script>" not in page.text and "cdn" not in page.text.lower() and "http" not in page.text
    assert server.get("/redoc").status_code == 404  # FastAPI's CDN pages are gone
    assert server.get("/docs/assets/../app.py").status_code == 404
    assert server.get("/docs/assets/index.html").status_code == 404


CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# Every CSP violation of the page, as the browser reports it to the page itself.
COLLECT_VIOLATIONS = """window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI + ' ' + (e.sourceFile || '')));"""


@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (scripts/setup installs it)")
def test_the_ui_and_docs_load_in_chromium_without_a_csp_violation(server, finished_run):
    playwright_api = pytest.importorskip("playwright.sync_api")
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            context = browser.new_context(locale="en-US", viewport={"width": 1366, "height": 900})
            context.add_init_script(COLLECT_VIOLATIONS)
            page = context.new_page()
            page.set_default_timeout(15000)
            console, violations = [], []
            page.on("console", lambda m: console.append(m.text) if "Content Security Policy" in m.text else None)
            page.on("pageerror", lambda error: console.append(str(error)))

            def collect():
                violations.extend(page.evaluate("window.__csp"))

            page.goto(server.url + "/")
            page.fill("#signin-name", "operator")
            page.fill("#signin-password", server.passwords["operator"])
            page.click("#signin-submit")
            page.wait_for_selector("#sign-out:not([hidden])")
            started = server.post("/api/runs", "operator", json={
                "stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"], "sequence": "yan2017-36"})
            assert started.status_code == 201, started.text
            run_id = started.json()["id"]
            page.locator('[data-stand="sim-1"] .bar').wait_for()  # the card's progress bar: a style from script
            collect()
            page.goto(f"{server.url}/#/run/{run_id}")
            page.wait_for_function("() => document.querySelectorAll('.tile.done').length >= 5")
            run = server.wait_for_run(run_id, timeout_s=60)
            page.locator("#verdict .verdict-word").wait_for(timeout=30000)
            collect()
            certificate_id = run["certificates"][0]["id"] if run.get("certificates") else None
            if certificate_id is not None:
                page.goto(f"{server.url}/#/certificate/{certificate_id}")
                page.wait_for_selector("#certificate-number")
                page.locator("svg.plot").first.wait_for()
                collect()
            page.goto(server.url + "/docs")
            page.locator(".opblock").first.wait_for()
            assert page.locator(".opblock").count() > 20
            collect()
            context.close()
        finally:
            browser.close()
    assert violations == [] and console == []


# ----- Content-Disposition ---------------------------------------------------------------------------------
def _parsed(header: str) -> dict:
    """The parameters of a Content-Disposition as a strict reader sees them (a quoted value may hold ;)."""
    kind, _, rest = header.partition(";")
    assert kind in ("attachment", "inline"), header
    params = re.findall(r'\s*([^=;\s]+)=("(?:[^"\\]|\\.)*"|[^;]*)\s*(?:;|$)', rest)
    assert "".join(f"{n}={v}" for n, v in params) == re.sub(r"\s*;\s*|^\s+", "", rest), header  # nothing left over
    return {name.lower(): value.strip('"') for name, value in params}


@pytest.mark.parametrize("name", ["RIG-2026-000001.pdf", f"{HOSTILE_SERIAL}-RIG-2026-000001.coef",
                                  "Проба №5.json", 'a\\b/c\r\nSet-Cookie: x=1.coef', ""])
def test_content_disposition_is_ascii_with_the_real_name_in_filename_star(name):
    header = content_disposition(name)
    header.encode("latin-1")
    assert header.isascii() and "\r" not in header and "\n" not in header
    params = _parsed(header)
    assert set(params) == {"filename", "filename*"}, params
    real = unquote(params["filename*"].removeprefix("UTF-8''"))
    assert real == ("".join(ch if ch.isprintable() and ch not in "/\\" else "_" for ch in name) or "download")
    assert re.fullmatch(r"[A-Za-z0-9._+-]+", params["filename"])


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    """A server of its own with one stand and a short request timeout (2 s), and one finished run."""
    with own_server(tmp_path_factory.mktemp("web"), "--request-timeout-s", "2", stands=1) as live:
        live.admin_token = live.token()
        yield live


def _start_run(live) -> int:
    status = httpx.get(live.url + "/api/stands/status", headers=bearer(live.admin_token), timeout=10).json()[0]
    started = httpx.post(live.url + "/api/runs", headers=bearer(live.admin_token), timeout=20, json={
        "stand_id": status["stand_id"], "probe_serial": status["probe_serial_hint"], "sequence": "yan2017-36"})
    assert started.status_code == 201, started.text
    return started.json()["id"]


def test_a_live_event_stream_outlasts_the_request_timeout(line):
    run_id = _start_run(line)
    started = time.monotonic()
    events = []
    with httpx.stream("GET", f"{line.url}/api/runs/{run_id}/events", headers=bearer(line.admin_token),
                      timeout=httpx.Timeout(10, read=30)) as stream:
        for text in stream.iter_lines():
            if text.startswith("event: "):
                events.append(text.split(": ", 1)[1])
            if events and events[-1] == "end" or time.monotonic() - started > 90:
                break
    assert events[-1] == "end" and time.monotonic() - started > 2.5, events[-5:]
    line.run_id = run_id


def _store_under_serial(line, document: dict, serial: str, number: str) -> int:
    """The same certificate under another serial and number, stored as the store stores any certificate."""
    from rig.store import ensure_probe, open_db, store_certificate

    with closing(open_db(line.db_path)) as db:
        ensure_probe(db, serial)
        return store_certificate(db, {**document, "probe_serial": serial, "number": number})


def test_any_probe_serial_downloads_with_a_safe_content_disposition(line):
    if not hasattr(line, "run_id"):
        line.run_id = _start_run(line)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        run = httpx.get(f"{line.url}/api/runs/{line.run_id}", headers=bearer(line.admin_token), timeout=10).json()
        if run["state"] in ("completed", "failed", "aborted"):
            break
        time.sleep(0.3)
    number = run["certificates"][0]["number"]
    document = httpx.get(f"{line.url}/api/certificates/{number}", headers=bearer(line.admin_token),
                         timeout=10).json()["certificate"]
    hostile = _store_under_serial(line, document, HOSTILE_SERIAL, "ZZT-2026-000001")
    slashes = _store_under_serial(line, document, "../../etc/SN:7+x", "ZZT-2026-000002")  # fits the firmware file
    get = lambda path: httpx.get(f"{line.url}/api/certificates/{path}", headers=bearer(line.admin_token),  # noqa
                                 timeout=30)
    for certificate_id, path in [(hostile, "export"), (hostile, "pdf?download=true"), (hostile, "pdf"),
                                 (slashes, "coefficients"), (slashes, "export")]:
        answer = get(f"{certificate_id}/{path}")
        assert answer.status_code == 200, (path, answer.text[:200])
        params = _parsed(answer.headers["content-disposition"])
        assert set(params) == {"filename", "filename*"}, (path, params)  # no injected filename=evil.exe
        real = unquote(params["filename*"].removeprefix("UTF-8''"))
        assert "/" not in real and "ZZT-2026-00000" in real, real
    coefficients = get(f"{slashes}/coefficients")
    assert unquote(_parsed(coefficients.headers["content-disposition"])["filename*"]) == \
        "UTF-8''.._.._etc_SN:7+x-ZZT-2026-000002.coef"
    # the firmware file itself takes no such serial: a clear 422, never a 500
    refused = get(f"{hostile}/coefficients")
    assert refused.status_code == 422 and "firmware file" in refused.json()["detail"]


# ----- 408: headers or body too slow ---------------------------------------------------------------------
def _raw(line, data: bytes, wait_s: float = 8.0) -> tuple[bytes, float, bool]:
    """Send ``data`` and read until the server closes (or wait_s): (answer, seconds to close, closed)."""
    started = time.monotonic()
    with socket.create_connection(("127.0.0.1", line.port), timeout=wait_s) as sock:
        if data:
            sock.sendall(data)
        answer = b""
        while True:
            try:
                chunk = sock.recv(65536)
            except socket.timeout:
                return answer, time.monotonic() - started, False
            if not chunk:
                return answer, time.monotonic() - started, True
            answer += chunk


@pytest.mark.serial  # a 2 s request timeout measured to 1.5-5 s: runs alone (tests/conftest.py)
def test_a_body_that_does_not_arrive_in_time_is_408_and_closed(line):
    partial = (b"POST /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
               b"Content-Length: 100\r\n\r\n{\"name\": \"adm")
    answer, seconds, closed = _raw(line, partial)
    assert answer.startswith(b"HTTP/1.1 408"), answer[:200]
    assert b"not complete within 2 s" in answer and closed and 1.5 < seconds < 5, seconds


@pytest.mark.serial  # a 2 s request timeout measured to 1.5-5 s: runs alone (tests/conftest.py)
def test_headers_that_do_not_arrive_in_time_are_408_and_closed(line):
    for partial in (b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n", b"GET /api/hea", b""):
        answer, seconds, closed = _raw(line, partial)
        assert answer.startswith(b"HTTP/1.1 408") and closed and 1.5 < seconds < 5, (partial, answer[:100], seconds)


def _response(sock) -> bytes:
    """One whole response (headers, then a body of its Content-Length) from the socket."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        assert chunk, data
        data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    length = int(re.search(rb"content-length: (\d+)", head, re.IGNORECASE).group(1))
    while len(body) < length:
        chunk = sock.recv(65536)
        assert chunk, data
        body += chunk
    return head + b"\r\n\r\n" + body


@pytest.mark.serial  # a 2 s request timeout measured to 1.5-5 s: runs alone (tests/conftest.py)
def test_a_slow_but_timely_request_and_keep_alive_still_work(line):
    with socket.create_connection(("127.0.0.1", line.port), timeout=8) as sock:
        sock.sendall(b"POST /api/session HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Content-Length: 40\r\n\r\n")
        time.sleep(1.0)
        sock.sendall(b'{"name": "nobody", "password": "x"}'.ljust(40))
        first = _response(sock)
        assert first.startswith(b"HTTP/1.1 401"), first[:200]
        time.sleep(1.0)  # idle on keep-alive, then a second request on the same connection
        sock.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        second = _response(sock)
        assert second.startswith(b"HTTP/1.1 200"), second[:200]
