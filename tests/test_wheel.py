"""The wheel carries everything: built from the sources, installed into a fresh virtual environment, run
from an empty folder far from the checkout.

What an integrator does on a line PC (docs/deploy.md): `pip install rig-*.whl`, then `rig sequences`,
`rig demo`, and `rig serve --simulate 1` with one run over the API: sign in with the first admin's
password the server prints, POST /api/runs, poll until it completes, GET its certificate. Also: the
database and key folder land in the working directory (nothing is written inside the installation),
every data file of the checkout is in the wheel, and the version is the package's.

Runs in CI by default (it is required there); about 30-60 s, most of it pip installing the pinned
dependencies from its cache. Marked `wheel`, so `pytest -m "not wheel"` leaves it out of a quick run.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import httpx
import pytest

from rig.certificates import signing
from rig.runner import keyring
from tests.processes import stop_process

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import line_load  # noqa: E402  - reading `rig serve`'s banner, shared with the API tests and the benchmarks

pytestmark = [pytest.mark.wheel, pytest.mark.timeout(420)]

VERSION = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
#: What a build needs of the checkout; the rest (tests, docs, .venv, .git, old build/) stays out, so a
#: stale build/ folder can never smuggle a file into the wheel.
NOT_SOURCES = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__", "tests",
                                     "benchmarks", "docs", "*.db", "*.db-*", ".rig", ".pytest_cache",
                                     ".hypothesis", ".schemathesis")
#: Environment variables that would point the installed rig back at the checkout or its data.
CHECKOUT_VARIABLES = ("RIG_DB", "RIG_KEY_DIR", "RIG_SEQUENCES_PATH", "PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")
TIME_SCALE = 50
STEP_TIMEOUT_S = 240


def run(command: list, cwd: Path, env: dict, timeout_s: float = STEP_TIMEOUT_S) -> subprocess.CompletedProcess:
    result = subprocess.run([str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout_s)
    assert result.returncode == 0, f"{' '.join(map(str, command))} failed:\n{result.stdout}\n{result.stderr}"
    return result


def installation_files(venv: Path) -> set[str]:
    """Every file of the environment but Python's byte-code caches, relative to it."""
    return {str(path.relative_to(venv)) for path in venv.rglob("*")
            if path.is_file() and "__pycache__" not in path.parts}


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    """The wheel built from a copy of the sources and installed, with its dependencies, into a new venv."""
    root = tmp_path_factory.mktemp("wheel")
    sources, dist, venv = root / "src", root / "dist", root / "venv"
    shutil.copytree(REPO, sources, ignore=NOT_SOURCES)
    env = {key: value for key, value in os.environ.items() if key not in CHECKOUT_VARIABLES}
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--wheel-dir", dist, sources], root, env)
    wheels = list(dist.glob("rig-*.whl"))
    assert len(wheels) == 1, wheels
    run([sys.executable, "-m", "venv", venv], root, env)
    # --no-compile: byte-compiling every dependency's modules at install is a third of the setup; the
    # modules rig imports compile as they load, and the "nothing written inside" check leaves caches out
    run([venv / "bin" / "python", "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-compile",
         wheels[0]], root, env)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return {"wheel": wheels[0], "venv": venv, "rig": venv / "bin" / "rig", "python": venv / "bin" / "python",
            "env": env, "root": root}


def test_the_wheel_holds_every_data_file_of_the_checkout(installed):
    with zipfile.ZipFile(installed["wheel"]) as wheel:
        names = set(wheel.namelist())
    expected = set()
    for package in ("rig", "server"):
        for path in (REPO / package).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                expected.add(str(path.relative_to(REPO)))
    for folder in ("sequences", "procedures"):
        files = sorted((REPO / folder).glob("*.toml"))
        assert files, f"{folder}/ has no files to ship"
        expected |= {f"rig_data/{folder}/{path.name}" for path in files}
    missing = sorted(expected - names)
    assert not missing, f"not in the wheel: {missing}"
    assert "rig/stand/maps/tx3s.toml" in names and "server/static/index.html" in names


def test_installed_rig_runs_from_an_empty_folder(installed, tmp_path):
    work = tmp_path / "line-pc"
    work.mkdir()
    before = installation_files(installed["venv"])
    env = installed["env"]
    version = run([installed["rig"], "--version"], work, env).stdout.strip()
    assert version == f"rig {VERSION}"
    where = run([installed["python"], "-c", "import rig, rig.resources as r; print(rig.__file__); "
                 "print(r.checkout_root()); print(r.data_dir('sequences')); print(r.data_dir('procedures'))"],
                work, env).stdout.split("\n")
    assert str(installed["venv"]) in where[0] and where[1] == "None", where
    assert where[2].endswith("rig_data/sequences") and where[3].endswith("rig_data/procedures"), where

    listing = run([installed["rig"], "sequences"], work, env).stdout
    for path in sorted((REPO / "sequences").glob("*.toml")):
        assert path.stem in listing, f"rig sequences does not list {path.stem}:\n{listing}"
    demo = run([installed["rig"], "demo"], work, env).stdout
    assert "RESULT: PASS" in demo, demo

    certificate, served = serve_one_run(installed, work)
    assert served["database"] == str(work / "calibrations.db")
    assert served["keys"] == str(work / ".rig")
    ok, reason = signing.verify(certificate, [work / ".rig" / keyring.PUBLIC_KEY_FILE])
    assert ok, reason
    assert certificate["method"]["software_version"] == VERSION
    assert (work / "calibrations.db").is_file() and (work / ".rig" / keyring.PRIVATE_KEY_FILE).is_file()
    after = installation_files(installed["venv"])
    assert after == before, f"written inside the installation: {sorted(after ^ before)}"


def serve_one_run(installed: dict, work: Path) -> tuple[dict, dict]:
    """`rig serve --simulate 1` in work (its default database), one run through the API; the certificate."""
    command = [str(installed["rig"]), "serve", "--simulate", "1", "--port", "0", "--time-scale", str(TIME_SCALE)]
    process = subprocess.Popen(command, cwd=work, env={**installed["env"], "PYTHONUNBUFFERED": "1"},
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = line_load.read_until_listening(process, 60)
        banner = "".join(lines)
        url = re.search(r"rig serve: open (http://\S+?)/?\s", banner)
        password = re.search(r"first admin created .*user (\S+)\s+password (\S+)", banner)
        assert url and password, f"rig serve did not start:\n{banner}"
        line_load.drain(process, lines)
        served = {"database": re.search(r"database (\S+)", banner).group(1),
                  "keys": re.search(r"key folder (\S+)", banner).group(1)}
        base = url.group(1)
        line_load.wait_healthy(base, tries=100)
        with httpx.Client(base_url=base, timeout=20) as client:
            health = client.get("/api/health").json()
            assert health["version"] == VERSION, health
            assert "<html" in client.get("/").text.lower()  # the UI's files came with the wheel
            signed_in = client.post("/api/session", json={"name": password.group(1), "password": password.group(2)})
            assert signed_in.status_code == 200, signed_in.text
            stand = client.get("/api/stands/status").json()[0]
            started = client.post("/api/runs", json={"stand_id": stand["stand_id"],
                                                     "probe_serial": stand["probe_serial_hint"]})
            assert started.status_code == 201, started.text
            run_id = started.json()["id"]
            state, deadline = None, time.monotonic() + 120
            while time.monotonic() < deadline:
                state = client.get(f"/api/runs/{run_id}").json()["state"]
                if state in ("completed", "failed", "aborted"):
                    break
                time.sleep(0.25)
            assert state == "completed", f"run {run_id} ended {state}:\n{''.join(lines)}"
            found = client.get("/api/certificates", params={"run_id": run_id}).json()
            items = found["items"] if isinstance(found, dict) else found
            assert len(items) == 1, found
            answer = client.get(f"/api/certificates/{items[0]['id']}")
            assert answer.status_code == 200, answer.text
            body = answer.json()
            return body.get("certificate", body), served
    finally:
        stop_process(process, wait_s=15)
