#!/usr/bin/env python3
"""Screenshots of every view of the browser UI, in English and Chinese, at 1024x768 and 1440x900.

    .venv/bin/python scripts/screenshots.py            # writes docs/ui/*.png and docs/ui.md

It starts its own `rig serve --simulate 2` (temporary database, time scale 50), makes the runs the
views need (one PASS, one FAIL, one aborted, one in progress), and photographs each view in
headless Chromium (Debian's). The PNGs are reduced to 256 colours, so the folder stays small.
Every view in the header's tabs of each role is included, so a new view appears here by itself.
"""

from __future__ import annotations

import io
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from PIL import Image  # noqa: E402  (matplotlib's dependency)
from playwright.sync_api import sync_playwright  # noqa: E402

from tests.api_fixtures import start_server  # noqa: E402
from tests.ui_fixtures import (LANGUAGES, SIZES, completed_run, fail_run, header_views, launch, sign_in,  # noqa: E402
                               slug, wait_idle)

OUT = REPO / "docs" / "ui"
PAGE = REPO / "docs" / "ui.md"

#: (name, role, what it shows); the hash is filled in once the runs exist.
FIXED = [
    ("signin", None, "Sign-in"),
    ("operator", "operator", "Operator station: the start form and the stands"),
    ("operator-qa", "qa", "The station for a role that may not start runs"),
    ("run-progress", "operator", "A run in progress: the current pose, followed by the page"),
    ("run-pass", "operator", "A run that PASSED: the decision, next steps, the error plots"),
    ("run-fail", "operator", "A run that FAILED: red, why in words, the tiles over the limit, next steps"),
    ("run-aborted", "operator", "An aborted run, with the operator's reason"),
    ("certificate", "qa", "A certificate (QA)"),
]


def save(png: bytes, path: Path) -> None:
    image = Image.open(io.BytesIO(png)).convert("RGB")
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def live_run(server, stand: str = "sim-2") -> int:
    wait_idle(server, stand)
    response = server.post("/api/runs", "operator", json={"stand_id": stand, "probe_serial": server.probe_serials[stand]})
    assert response.status_code == 201, response.text
    return response.json()["id"]


def shoot(browser, server, size, lang, name, role, hash_) -> Path:
    width, height = SIZES[size]
    context = browser.new_context(viewport={"width": width, "height": height}, locale="en-US")
    context.add_init_script(f"localStorage.setItem('rig.lang', '{lang}'); localStorage.setItem('rig.stand', 'sim-1');")
    page = context.new_page()
    page.set_default_timeout(20000)
    try:
        if role:
            sign_in(page, server, role)
        run_id = None
        if hash_ == "live":
            run_id = live_run(server)
            hash_ = f"#/run/{run_id}"
        page.goto(server.url + "/" + hash_)
        page.wait_for_selector("main > *")
        if name == "run-progress":
            page.wait_for_function("() => document.querySelectorAll('.tile.done').length >= 14", timeout=30000)
            page.wait_for_selector("#current-pose:not([hidden])")
        elif name.startswith("run-"):
            page.wait_for_selector("#verdict")
            if name != "run-aborted":
                page.wait_for_selector("#outcome svg.plot")
            page.evaluate("window.scrollTo(0, 0)")
        elif name.startswith("operator"):
            page.wait_for_selector('[data-stand="sim-2"]')
        elif name == "certificate":
            page.wait_for_selector("#certificate-number")
        time.sleep(0.4)  # fonts and the last poll settle
        path = OUT / f"{name}-{lang}-{size}.png"
        save(page.screenshot(full_page=False), path)
        if run_id is not None:
            server.post(f"/api/runs/{run_id}/abort", "operator", json={"reason": "screenshot taken"})
            server.wait_for_run(run_id)
        return path
    finally:
        context.close()


def write_page(views: list[tuple[str, str]]) -> None:
    lines = ["# The browser UI", "",
             "Every view in both languages at the two sizes a line uses: 1024×768 (the line terminal, touch) and",
             "1440×900. Made by `scripts/screenshots.py` (it starts its own simulated line); do not edit by hand.",
             "What the views do, and the rules they follow, is in docs/api.md (\"The browser UI\"). The QA",
             "workspace's views (runs, stand health, audit, admin, fleet) in detail: docs/ui-qa.md", "",]
    for name, caption in views:
        lines += [f"## {caption}", ""]
        for size in SIZES:
            lines.append(" ".join(f"![{name} {lang} {size}](ui/{name}-{lang}-{size}.png)" for lang in LANGUAGES))
            lines.append("")
    PAGE.write_text("\n".join(lines))


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="rig-shots-"))
    server = start_server(tmp)
    try:
        passed = completed_run(server, "sim-1")
        failed = fail_run(server, "sim-1")
        aborted_id = live_run(server, "sim-2")
        time.sleep(1.0)
        server.post(f"/api/runs/{aborted_id}/abort", "operator", json={"reason": "probe slipped in its clamp"})
        server.wait_for_run(aborted_id)
        hashes = {"signin": "#/signin", "operator": "#/operator", "operator-qa": "#/operator", "run-progress": "live",
                  "run-pass": f"#/run/{passed['id']}", "run-fail": f"#/run/{failed['id']}",
                  "run-aborted": f"#/run/{aborted_id}", "certificate": f"#/certificate/{passed['certificates'][0]['id']}"}
        views = [(name, role, caption, hashes[name]) for name, role, caption in FIXED]
        OUT.mkdir(parents=True, exist_ok=True)
        for old in OUT.glob("*.png"):
            if not old.name.startswith("qa-"):  # the QA workspace's pictures are scripts/qa_screenshots.py's
                old.unlink()
        with sync_playwright() as p:
            browser = launch(p)
            try:
                covered = {"#/operator"}
                for role in ("operator", "qa", "admin"):  # every tab of every role, once
                    context = browser.new_context()
                    page = context.new_page()
                    sign_in(page, server, role)
                    for hash_ in header_views(page):
                        if hash_ not in covered:
                            covered.add(hash_)
                            views.append((f"tab-{slug(hash_)}", role, f"{hash_} (tab, {role})", hash_))
                    context.close()
                for name, role, caption, hash_ in views:
                    for size in SIZES:
                        for lang in LANGUAGES:
                            print(shoot(browser, server, size, lang, name, role, hash_).relative_to(REPO), flush=True)
            finally:
                browser.close()
        write_page([(name, caption) for name, _role, caption, _hash in views])
        total = sum(path.stat().st_size for path in OUT.glob("*.png"))
        print(f"{len(list(OUT.glob('*.png')))} screenshots, {total / 1e6:.1f} MB, and {PAGE.relative_to(REPO)}")
    finally:
        server.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
