"""The deployment files (deploy/) are what docs/deploy.md says: systemd units that `systemd-analyze verify`
accepts, commands that are real `rig` commands, and an nginx site that fits the service behind it and
works in front of a real `rig serve` with TLS. Where systemd-analyze or nginx is not installed, those
tests skip and say so (scripts/setup installs neither).

`systemd-analyze verify` needs the ExecStart program to exist, so the units are checked as copies whose
/opt/rig/venv/bin/rig is this environment's rig; everything else is checked as shipped.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.cli.main import build_parser

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy"
UNITS = ("rig.service", "rig-backup.service", "rig-backup.timer")
INSTALLED_RIG = "/opt/rig/venv/bin/rig"

def unit_value(unit: str, key: str) -> str:
    values = re.findall(rf"^{key}=(.*)$", (DEPLOY / unit).read_text(), flags=re.MULTILINE)
    assert len(values) == 1, f"{unit}: {key}= should be there once, found {values}"
    return values[0].strip()


def rig_arguments(unit: str) -> list[str]:
    command = shlex.split(unit_value(unit, "ExecStart"))
    assert command[0] == INSTALLED_RIG, command
    return command[1:]


def test_systemd_analyze_verify_accepts_the_units(tmp_path):
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed here (Debian package systemd); the units are unchecked")
    rig = Path(sys.executable).parent / "rig"
    assert rig.is_file(), rig
    for unit in UNITS:
        (tmp_path / unit).write_text((DEPLOY / unit).read_text().replace(INSTALLED_RIG, str(rig)))
    result = subprocess.run([analyze, "verify", *(str(tmp_path / unit) for unit in UNITS)],
                            capture_output=True, text=True, timeout=60)
    about_ours = [line for line in (result.stdout + result.stderr).splitlines() if str(tmp_path) in line
                  or any(unit in line for unit in UNITS)]
    assert result.returncode == 0 and not about_ours, result.stdout + result.stderr


def test_the_units_run_real_rig_commands_where_the_data_is():
    parser = build_parser()
    backup = parser.parse_args(rig_arguments("rig-backup.service"))
    assert backup.db_command == "backup" and backup.keep >= 1 and not backup.no_keys
    assert unit_value("rig.service", "WorkingDirectory") == unit_value("rig-backup.service", "WorkingDirectory")
    assert unit_value("rig.service", "Restart") == "on-failure"
    assert unit_value("rig.service", "User") == unit_value("rig-backup.service", "User") == "rig"
    assert unit_value("rig-backup.timer", "Persistent") == "true"
    serve = rig_arguments("rig.service")
    assert serve[:3] == ["serve", "--host", "127.0.0.1"], serve
    parsed, extra = parser.parse_known_args(serve)
    assert parsed.stations == "/etc/rig/stations.toml" and parsed.db is None  # the data: the working directory
    assert not extra, f"rig.service runs `rig {' '.join(serve)}`, which rig does not accept: {extra}"


def test_nginx_passes_host_keeps_events_unbuffered_and_points_at_the_service():
    conf = (DEPLOY / "nginx.conf").read_text()
    serve = rig_arguments("rig.service")
    port = serve[serve.index("--port") + 1]
    assert re.search(rf"server 127\.0\.0\.1:{port};", conf), "the upstream is not where rig.service listens"
    assert re.search(r"listen 443 ssl;", conf) and "ssl_certificate " in conf and "ssl_certificate_key " in conf
    assert re.search(r"proxy_set_header Host \$http_host;", conf)
    assert re.search(r"proxy_set_header X-Forwarded-Proto \$scheme;", conf)
    events = re.search(r"location ~ \^/api/runs/\[0-9\]\+/events\$ \{(.*?)\}", conf, flags=re.DOTALL)
    assert events, "no location for a run's event stream"
    assert "proxy_buffering off;" in events.group(1) and "proxy_read_timeout" in events.group(1)
    assert "/runs/{run_id}/events" in (REPO / "server" / "api" / "runs.py").read_text()  # the stream's route


def self_signed(folder: Path, name: str = "rig.lab.example") -> None:
    """rig.crt and rig.key in folder: what `openssl req -x509` of docs/deploy.md makes, made in Python."""
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(1).not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.DNSName(name)]), critical=False)
            .sign(key, hashes.SHA256()))
    (folder / "rig.crt").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (folder / "rig.key").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                       serialization.NoEncryption()))


def nginx_config(folder: Path, rig_port: int = 8000, tls_port: int = 443, http_port: int = 80) -> Path:
    """deploy/nginx.conf as a site of a private nginx in folder: its certificate there, on the ports given."""
    self_signed(folder)
    site = (DEPLOY / "nginx.conf").read_text().replace("/etc/ssl/rig/", f"{folder}/")
    site = site.replace("server 127.0.0.1:8000;", f"server 127.0.0.1:{rig_port};")
    site = site.replace("listen 443 ssl;", f"listen 127.0.0.1:{tls_port} ssl;").replace("listen [::]:443 ssl;", "")
    site = site.replace("listen 80;", f"listen 127.0.0.1:{http_port};").replace("listen [::]:80;", "")
    (folder / "site.conf").write_text(site)
    temp = "\n".join(f"  {kind}_temp_path {folder}/{kind};" for kind in ("client_body", "proxy", "fastcgi", "uwsgi",
                                                                        "scgi"))
    user = "user root;\n" if hasattr(os, "geteuid") and os.geteuid() == 0 else ""  # workers may read this folder
    main = folder / "nginx.conf"
    main.write_text(f"{user}daemon off;\npid {folder}/nginx.pid;\nerror_log {folder}/error.log;\nevents {{}}\n"
                    f"http {{\n  access_log off;\n{temp}\n  include {folder}/site.conf;\n}}\n")
    return main


def test_nginx_accepts_the_site(tmp_path):
    nginx = shutil.which("nginx")
    if nginx is None:
        pytest.skip("nginx is not installed here; its syntax check (nginx -t) did not run")
    main = nginx_config(tmp_path)
    result = subprocess.run([nginx, "-t", "-p", str(tmp_path), "-c", str(main)], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr


def test_through_nginx_with_tls_sign_in_run_and_live_events(tmp_path):
    """rig serve behind deploy/nginx.conf: HTTPS, a browser's sign-in with Origin and a Host with a port
    (which only a Host passed through as it came lets through: with `$host` the sign-in is refused), a
    run started, and its live events arriving while it runs. (That last holds with nginx's buffering on
    too, because rig's event stream says X-Accel-Buffering: no; the site turns it off regardless.)"""
    nginx = shutil.which("nginx")
    if nginx is None:
        pytest.skip("nginx is not installed here; the proxy was not tried")
    import httpx

    from tests.api_fixtures import free_port, start_server

    (tmp_path / "rig").mkdir()
    proxy_dir = tmp_path / "nginx"
    proxy_dir.mkdir()
    server = start_server(tmp_path / "rig", stands=1)
    tls_port, http_port = free_port(), free_port()
    main = nginx_config(proxy_dir, int(server.url.rsplit(":", 1)[1]), tls_port, http_port)
    proxy = subprocess.Popen([nginx, "-p", str(proxy_dir), "-c", str(main)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    site = f"rig.lab.example:{tls_port}"
    try:
        with httpx.Client(base_url=f"https://127.0.0.1:{tls_port}", verify=False, timeout=20,
                          headers={"Host": site}) as browser:
            for _ in range(100):  # nginx is up when it answers
                try:
                    home = browser.get("/")
                    break
                except httpx.TransportError:
                    time.sleep(0.05)
            else:
                raise AssertionError(f"nginx did not answer: {(proxy_dir / 'error.log').read_text()}")
            assert home.status_code == 200 and "<html" in home.text.lower()
            plain = httpx.get(f"http://127.0.0.1:{http_port}/", headers={"Host": f"rig.lab.example:{http_port}"})
            assert plain.status_code == 301 and plain.headers["location"].startswith("https://rig.lab.example")
            origin = {"Origin": f"https://{site}"}
            signed_in = browser.post("/api/session", json={"name": "admin", "password": server.admin_password},
                                     headers=origin)
            assert signed_in.status_code == 200, signed_in.text
            elsewhere = browser.post("/api/runs", json={}, headers={"Origin": "https://evil.example"})
            assert elsewhere.status_code == 403  # the Origin check works through the proxy
            stand, serial = next(iter(server.probe_serials.items()))
            started = browser.post("/api/runs", json={"stand_id": stand, "probe_serial": serial}, headers=origin)
            assert started.status_code == 201, started.text
            run_id = started.json()["id"]
            arrivals = []  # (monotonic time, event kind) as they come through nginx
            deadline = time.monotonic() + 90
            with browser.stream("GET", f"/api/runs/{run_id}/events") as events:
                assert events.status_code == 200
                kind = None
                for line in events.iter_lines():
                    if line.startswith("event:"):
                        kind = line.split(":", 1)[1].strip()
                        arrivals.append((time.monotonic(), kind))
                    if kind == "end" or time.monotonic() > deadline:
                        break
        kinds = [kind for _, kind in arrivals]
        assert kinds and kinds[-1] == "end", kinds[-5:]
        readings = [at for at, kind in arrivals if kind == "reading"]
        assert len(readings) >= 54
        # unbuffered: the readings came one by one over the run, not in one burst at its end
        assert arrivals[-1][0] - readings[0] > 1.0, f"events arrived within {arrivals[-1][0] - readings[0]:.2f} s"
    finally:
        proxy.terminate()
        proxy.wait(10)
        server.stop()
