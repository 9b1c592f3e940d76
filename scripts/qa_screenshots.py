"""Screenshots of the QA workspace's views for docs/ui-qa.md: both languages, 1024×768 and 1440×900.

Starts `rig serve --simulate 2` (time scale 50) on a temp database and gives it a history: five runs on
sim-1 and one on a worn stand (pose_error_deg 0.15° through the simulator's control socket: out of
control), a run on sim-2 whose certificate is reissued and then revoked, an aborted run. Then Debian's
chromium (Playwright) signs in as admin and saves docs/ui/qa-<view>-<lang>-<width>x<height>.png.

    .venv/bin/python scripts/qa_screenshots.py [--out docs/ui]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rig.sim.control import send  # noqa: E402
from tests.api_fixtures import start_server  # noqa: E402

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SIZES = [(1024, 768), (1440, 900)]


def start_run(server, stand: str) -> int:
    answer = server.post("/api/runs", "operator", json={"stand_id": stand, "probe_serial": server.probe_serials[stand]})
    answer.raise_for_status()
    return answer.json()["id"]


def history(server) -> dict:
    """Runs in every end state, a reissue and a revocation, a worn stand; returns ids the views show."""
    control = next(re.search(r"simulator control (\S+)", line).group(1) for line in server.output
                   if "simulator control" in line)
    for _ in range(5):
        server.wait_for_run(start_run(server, "sim-1"), 60)
    send(control, {"cmd": "fault", "stand": "sim-1", "fault": "pose_error_deg", "value": 0.15})
    worn = server.wait_for_run(start_run(server, "sim-1"), 60)
    send(control, {"cmd": "clear", "stand": "sim-1"})
    first = server.wait_for_run(start_run(server, "sim-2"), 60)["certificates"][0]
    new = server.post(f"/api/certificates/{first['id']}/reissue", "qa", json={"reason": "operator name corrected"}).json()
    server.post(f"/api/certificates/{new['id']}/revoke", "qa", json={"reason": "stand reference found out of date"})
    aborted = start_run(server, "sim-2")
    time.sleep(1.0)
    server.post(f"/api/runs/{aborted}/abort", "operator")
    server.wait_for_run(aborted, 30)
    server.request("PUT", "/api/stands/sim-2", "admin", json={"reference_certificate": "NIM-2026-0042",
                                                              "reference_due_date": "2027-06-30",
                                                              "traceability": "NIM angle standard"})
    return {"worn_run": worn["id"], "certificate": new["id"]}


def shoot(server, ids: dict, out: Path) -> list[Path]:
    from playwright.sync_api import sync_playwright
    views = [("runs", "#/runs", "#runs-table"), ("stand", "#/stand/sim-1", "#trend-charts svg circle"),
             ("audit", "#/audit", "#audit-table"), ("admin", "#/admin", "#users-table"),
             ("certificate", f"#/certificate/{ids['certificate']}", "#run-link"),
             ("run-out-of-control", f"#/run/{ids['worn_run']}", "#run-health:not([hidden])"),
             ("fleet", "#/fleet", '#fleet svg[data-coefficient="b1"]')]
    written = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        try:
            for lang in ("en", "zh"):
                for width, height in SIZES:
                    context = browser.new_context(locale="en-US", viewport={"width": width, "height": height})
                    context.add_init_script(f"localStorage.setItem('rig.lang', '{lang}')")
                    page = context.new_page()
                    page.set_default_timeout(20000)
                    page.goto(server.url + "/")
                    page.fill("#signin-name", "admin")
                    page.fill("#signin-password", server.passwords["admin"])
                    page.click("#signin-submit")
                    page.wait_for_selector("#sign-out:not([hidden])")
                    for name, hash_, ready in views:
                        page.goto(f"{server.url}/{hash_}")
                        page.wait_for_selector(ready)
                        page.wait_for_timeout(300)
                        if page.evaluate("document.documentElement.scrollWidth > window.innerWidth"):
                            raise SystemExit(f"{name} scrolls sideways at {width}x{height} ({lang})")
                        path = out / f"qa-{name}-{lang}-{width}x{height}.png"
                        page.screenshot(path=str(path), full_page=width == 1440)
                        written.append(path)
                    context.close()
        finally:
            browser.close()
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "ui")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rig-shots-") as tmp:
        server = start_server(Path(tmp))
        try:
            ids = history(server)
            for path in shoot(server, ids, args.out):
                print(path.relative_to(REPO) if path.is_relative_to(REPO) else path)
        finally:
            server.stop()


if __name__ == "__main__":
    main()
