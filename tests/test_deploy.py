"""The deployment files (deploy/) are what docs/deploy.md says: systemd units that `systemd-analyze verify`
accepts, commands that are real `rig` commands, and an nginx site that fits the service behind it.

`systemd-analyze verify` needs the ExecStart program to exist, so the units are checked as copies whose
/opt/rig/venv/bin/rig is this environment's rig; everything else is checked as shipped.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rig.cli.main import build_parser

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy"
UNITS = ("rig.service", "rig-backup.service", "rig-backup.timer")
INSTALLED_RIG = "/opt/rig/venv/bin/rig"
#: rig serve options the signin work adds (docs/deploy.md uses them); until it is merged they are unknown here.
PENDING_SERVE_OPTIONS = {"--forwarded-allow-ips", "--secure-cookies"}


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
    unknown = {arg for arg in extra if arg.startswith("-")}
    if unknown and unknown <= PENDING_SERVE_OPTIONS:
        pytest.xfail(f"rig serve does not have {', '.join(sorted(unknown))} yet (the signin work adds them)")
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


def test_nginx_accepts_the_site(tmp_path):
    nginx = shutil.which("nginx")
    if nginx is None:
        pytest.skip("nginx is not installed here; its syntax check (nginx -t) did not run")
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID
    import datetime

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "rig.lab.example")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(1).not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
            .sign(key, hashes.SHA256()))
    (tmp_path / "rig.crt").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (tmp_path / "rig.key").write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                                         serialization.PrivateFormat.PKCS8,
                                                         serialization.NoEncryption()))
    site = (DEPLOY / "nginx.conf").read_text().replace("/etc/ssl/rig/", f"{tmp_path}/")
    (tmp_path / "site.conf").write_text(site)
    (tmp_path / "nginx.conf").write_text(
        f"pid {tmp_path}/nginx.pid;\nerror_log {tmp_path}/error.log;\nevents {{}}\n"
        f"http {{\n  access_log off;\n  include {tmp_path}/site.conf;\n}}\n")
    result = subprocess.run([nginx, "-t", "-p", str(tmp_path), "-c", str(tmp_path / "nginx.conf")],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
