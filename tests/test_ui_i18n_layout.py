"""Both languages everywhere, and every view fitting a line terminal (issue 13).

- Every key of the UI catalogue (server/static/js/i18n.js) has an English and a Chinese text, and every
  key the view code asks for (t("...") in any server/static/js/*.js, data-i18n in index.html) exists.
- No literal user-facing words in the view code: a static scan of every server/static/js/*.js except the
  catalogue itself (new views are scanned by being in the folder).
- Every view, in both languages, at 1024x768 and 1440x900: no sideways scroll (scrollWidth <= innerWidth)
  and touch targets at least 44 px. The views are the fixed ones plus every tab in the header of each role.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.api_fixtures import server  # noqa: F401
from tests.ui_fixtures import (browser,  # noqa: F401
                               LANGUAGES, SIZES, chromium_available, completed_run, fail_run, header_views,
                               page_overflow, sign_in, small_targets, wait_idle)

STATIC = Path(__file__).resolve().parents[1] / "server" / "static"
VIEW_FILES = sorted(path for path in (STATIC / "js").glob("*.js") if path.name != "i18n.js")

#: A string literal in JS: "...", '...' or `...` (template parts between ${...} are scanned too).
LITERAL = re.compile(r'"((?:[^"\\\n]|\\.)*)"|\'((?:[^\'\\\n]|\\.)*)\'|`((?:[^`\\]|\\.)*)`')
CJK = re.compile(r"[\u3400-\u9fff\uff00-\uffef]")
#: Words a person reads: two words with a space, or a capitalised word, or a sentence's punctuation.
WORDS = re.compile(r"[A-Za-z]{2,}[ ,.:;!?]+[A-Za-z]{2,}|\b[A-Z][a-z]{2,}\b|[A-Za-z]{2,}[.!?]$")
#: Literals that are code, not text: HTTP headers, key names, media types, selectors, SVG/CSS bits.
NOT_TEXT = re.compile(r"^(Accept|Accept-Language|Content-Type|Authorization|Enter|Escape|Tab|Backspace|"
                      r"Bearer|GET|POST|PUT|DELETE|HEAD|Node|Number|Date|Intl|NaN)$|^[a-z][\w.-]*(\s+[a-z][\w.-]*)*$|"
                      r"^[#./\[:(]|^(\w+/)+|^\w+\(|^rgb|^\$\{|"
                      r"^[a-z][\w.#:\[\]=-]*(\s*,\s*[a-z][\w.#:\[\]=\s-]*)+$|"  # a CSS selector list
                      r"^[a-z]{2}(-[A-Z]{2})?(,[a-z]{2}(-[A-Z]{2})?(;q=[\d.]+)?)*$")  # a language tag list


def code_without_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"(^|[^:\\])//[^\n]*", r"\1", text)


def user_facing_literals(path: Path) -> list[str]:
    found = []
    for match in LITERAL.finditer(code_without_comments(path.read_text())):
        literal = next(group for group in match.groups() if group is not None)
        for part in re.split(r"\$\{[^}]*\}", literal):  # the text around ${...} in a template
            part = part.strip()
            if not part or NOT_TEXT.search(part):
                continue
            if CJK.search(part) or WORDS.search(part):
                found.append(f"{path.name}: {part!r}")
    return found


def test_the_view_code_has_no_literal_user_facing_strings():
    assert VIEW_FILES, "no view files found"
    found = [item for path in VIEW_FILES for item in user_facing_literals(path)]
    assert found == [], "put these in server/static/js/i18n.js and use t(key):\n" + "\n".join(found)


def test_the_scan_catches_literal_text():
    """The scan itself: what today's views had (toasts in English, a confirm text) is caught."""
    sample = STATIC.parent.parent / "tests" / "artifacts" / "scan-sample.js"
    sample.parent.mkdir(exist_ok=True)
    sample.write_text('toast(`Pause: ${result.state}`);\nh("p", {}, "Time left");\nconst x = "标定";\n'
                      'h("span", { class: "badge state-idle" }, t("state.idle"));\n')
    found = user_facing_literals(sample)
    assert len(found) == 3, found


def used_keys() -> tuple[set[str], set[str]]:
    """Keys asked for by the code: exact ones, and prefixes of keys built at run time (t(`state.${x}`))."""
    exact, prefixes = set(), set()
    for path in VIEW_FILES + [STATIC / "js" / "i18n.js"]:
        text = path.read_text()
        exact |= set(re.findall(r"\bt\(\s*\"([^\"]+)\"", text))
        for template in re.findall(r"\bt\(\s*`([^`]+)`", text):
            prefixes.add(template.split("${")[0])
    exact |= set(re.findall(r'data-i18n(?:-label)?="([^"]+)"', (STATIC / "index.html").read_text()))
    return exact, prefixes


playwright_api = pytest.importorskip("playwright.sync_api")
needs_browser = pytest.mark.skipif(not chromium_available(), reason="needs Debian's chromium (scripts/setup installs it)")


@needs_browser
def test_every_key_has_an_english_and_a_chinese_text(server, browser):
    context = browser.new_context()
    page = context.new_page()
    page.goto(server.url + "/#/signin")
    catalogue = page.evaluate("() => import('/static/js/i18n.js').then((m) => m.catalogue())")
    context.close()
    assert set(catalogue) == {"en", "zh"}
    missing = sorted(set(catalogue["en"]) ^ set(catalogue["zh"]))
    assert missing == [], f"keys with only one language: {missing}"
    empty = sorted(key for code in catalogue for key, text in catalogue[code].items() if not str(text).strip())
    assert empty == []
    exact, prefixes = used_keys()
    unknown = sorted(key for key in exact if key not in catalogue["en"])
    assert unknown == [], f"keys the code uses that the catalogue lacks: {unknown}"
    for prefix in prefixes:
        assert any(key.startswith(prefix) for key in catalogue["en"]), f"no key starts with {prefix!r}"
    for role in ("operator", "qa", "admin"):
        assert f"role.{role}" in catalogue["en"]
    for state in ("queued", "running", "paused", "suspended", "aborted", "failed", "completed", "idle"):
        assert f"state.{state}" in catalogue["en"]


_views: list = []


@pytest.fixture
def views(server):
    """(name, role, hash) of every view: the fixed ones and every tab of every role's header (made once)."""
    if _views:
        return _views
    passed = completed_run(server, "sim-1")
    failed = fail_run(server, "sim-1")
    _views.extend([("signin", None, "#/signin"), ("operator", "operator", "#/operator"),
                   ("operator-qa", "qa", "#/operator"), ("run-pass", "operator", f"#/run/{passed['id']}"),
                   ("run-fail", "operator", f"#/run/{failed['id']}"),
                   ("certificate", "qa", f"#/certificate/{failed['certificates'][0]['id']}"), ("qa", "qa", "#/qa")])
    return _views


@needs_browser
@pytest.mark.parametrize("size", list(SIZES))
def test_every_view_fits_without_sideways_scroll_and_has_big_targets(server, browser, views, size):
    width, height = SIZES[size]
    problems = []
    wait_idle(server, "sim-2")
    live = server.post("/api/runs", "operator", json={"stand_id": "sim-2", "probe_serial": server.probe_serials["sim-2"]})
    assert live.status_code == 201, live.text
    live_id = live.json()["id"]
    server.post(f"/api/runs/{live_id}/pause", "operator")  # a paused run: the live bar with its controls
    views = views + [("run-paused", "operator", f"#/run/{live_id}")]
    try:
        check_views(server, browser, views, size, width, height, problems)
    finally:
        server.post(f"/api/runs/{live_id}/abort", "operator")
        server.wait_for_run(live_id)
    assert problems == [], "\n".join(problems)


def check_views(server, browser, views, size, width, height, problems) -> None:
    for lang in LANGUAGES:
        for role in (None, "operator", "qa", "admin"):
            context = browser.new_context(viewport={"width": width, "height": height})
            context.add_init_script(f"localStorage.setItem('rig.lang', '{lang}')")
            page = context.new_page()
            page.set_default_timeout(15000)
            todo = [(name, hash_) for name, view_role, hash_ in views if view_role == role]
            if role:
                sign_in(page, server, role)
                known = {hash_ for _name, _role, hash_ in views}
                todo += [(f"tab {hash_}", hash_) for hash_ in header_views(page) if hash_ not in known]
            for name, hash_ in todo:
                page.goto(f"{server.url}/{hash_}")
                page.wait_for_selector("main > *")
                page.wait_for_load_state("networkidle")
                if name == "run-paused":
                    page.wait_for_selector("#resume:visible, #pause:visible")
                elif name.startswith("run-"):
                    page.wait_for_selector("#outcome svg.plot")
                if name == "certificate":
                    page.wait_for_selector("#certificate-number")
                overflow = page_overflow(page)
                if overflow["scroll"] > overflow["inner"]:
                    problems.append(f"{lang} {size} {name}: {overflow['scroll']} px wide in {overflow['inner']} px")
                small = small_targets(page)
                if small:
                    problems.append(f"{lang} {size} {name}: touch targets under 44 px: {small}")
            context.close()


def test_dates_and_numbers_are_formatted_in_the_chosen_language_not_the_browsers():
    """toLocaleString() without a locale follows the browser ("12/15/2026, 1:40:39 PM") whatever the
    language switch says: the views format dates with dom.js's fmtTime / fmtDate instead."""
    found = [f"{path.name}: {call}" for path in VIEW_FILES
             for call in re.findall(r"\.toLocale\w*\(\s*\)", code_without_comments(path.read_text()))]
    assert found == []
