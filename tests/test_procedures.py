"""Procedures owned by QA: an operator picks one and can decide nothing; QA releases what a procedure holds back.

Every attack of the certificate-trust issue's point 2 and 3 is here, through the real API of a `rig serve`
with simulated stands, and through the CLI.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
import tempfile
from pathlib import Path

import pytest

from rig.plans import procedures
from rig.plans.procedures import ProcedureError
from tests.api_fixtures import finished_run, server, start_server  # noqa: F401
from tests.runner_fixtures import calibrate_args, rig, sim_process

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(180)

#: A quick procedure QA adds over the API: 12 calibration poses, 18 verification poses, QA releases.
QUICK_QA = """
name = "quick-qa-release"
version = 1
description = "test: a short calibration whose certificate QA releases"
calibration = "yan2017-sphere-12"
verification = ["verify-production"]
model = "yan2017"
samples_per_pose = 16
release = "qa"

[decision]
max_inclination_error_deg = 0.2
max_toolface_error_deg = 0.2

[instructions]
fail = "Remount and run again; call QA after a second fail."
"""


def start(server, stand="sim-1", role="operator", **body):
    payload = {"stand_id": stand, "probe_serial": server.probe_serials.get(stand, "X"), **body}
    return server.post("/api/runs", role, json=payload)


def run_count(server) -> int:
    with sqlite3.connect(f"file:{server.db_path}?mode=ro", uri=True) as conn:
        return conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]


# ----- the file format ---------------------------------------------------------------------------------
def test_shipped_procedures_parse_and_fix_the_decision():
    shipped = {p.stem: procedures.parse(p.read_bytes(), p.name) for p in procedures.shipped_files()}
    production = shipped["yan2017-production"]
    assert production.calibration == "yan2017-36" and production.verification == ("verify-production",)
    assert production.decision["max_inclination_error_deg"] == 0.2 and production.release == "automatic"
    assert shipped["yan2017-qualification"].verification == ("verify-fig4a", "verify-fig4b")
    assert shipped["yan2017-qualification"].release == "qa"
    assert len(production.sha256) == 64


def test_a_procedure_may_describe_itself_in_chinese_too():
    procedure = procedures.parse(QUICK_QA.replace('release = "qa"', 'release = "qa"\ndescription_zh = "简短标定"'))
    assert procedure.summary()["description_zh"] == "简短标定"
    assert procedure.summary()["description"] == "test: a short calibration whose certificate QA releases"
    assert procedures.parse(QUICK_QA).description_zh == ""


@pytest.mark.parametrize("change, message", [
    (("release = \"qa\"", "release = \"operator\""), "release must be one of"),
    (("verification = [\"verify-production\"]", "verification = [\"verify-smoke\"]"), "at least 9"),
    (("verification = [\"verify-production\"]", "verification = []"), "at least 9"),
    (("model = \"yan2017\"", "model = \"cubic\""), "model 'cubic'"),
    (("samples_per_pose = 16", "samples_per_pose = 16\nspeed = 3"), "unknown key(s) speed"),
    (("max_toolface_error_deg = 0.2", "max_toolface_error_deg = 0.2\nmax_bias = 1"), "[decision] has unknown"),
    (("max_inclination_error_deg = 0.2", "max_inclination_error_deg = 0"), "above 0"),
    (("calibration = \"yan2017-sphere-12\"", "calibration = \"../sequences/yan2017-36\""), "unknown sequence"),
    (("calibration = \"yan2017-sphere-12\"", "calibration = \"verify-production\""), "is a verification sequence"),
    (("version = 1", "version = 0"), "version must be"),
])
def test_a_procedure_that_cannot_decide_is_refused_by_name(change, message):
    old, new = change
    assert old in QUICK_QA
    with pytest.raises(ProcedureError, match=None) as caught:
        procedures.parse(QUICK_QA.replace(old, new), "quick.toml")
    assert message in str(caught.value) and "quick.toml" in str(caught.value)


@pytest.mark.parametrize("line, message", [
    ('dwell_s = "long"', "option dwell_s must be a number, not 'long'"),
    ("adaptive_sampling = 1", "option adaptive_sampling must be true or false"),
    ("settle_attempts = 2.5", "option settle_attempts must be a whole number"),
])
def test_a_knob_of_the_wrong_type_is_refused_when_the_procedure_is_read(line, message):
    """Not at the first run that uses it: the option types check their values' types themselves."""
    with pytest.raises(ProcedureError) as caught:
        procedures.parse(QUICK_QA.replace("samples_per_pose = 16", f"samples_per_pose = 16\n{line}"), "quick.toml")
    assert message in str(caught.value) and "quick.toml" in str(caught.value)


# ----- what an operator may not decide (API) -------------------------------------------------------------
@pytest.mark.parametrize("options", [{"verification": ""}, {"max_inclination_error_deg": 10}, {"model": "linear6"},
                                     {"samples_per_pose": 2}, {"qualification": False}, {"field_nT": 50000},
                                     {"verification": "/etc/passwd.toml"}])
def test_decision_options_in_a_request_are_refused(server, options):
    before = run_count(server)
    response = start(server, options=options)
    assert response.status_code == 403, response.text
    assert response.json()["code"] == "option_set_by_procedure"
    assert "set by the procedure; ask QA for a procedure version" in response.json()["detail"]
    zh = server.post("/api/runs", "operator", headers={"Accept-Language": "zh-CN"},
                     json={"stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"], "options": options})
    assert zh.status_code == 403 and "标定规程" in zh.json()["detail"]
    assert run_count(server) == before


def test_the_probe_model_is_the_operators_to_give(server):
    response = start(server, stand="sim-2", options={"probe_model": "MWD-7"})
    assert response.status_code == 201, response.text
    run = server.wait_for_run(response.json()["id"], timeout_s=60)
    assert run["procedure"]["name"] == "yan2017-production" and run["options"]["probe_model"] == "MWD-7"


@pytest.mark.parametrize("name", ["../sequences/yan2017-36", "/work/main/sequences/yan2017-36.toml",
                                  "yan2017-36.toml", "sub/dir", "..", "nonexistent", "a\x00b"])
def test_sequences_and_procedures_are_names_and_nothing_leaks(server, name):
    before = run_count(server)
    for field in ("sequence", "procedure"):
        response = start(server, **{field: name})
        assert response.status_code == 422, response.text
        detail = response.json()["detail"]
        assert response.json()["code"] == f"unknown_{field}"
        assert "/work" not in detail and "No such file" not in detail and "TOML" not in detail
    assert run_count(server) == before


def test_a_path_that_exists_and_one_that_does_not_answer_alike(server):
    real = start(server, sequence=str(REPO / "sequences" / "yan2017-36.toml")).json()["detail"]
    fake = start(server, sequence=str(REPO / "sequences" / "nothing-here.toml")).json()["detail"]
    assert real.replace("yan2017-36", "X") == fake.replace("nothing-here", "X")


def test_unknown_fields_of_the_body_are_named(server):
    response = start(server, profile="fast", speed=3)
    assert response.status_code == 422
    assert "profile" in response.json()["detail"] and "speed" in response.json()["detail"]


@pytest.mark.parametrize("operator", ["QA Manager Alice", "operator\x00", "\x1b[31mred", "olga\nforged: line"])
def test_the_operator_is_the_signed_in_user(server, operator):
    before = run_count(server)
    response = start(server, operator=operator)
    assert response.status_code == 403 and "signed-in user" in response.json()["detail"]
    assert run_count(server) == before


def test_a_sequence_picks_its_procedure_and_an_orphan_sequence_is_refused(server):
    orphan = start(server, sequence="yan2017-sphere-48")
    assert orphan.status_code == 422 and "no procedure calibrates with it" in orphan.json()["detail"]
    mismatch = start(server, procedure="yan2017-production", sequence="yan2017-sphere-12")
    assert mismatch.status_code == 422 and "calibrates with yan2017-36" in mismatch.json()["detail"]


# ----- procedures over the API --------------------------------------------------------------------------
def test_procedures_are_listed_read_and_versioned_by_qa_only(server):
    listed = {p["name"]: p for p in server.get("/api/procedures", "operator").json()}
    assert {"yan2017-production", "yan2017-qualification"} <= set(listed)
    assert listed["yan2017-production"]["decision"]["max_inclination_error_deg"] == 0.2
    one = server.get("/api/procedures/yan2017-production", "operator").json()
    assert one["toml"].startswith("#") and one["versions"][0]["version"] == 1
    assert server.get("/api/procedures/..%2Fetc", "operator").status_code in (404, 422)
    assert server.get("/api/procedures/nope", "operator").status_code == 404

    text = QUICK_QA.replace("quick-qa-release", "versioned-check")
    assert server.post("/api/procedures", "operator", json={"toml": text}).status_code == 403
    assert server.post("/api/procedures", json={"toml": text}).status_code == 401
    added = server.post("/api/procedures", "qa", json={"toml": text})
    assert added.status_code == 201, added.text
    assert added.json()["version"] == 1 and added.json()["versions"][0]["created_by"] == "qa"
    again = server.post("/api/procedures", "qa", json={"toml": text})
    assert again.status_code == 409 and "numbered 2" in again.json()["detail"]
    v2 = server.post("/api/procedures", "admin", json={"toml": text.replace("version = 1", "version = 2")
                                                      .replace("max_toolface_error_deg = 0.2",
                                                               "max_toolface_error_deg = 0.15")})
    assert v2.status_code == 201 and v2.json()["decision"]["max_toolface_error_deg"] == 0.15
    assert [v["version"] for v in v2.json()["versions"]] == [1, 2]
    broken = server.post("/api/procedures", "qa", json={"toml": "name = [unclosed"})
    assert broken.status_code == 422 and "not valid TOML" in broken.json()["detail"]
    extra = server.post("/api/procedures", "qa", json={"toml": text, "sign": True})
    assert extra.status_code == 422 and "sign" in extra.json()["detail"]
    audit = server.get("/api/audit", "qa", params={"action": "procedure.add"}).json()
    assert {entry["target"] for entry in audit} >= {"versioned-check v1", "versioned-check v2"}


# ----- release by QA ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def own_server():
    """A server of this module's own: these tests change a stand's record and add procedures."""
    tmp = Path(tempfile.mkdtemp(prefix="rig-procedures-"))
    live = start_server(tmp)
    try:
        yield live
    finally:
        live.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def wait_state(server, run_id: int, states: tuple[str, ...], timeout_s: float = 60.0) -> dict:
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        run = server.get(f"/api/runs/{run_id}", "qa").json()
        if run["state"] in states:
            return run
        time.sleep(0.2)
    raise AssertionError(f"run {run_id} did not reach {states} in {timeout_s} s")


def test_a_qa_procedure_waits_for_release_and_names_who_released(own_server):
    server = own_server
    assert server.post("/api/procedures", "qa", json={"toml": QUICK_QA}).status_code == 201
    response = start(server, procedure="quick-qa-release")
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    run = wait_state(server, run_id, ("awaiting_release", "completed", "failed"))
    assert run["state"] == "awaiting_release" and run["certificates"] == [] and not run["holds_stand"]
    assert run["procedure"] == {"name": "quick-qa-release", "version": 1, "sha256": run["procedure"]["sha256"],
                                "overrides": {}}
    assert run["instructions"]["fail"].startswith("Remount")
    # nobody may touch it but QA, and it cannot be resumed or aborted into something else
    assert server.post(f"/api/runs/{run_id}/release", "operator").status_code == 403
    assert server.post(f"/api/runs/{run_id}/resume", "operator").status_code == 409
    assert server.post(f"/api/runs/{run_id}/abort", "operator").status_code == 409
    released = server.post(f"/api/runs/{run_id}/release", "qa", json={"comment": "sweeps reviewed"})
    assert released.status_code == 200, released.text
    run = server.get(f"/api/runs/{run_id}", "qa").json()
    assert run["state"] == "completed" and len(run["certificates"]) == 1
    certificate = server.get(f"/api/certificates/{run['certificates'][0]['id']}", "qa").json()["certificate"]
    assert certificate["authorised_by"]["user"] == "qa" and certificate["authorised_by"]["comment"] == "sweeps reviewed"
    assert certificate["procedure"]["name"] == "quick-qa-release" and certificate["operator"] == "operator"
    assert server.post(f"/api/runs/{run_id}/release", "qa").status_code == 409  # released once only


def test_qa_rejects_with_a_reason_and_nobody_releases_their_own_run(own_server):
    server = own_server
    server.post("/api/procedures", "qa", json={"toml": QUICK_QA})  # 201, or 409 if the test above added it
    by_admin = start(server, stand="sim-2", role="admin", procedure="quick-qa-release")
    assert by_admin.status_code == 201, by_admin.text
    run_id = by_admin.json()["id"]
    assert wait_state(server, run_id, ("awaiting_release", "failed"))["state"] == "awaiting_release"
    own = server.post(f"/api/runs/{run_id}/release", "admin")
    assert own.status_code == 403 and "another QA user" in own.json()["detail"]
    assert server.post(f"/api/runs/{run_id}/reject", "qa", json={}).status_code == 422
    rejected = server.post(f"/api/runs/{run_id}/reject", "qa", json={"reason": "probe housing cracked"})
    assert rejected.status_code == 200 and rejected.json()["state"] == "rejected"
    run = server.get(f"/api/runs/{run_id}", "qa").json()
    assert run["state"] == "rejected" and "probe housing cracked" in run["reason"] and run["certificates"] == []
    assert server.post(f"/api/runs/{run_id}/release", "qa").status_code == 409


def test_a_stand_without_a_reference_is_refused_unless_the_procedure_allows_it(own_server):
    server = own_server
    assert server.request("PUT", "/api/stands/sim-1", "admin", json={"reference_certificate": ""}).status_code == 200
    try:
        before = run_count(server)
        refused = start(server, stand="sim-1")
        assert refused.status_code == 409 and "no reference calibration" in refused.json()["detail"]
        assert run_count(server) == before
        allowing = QUICK_QA.replace("quick-qa-release", "unreferenced-ok").replace(
            'release = "qa"', 'release = "automatic"\nallow_unreferenced_stand = true')
        assert server.post("/api/procedures", "qa", json={"toml": allowing}).status_code == 201
        allowed = start(server, stand="sim-1", procedure="unreferenced-ok")
        assert allowed.status_code == 201, allowed.text
        assert server.wait_for_run(allowed.json()["id"], timeout_s=60)["state"] == "completed"
    finally:
        server.request("PUT", "/api/stands/sim-1", "admin", json={"reference_certificate": "SIM-REF-sim-1"})


# ----- the CLI ------------------------------------------------------------------------------------------------
def test_cli_lists_and_shows_procedures(tmp_path):
    db = str(tmp_path / "cli.db")
    listed = rig("procedures", "list", "--db", db, "--json")
    assert listed.returncode == 0, listed.stderr
    assert {"yan2017-production", "yan2017-qualification"} <= {p["name"] for p in json.loads(listed.stdout)}
    shown = rig("procedures", "show", "yan2017-production", "--db", db)
    assert shown.returncode == 0 and "verify-production" in shown.stdout and "release automatic" in shown.stdout
    unknown = rig("procedures", "show", "../etc/passwd", "--db", db)
    assert unknown.returncode == 1 and "unknown procedure" in unknown.stderr
    new = tmp_path / "quick.toml"
    new.write_text(QUICK_QA.replace('release = "qa"', 'release = "qa"\ndescription_zh = "简短标定\\u001b[31m"'),
                   encoding="utf-8")
    added = rig("procedures", "add", str(new), "--db", db)
    assert added.returncode == 0, added.stderr
    shown = rig("procedures", "show", "quick-qa-release", "--db", db)
    assert shown.returncode == 0 and "简短标定" in shown.stdout and "\x1b" not in shown.stdout, shown.stdout
    with sqlite3.connect(db) as conn:
        user, action = conn.execute("SELECT user, action FROM audit_log ORDER BY id DESC LIMIT 1").fetchone()
    assert user.startswith("cli:") and action == "procedure.add"


def test_cli_overrides_make_an_engineering_run(tmp_path):
    db = tmp_path / "runs.db"
    env = {"RIG_KEY_DIR": str(tmp_path / "keys")}
    with sim_process() as sim:
        plain = rig(*calibrate_args(sim, db, "modbus_tcp", 0, "--procedure", "yan2017-production",
                                    "--sequence", "yan2017-sphere-12", "--option", "verification=verify-smoke",
                                    "--option", "samples_per_pose=16"), env=env)
        assert plain.returncode in (0, 3), plain.stdout + plain.stderr
        assert "engineering run: procedure overridden" in plain.stdout
        bad = rig(*calibrate_args(sim, db, "modbus_tcp", 0)[:-2], "--operator", "eve\x1b[2J", env=env)
        assert bad.returncode == 1 and "printable" in bad.stderr
    with sqlite3.connect(db) as conn:
        body = json.loads(conn.execute("SELECT body FROM certificates ORDER BY id DESC LIMIT 1").fetchone()[0])
    assert body["procedure"]["name"] == "yan2017-production"
    assert body["engineering_run"]["note"] == "engineering run: procedure overridden"
    assert body["engineering_run"]["overrides"] == {"verification": "verify-smoke", "samples_per_pose": 16,
                                                     "sequence": "yan2017-sphere-12"}


# ----- a designed procedure, stands that run only some procedures, and the operator's form ---------------------
def test_the_fast_procedure_runs_through_the_api(own_server):
    server = own_server
    listed = {p["name"]: p for p in server.get("/api/procedures", "operator").json()}
    assert listed["yan2017-fast"]["run_options"]["adaptive_sampling"] is True
    response = start(server, stand="sim-2", procedure="yan2017-fast")
    assert response.status_code == 201, response.text
    run = server.wait_for_run(response.json()["id"], timeout_s=90)
    assert run["state"] == "completed" and run["procedure"]["name"] == "yan2017-fast"
    assert run["sequence_name"] == "yan2017-fast-30" and run["options"]["adaptive_sampling"] is True
    certificate = server.get(f"/api/certificates/{run['certificates'][0]['id']}", "qa").json()["certificate"]
    assert certificate["procedure"]["name"] == "yan2017-fast" and certificate["engineering_run"] is None
    assert certificate["verification"]["sequence"] == "verify-fast"


def test_a_stations_entry_names_the_procedures_its_stand_runs(tmp_path):
    from rig.runner.stations import StationsError, load_stations
    from server.api.run_procedure import check_stand_for
    from server.errors import ApiError

    stations = tmp_path / "stations.toml"
    stations.write_text('[stands.line-1]\nurl = "modbus-tcp://127.0.0.1:1502"\nprobe = "socket://127.0.0.1:1503"\n'
                        'reference_certificate = "NIM-1"\nprocedures = ["yan2017-fast"]\n')
    (station,) = load_stations(stations)
    assert station.procedures == ("yan2017-fast",)
    production = procedures.parse((procedures.search_path()[0] / "yan2017-production.toml").read_bytes())
    db_path = tmp_path / "rig.db"
    from rig.store import open_db, upsert_stand
    db = open_db(db_path)
    upsert_stand(db, "line-1", name="line 1", reference_certificate="NIM-1")
    with pytest.raises(ApiError) as refused:
        check_stand_for(db, "line-1", production, station.procedures)
    assert refused.value.status_code == 409 and refused.value.code == "procedure_not_allowed_on_stand"
    check_stand_for(db, "line-1", production, ())  # no list: any procedure
    db.close()
    stations.write_text(stations.read_text().replace('procedures = ["yan2017-fast"]', 'procedures = "yan2017-fast"'))
    with pytest.raises(StationsError, match="list of procedure names"):
        load_stations(stations)


@contextlib.contextmanager
def operator_form(server, procedure: str):
    """Headless Chromium signed in as the operator, on sim-1's start form once it offers `procedure`."""
    playwright_api = pytest.importorskip("playwright.sync_api")
    from tests.ui_fixtures import chromium_available, launch, sign_in

    if not chromium_available():
        pytest.skip("no Chromium")
    with playwright_api.sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": 1024, "height": 768})
            sign_in(page, server, "operator")
            page.goto(f"{server.url}/#/operator/sim-1")
            page.wait_for_selector(f"#procedure option[value='{procedure}']", state="attached")
            yield page
        finally:
            browser.close()


def test_the_operator_picks_a_procedure_and_the_form_names_the_signed_in_user(own_server):
    from tests.ui_fixtures import wait_idle

    server = own_server
    server.rig("users", "set", "operator", "--full-name", "Olga Petrova")
    wait_idle(server, "sim-1")
    with operator_form(server, "yan2017-fast") as page:
        assert page.locator("input#operator").count() == 0  # not typed: it is whoever is signed in
        assert page.locator("#operator").inner_text() == "Olga Petrova"
        assert page.locator("#procedure").input_value() == "yan2017-production"
        page.select_option("#procedure", "yan2017-fast")
        page.fill("#serial", server.probe_serials["sim-1"])
        page.click("#start")
        page.wait_for_url("**/#/run/*")
        run_id = int(page.url.rsplit("/", 1)[-1])
        run = server.wait_for_run(run_id, timeout_s=90)
        page.click("#next-probe")  # back to the same stand's form, with the same procedure for the next probe
        page.wait_for_url("**/#/operator/sim-1")
        page.wait_for_function("() => document.getElementById('procedure')?.value === 'yan2017-fast'")
    assert run["procedure"]["name"] == "yan2017-fast" and run["operator"] == "Olga Petrova"
    assert run["operator_user"] == "operator"


def test_the_form_says_each_procedure_in_the_chosen_language(own_server):
    """A procedure's own description where it has one in the chosen language, else what it measures, said
    in that language: a Chinese screen never shows the shipped procedures' English-only text."""
    from tests.ui_fixtures import set_language

    server = own_server
    text = QUICK_QA.replace("quick-qa-release", "described-in-chinese").replace(
        'release = "qa"', 'release = "qa"\ndescription_zh = "测试：一次简短标定，证书由质量部门放行"')
    added = server.post("/api/procedures", "qa", json={"toml": text})
    assert added.status_code == 201, added.text
    assert added.json()["description_zh"] == "测试：一次简短标定，证书由质量部门放行"
    listed = {p["name"]: p for p in server.get("/api/procedures", "operator").json()}
    assert listed["yan2017-production"]["description_zh"] == ""
    with operator_form(server, "described-in-chinese") as page:
        note = page.locator("#procedure-note")
        assert note.inner_text() == listed["yan2017-production"]["description"]
        set_language(page, "zh")
        page.wait_for_function("() => document.getElementById('procedure-note').textContent.startsWith('标定序列')")
        assert note.inner_text() == ("标定序列 yan2017-36，yan2017 模型；在 verify-production 验证：倾角误差不超过 0.2°，"
                                     "工具面误差不超过 0.2°；由判定规则签发证书。")
        page.select_option("#procedure", "yan2017-fast")
        assert note.inner_text() == ("标定序列 yan2017-fast-30，yan2017 模型；在 verify-fast 验证：倾角误差不超过 0.2°，"
                                     "工具面误差不超过 0.2°；自适应采样；由判定规则签发证书。")
        page.select_option("#procedure", "described-in-chinese")
        assert note.inner_text() == "测试：一次简短标定，证书由质量部门放行"
        set_language(page, "en")
        page.wait_for_function("() => document.getElementById('procedure-note').textContent.startsWith('test:')")
        assert note.inner_text() == "test: a short calibration whose certificate QA releases"
        assert page.locator("#procedure").input_value() == "described-in-chinese"  # kept across the switch


def test_runs_are_found_by_any_part_of_the_serial_or_the_operator_in_any_case(server, finished_run):
    serial = finished_run["probe_serial"]
    for query in (serial.lower(), serial[:4].lower(), serial[2:].upper()):
        found = server.get("/api/runs", "qa", params={"probe_serial": query}).json()
        assert finished_run["id"] in [run["id"] for run in found], query
    assert server.get("/api/runs", "qa", params={"probe_serial": "no-such-probe"}).json() == []
    by_operator = server.get("/api/runs", "qa", params={"operator": "OPERA"}).json()
    assert finished_run["id"] in [run["id"] for run in by_operator]


def test_the_run_page_says_a_run_waits_for_qa(own_server):
    playwright_api = pytest.importorskip("playwright.sync_api")
    from tests.ui_fixtures import chromium_available, launch, sign_in, wait_idle

    if not chromium_available():
        pytest.skip("no Chromium")
    server = own_server
    server.post("/api/procedures", "qa", json={"toml": QUICK_QA})  # 201, or 409 when an earlier test added it
    wait_idle(server, "sim-1")
    response = start(server, stand="sim-1", procedure="quick-qa-release")
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    assert wait_state(server, run_id, ("awaiting_release", "failed"))["state"] == "awaiting_release"
    with playwright_api.sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": 1024, "height": 768})
            sign_in(page, server, "operator")
            page.goto(f"{server.url}/#/run/{run_id}")
            page.wait_for_selector("#verdict")
            assert page.locator(".verdict-word").inner_text() == "Awaiting QA release"
            assert "QA reviews the result" in page.locator("#next-steps").inner_text()
        finally:
            browser.close()


def test_the_runs_list_says_each_reason_in_the_callers_language(server):
    from tests.ui_fixtures import wait_idle

    wait_idle(server, "sim-2")
    run_id = start(server, stand="sim-2").json()["id"]
    server.post(f"/api/runs/{run_id}/abort", "operator", json={"reason": "probe slipped"})
    server.wait_for_run(run_id)
    rows = {row["id"]: row for row in server.get("/api/runs", "qa", headers={"Accept-Language": "zh-CN"}).json()}
    said = rows[run_id]["reason_message"]
    assert said and "probe slipped" in said and "aborted by" not in said and any("\u4e00" <= ch <= "\u9fff" for ch in said)
