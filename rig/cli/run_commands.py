"""Run commands: rig calibrate, rig runs list|show|resume|abort, rig certificates list|show|export|verify.

STAND and PROBE are URLs (modbus-tcp://HOST:PORT, modbus-rtu:///dev/ttyUSB0?unit=1, ascii:///dev/ttyS0,
serial:///dev/pts/9, socket://HOST:PORT) or, for STAND, a name from the stations file (--stations or
$RIG_STATIONS), which also names the probe's line. Exit status of calibrate and resume: 0 completed
and passed, 3 completed and failed its decision rule, 4 measured and decided but awaiting QA's release
(a procedure with release = "qa"), 1 failed, aborted or rejected (the reason is printed).

A run follows a procedure (--procedure, default yan2017-production). --sequence and --option override
it for local engineering work; such a certificate says "engineering run: procedure overridden" and
lists the overrides.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from contextlib import closing
from pathlib import Path

from rig import store
from rig.calibration.readings import CSV_FIELDS, PoseReading
from rig.cli import readings_csv
from rig.cli.errors import CommandError
from rig.cli.options import db_parent
from rig.cli.printing import escape, json_text
from rig.runner import RunEngine, RunOptions
from rig.plans.procedures import DEFAULT_PROCEDURE, overrides
from rig.runner.events import Subscription
from rig.store.procedures import get_procedure, sync_shipped
from rig.runner.stations import Station, bindings, load_stations, register_laboratory, register_stations

EXIT_PASS, EXIT_ERROR, EXIT_RESULT_FAIL, EXIT_AWAITING_RELEASE = 0, 1, 3, 4


def _db_parent() -> argparse.ArgumentParser:
    return db_parent()


def register(subparsers) -> None:
    db = _db_parent()
    calibrate = subparsers.add_parser("calibrate", parents=[db], help="calibrate a probe on a stand, with live progress")
    calibrate.add_argument("--stand", required=True, help="stand URL or name from the stations file")
    calibrate.add_argument("--probe", default=None, help="probe URL (default: the station's probe)")
    calibrate.add_argument("--serial", required=True, help="the probe's serial (from its label or a scanner)")
    calibrate.add_argument("--procedure", default=DEFAULT_PROCEDURE,
                           help=f"the procedure to follow (default {DEFAULT_PROCEDURE}; `rig procedures` lists them)")
    calibrate.add_argument("--sequence", default=None,
                           help="calibration sequence instead of the procedure's (an engineering run)")
    calibrate.add_argument("--operator", default=os.environ.get("USER", ""),
                           help="who runs it, as printed on the certificate (default: $USER; printable, at most 64)")
    calibrate.add_argument("--stations", default=os.environ.get("RIG_STATIONS"), help="stations file (TOML)")
    calibrate.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                           help="a run option (repeatable), e.g. samples_per_pose=32, verification=verify-fig4a; "
                                "one the procedure fixes makes it an engineering run; see docs/runner.md")
    calibrate.add_argument("--quiet", action="store_true", help="no progress bar; print only the result")
    calibrate.set_defaults(handler=run_calibrate)

    runs = subparsers.add_parser("runs", help="list, show, resume or abort runs")
    runs_sub = runs.add_subparsers(dest="runs_command", metavar="ACTION", required=True)
    listing = runs_sub.add_parser("list", parents=[db], help="runs, newest first")
    listing.add_argument("--stand")
    listing.add_argument("--serial")
    listing.add_argument("--state")
    listing.add_argument("--limit", type=int, default=50)
    listing.add_argument("--json", action="store_true")
    listing.set_defaults(handler=run_runs_list)
    show = runs_sub.add_parser("show", parents=[db], help="one run: state, journal, readings")
    show.add_argument("run_id", type=int)
    show.add_argument("--json", action="store_true")
    show.set_defaults(handler=run_runs_show)
    resume = runs_sub.add_parser("resume", parents=[db], help="continue a run at its first pose without a reading")
    resume.add_argument("run_id", type=int)
    resume.add_argument("--quiet", action="store_true")
    resume.set_defaults(handler=run_runs_resume)
    export = runs_sub.add_parser("export", parents=[db],
                                 help="write runs' committed readings as READINGS.csv (for rig solve, e.g. pooled "
                                      "runs at several temperatures)")
    export.add_argument("run_ids", type=int, nargs="+", metavar="RUN_ID")
    export.add_argument("--phase", default="calibration",
                        help="calibration (default), a verification sequence's name, or all")
    export.add_argument("-o", "--output", required=True, metavar="READINGS.csv")
    export.set_defaults(handler=run_runs_export)
    abort = runs_sub.add_parser("abort", parents=[db], help="abort a run that no process executes (stops its stand)")
    abort.add_argument("run_id", type=int)
    abort.add_argument("--operator", default=os.environ.get("USER", ""))
    abort.set_defaults(handler=run_runs_abort)

    certs = subparsers.add_parser("certificates", help="list, show, export or verify certificates")
    certs_sub = certs.add_subparsers(dest="certificates_command", metavar="ACTION", required=True)
    clist = certs_sub.add_parser("list", parents=[db], help="certificates, newest first")
    clist.add_argument("--serial")
    clist.add_argument("--stand")
    clist.add_argument("--result", choices=["pass", "fail"])
    clist.add_argument("--from", dest="date_from", metavar="YYYY-MM-DD")
    clist.add_argument("--to", dest="date_to", metavar="YYYY-MM-DD")
    clist.add_argument("--json", action="store_true")
    clist.set_defaults(handler=run_certificates_list)
    cshow = certs_sub.add_parser("show", parents=[db], help="one certificate (by id or number)")
    cshow.add_argument("id")
    cshow.add_argument("--json", action="store_true")
    cshow.set_defaults(handler=run_certificates_show)
    export = certs_sub.add_parser("export", parents=[db], help="write a certificate as JSON, PDF or firmware coefficients")
    export.add_argument("id")
    export.add_argument("--format", required=True, choices=["json", "pdf", "coefficients"])
    export.add_argument("-o", "--output", required=True)
    export.set_defaults(handler=run_certificates_export)
    verify = certs_sub.add_parser("verify", parents=[db],
                                  help="check a JSON certificate: intact, and signed by a key this installation "
                                       "trusts (its own keys, its trust store, and --trust)")
    verify.add_argument("file")
    verify.add_argument("--trust", action="append", default=[], metavar="KEY.pub.pem",
                        help="also trust this public key (repeatable); needed where there is no installation")
    verify.set_defaults(handler=run_certificates_verify)


# ----- calibrate / resume ---------------------------------------------------------------------------
def _parse_options(pairs: list[str]) -> dict:
    options: dict = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep:
            raise CommandError(f"--option {pair!r} must be NAME=VALUE")
        options[name.strip()] = _option_value(text.strip())
    RunOptions.from_dict(options)  # refuse unknown names and bad values before anything moves
    return options


def _option_value(text: str):
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _station_for(args) -> Station:
    if "://" not in args.stand:
        if not args.stations:
            raise CommandError(f"{args.stand!r} is not a URL; give a stand URL, or --stations FILE that names it")
        stations = {s.id: s for s in load_stations(args.stations)}
        if args.stand not in stations:
            raise CommandError(f"no stand {args.stand!r} in {args.stations}; it has {', '.join(stations)}")
        station = stations[args.stand]
        if args.probe:
            station.probe_url = args.probe
        return station
    if not args.probe:
        raise CommandError("with a stand URL, give the probe's line too: --probe serial:///dev/... or socket://HOST:PORT")
    return Station(args.stand, args.stand, args.probe, {"name": args.stand})


def _operator(text: str) -> str:
    operator = (text or "").strip()
    if not operator or len(operator) > 64 or not operator.isprintable():
        raise CommandError("--operator must be a name of 1 to 64 printable characters (no control characters)")
    return operator


def run_calibrate(args) -> int:
    cli_options = _parse_options(args.option)
    operator = _operator(args.operator)
    station = _station_for(args)
    with closing(store.open_db(args.db)) as db:
        sync_shipped(db)
        procedure = get_procedure(db, args.procedure)
        known = {row["id"]: row for row in store.list_stands(db)}
        if station.id not in known or "://" not in args.stand:
            register_stations(db, [station])
        elif known[station.id].get("probe_url") != station.probe_url:
            store.upsert_stand(db, station.id, probe_url=station.probe_url)
        if args.stations:
            register_laboratory(db, args.stations)
    sequence = args.sequence or procedure.calibration
    changed = overrides(procedure, cli_options, args.sequence)
    options = {**procedure.options(), **cli_options}
    engine = RunEngine(args.db, bindings([station]))
    run_id = engine.start_run(station.id, args.serial, sequence, operator, options,
                              procedure={**procedure.reference(), "overrides": changed})
    print(f"run {run_id}: {procedure.name} v{procedure.version} ({sequence}) on {station.id}, probe {args.serial}, "
          f"operator {escape(operator)}")
    if changed:
        print("engineering run: procedure overridden: " + ", ".join(f"{k}={v!r}" for k, v in changed.items()))
    return _follow(engine, run_id, args.db, quiet=args.quiet)


def run_runs_resume(args) -> int:
    with closing(store.open_db(args.db)) as db:
        run = store.get_run(db, args.run_id)
        if run["state"] in store.TERMINAL_STATES:
            raise CommandError(f"run {args.run_id} is already {run['state']}: nothing to resume")
        stand = store.get_stand(db, run["stand_id"])
    if not stand.get("url") or not stand.get("probe_url"):
        raise CommandError(f"stand {run['stand_id']} has no URL or probe URL on record; it cannot be reached")
    station = Station(stand["id"], stand["url"], stand["probe_url"])
    engine = RunEngine(args.db, bindings([station]))
    engine.resume(args.run_id)
    print(f"run {args.run_id}: resumed at pose {run['poses_done'] + 1 if run.get('poses_done') is not None else '?'}")
    return _follow(engine, args.run_id, args.db, quiet=args.quiet)


def _follow(engine: RunEngine, run_id: int, db_path, quiet: bool) -> int:
    """Show progress until the run's thread ends; Ctrl-C aborts the run, SIGTERM leaves it resumable."""
    progress = _Progress(sys.stdout, quiet)
    stopping = threading.Event()

    def on_sigterm(signum, frame):  # the run stays unfinished: `rig runs resume` takes it up again
        stopping.set()

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    subscription: Subscription = engine.subscribe(run_id)
    try:
        while run_id in engine.active_runs():
            event = subscription.get(timeout_s=0.2)
            if event is not None:
                progress.show(event)
            if stopping.is_set():
                engine.shutdown()
                print(f"\nrun {run_id} left unfinished; continue it with: rig runs resume {run_id}")
                return EXIT_ERROR
        while (event := subscription.get(timeout_s=0)) is not None:
            progress.show(event)
    except KeyboardInterrupt:
        engine.abort(run_id, by="operator (Ctrl-C)")
        engine.wait(run_id, timeout_s=30)
    finally:
        subscription.close()
        signal.signal(signal.SIGTERM, previous)
    progress.end()
    with closing(store.open_db(db_path)) as db:
        state = store.get_run(db, run_id)
        certificates = store.find_certificates(db, run_id=run_id)
    if state["state"] == "awaiting_release":
        result = (_last_state_detail(db_path, run_id) or {}).get("result", "?")
        print(f"run {run_id} measured: {str(result).upper()} by the decision rule; awaiting QA's release "
              "(a QA user releases or rejects it in the browser or over the API)")
        return EXIT_AWAITING_RELEASE
    if state["state"] == "completed":
        number = certificates[0]["number"] if certificates else "(none)"
        result = certificates[0]["result"] if certificates else "fail"
        print(f"run {run_id} completed: {result.upper()}; certificate {number}")
        return EXIT_PASS if result == "pass" else EXIT_RESULT_FAIL
    print(f"run {run_id} {state['state']}: {state.get('reason') or ''}".rstrip(": "))
    return EXIT_ERROR


def _last_state_detail(db_path, run_id: int) -> dict | None:
    with closing(store.open_db(db_path)) as db:
        states = store.run_events(db, run_id, kind="state")
    return states[-1]["detail"] if states else None


class _Progress:
    """One line per step when not a terminal; a redrawn bar (pose k of n, pose, ETA) on a terminal."""

    def __init__(self, stream, quiet: bool):
        self.stream = stream
        self.quiet = quiet
        self.tty = stream.isatty()
        self.last_width = 0

    def show(self, event: dict) -> None:
        if self.quiet:
            return
        if event["type"] == "state":
            self._line(f"state: {event['state']}" + (f" ({event['reason']})" if event.get("reason") else ""))
        elif event["type"] == "retry":
            self._line(f"still no answer: {event['reason']}")
        elif event["type"] == "pose":
            total = event["poses_total"]
            done = event["pose_index"] + (1 if event["stage"] == "committed" else 0)
            width = 24
            filled = int(width * done / total) if total else 0
            eta = event.get("eta_s")
            eta_text = "ETA --" if eta is None else f"ETA {int(eta // 60)}m{int(eta % 60):02d}s"
            text = (f"[{'#' * filled}{'.' * (width - filled)}] pose {event['pose_index'] + 1}/{total} "
                    f"{event['phase']} position {event['position']} θ {event['inclination_deg']:+.1f}° "
                    f"φ {event['toolface_deg']:.1f}° {event['stage']:<11} {eta_text}")
            if self.tty:
                self.stream.write("\r" + text.ljust(self.last_width))
                self.stream.flush()
                self.last_width = len(text)
            elif event["stage"] == "committed":
                self.stream.write(text + "\n")
                self.stream.flush()

    def _line(self, text: str) -> None:
        if self.tty and self.last_width:
            self.stream.write("\n")
            self.last_width = 0
        self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty and self.last_width:
            self.stream.write("\n")


def run_runs_abort(args) -> int:
    with closing(store.open_db(args.db)) as db:
        run = store.get_run(db, args.run_id)
        stand = store.get_stand(db, run["stand_id"])
    station = Station(stand["id"], stand.get("url") or "", stand.get("probe_url") or "")
    engine = RunEngine(args.db, bindings([station]) if station.stand_url else {})
    print(f"run {args.run_id}: {engine.abort(args.run_id, by=args.operator)}")
    return 0


# ----- runs list / show --------------------------------------------------------------------------------
def run_runs_list(args) -> int:
    with closing(store.open_db(args.db)) as db:
        runs = store.list_runs(db, stand_id=args.stand, probe_serial=args.serial, state=args.state, limit=args.limit)
    if args.json:
        print(json.dumps(runs, indent=2, default=str))
        return 0
    print(f"{'id':>5}  {'state':<10} {'stand':<28} {'probe':<14} {'sequence':<18} {'poses':>7}  created")
    for run in runs:
        poses = f"{run.get('poses_done', 0)}/{run.get('poses_total') or '?'}"
        print(f"{run['id']:>5}  {run['state']:<10} {escape(run['stand_id'])[:28]:<28} "
              f"{escape(run['probe_serial'])[:14]:<14} {run['sequence_name'][:18]:<18} {poses:>7}  "
              f"{run['created_at'][:19]}")
    return 0


def run_runs_show(args) -> int:
    with closing(store.open_db(args.db)) as db:
        run = store.get_run(db, args.run_id)
        events = store.run_events(db, args.run_id)
        readings = store.committed_readings(db, args.run_id)
    if args.json:
        for reading in readings:
            reading.pop("raw_samples", None)
        print(json.dumps({"run": run, "events": events, "readings": readings}, indent=2, default=str))
        return 0
    print(f"run {run['id']}: {run['state']}" + (f" ({escape(run['reason'])})" if run.get("reason") else ""))
    procedure = run.get("procedure")
    if procedure:
        print(f"  {'procedure':<14} {procedure['name']} v{procedure['version']}"
              + (f" (overridden: {escape(procedure['overrides'])})" if procedure.get("overrides") else ""))
    for key in ("stand_id", "probe_serial", "sequence_name", "model", "operator", "created_at", "poses_done",
                "poses_total"):
        print(f"  {key:<14} {escape(run.get(key))}")
    print("journal:")
    for event in events:
        if event["kind"] == "pose":
            continue
        what = event["state"] or event["detail"].get("note") or ""
        print(f"  {event['at'][:19]}  {event['kind']:<6} {escape(what)}"
              + (f" — {escape(event['reason'])}" if event.get("reason") else ""))
    print(f"readings: {len(readings)} poses committed")
    return 0


EXPORT_COLUMNS = ["run_id", "phase", *CSV_FIELDS, "samples"]


def run_runs_export(args) -> int:
    """Committed readings (latest attempt of each pose) in the READINGS.csv columns of rig solve."""
    rows = []
    with closing(store.open_db(args.db)) as db:
        for run_id in args.run_ids:
            store.run_state(db, run_id)  # NotFound names an unknown run
            for reading in map(PoseReading.from_row, store.committed_readings(db, run_id)):
                if args.phase not in ("all", reading.phase_name):
                    continue
                rows.append({"run_id": run_id, "phase": reading.phase_name, "samples": reading.count,
                             **reading.values(CSV_FIELDS)})
    if not rows:
        raise CommandError(f"runs {', '.join(map(str, args.run_ids))} have no committed {args.phase} readings")
    columns = [c for c in EXPORT_COLUMNS if any(row.get(c) is not None for row in rows)]
    readings_csv.write(args.output, columns, [{c: ("" if row.get(c) is None else row[c]) for c in columns}
                                              for row in rows])
    print(f"wrote {len(rows)} readings of {len(args.run_ids)} run(s) to {args.output}")
    return 0


# ----- certificates --------------------------------------------------------------------------------
def run_certificates_list(args) -> int:
    with closing(store.open_db(args.db)) as db:
        found = store.find_certificates(db, serial=args.serial, date_from=args.date_from, date_to=args.date_to,
                                        stand_id=args.stand, result=args.result)
    if args.json:
        print(json_text(found, indent=2, default=str))
        return 0
    print(f"{'id':>5}  {'number':<19} {'probe':<14} {'stand':<24} {'result':<6} {'status':<10} issued")
    for cert in found:
        print(f"{cert['id']:>5}  {escape(cert['number']):<19} {escape(cert['probe_serial'][:14]):<14} "
              f"{escape(str(cert.get('stand_id'))[:24]):<24} {escape(cert['result']):<6} "
              f"{escape(cert.get('status', '')):<10} {escape(cert['issued_at'][:19])}")
    return 0


def run_certificates_show(args) -> int:
    with closing(store.open_db(args.db)) as db:
        record = store.get_certificate(db, args.id)
    cert = record["certificate"]
    if args.json:
        print(json_text(record, indent=2))
        return 0
    verification = cert.get("verification") or {}
    laboratory = cert.get("laboratory") or {}
    print(f"certificate {escape(cert['number'])} ({escape(record.get('status', 'valid'))}): probe "
          f"{escape(cert['probe_serial'])}, result {escape(cert['result']).upper()}")
    print(f"  laboratory {escape(laboratory.get('name'))}, {escape(laboratory.get('address'))}")
    print(f"  issued {escape(cert['issued_at'][:19])} by {escape(cert.get('authorised_by', {}).get('name'))}; "
          f"operator {escape(cert.get('operator'))}")
    print(f"  stand {escape(cert['stand']['id'])}; method {escape(cert['method']['model'])} on "
          f"{escape(cert['method']['sequence_name'])}")
    for angle in ("inclination", "toolface"):
        stats = verification.get(f"{angle}_error_deg") or {}
        if isinstance(stats.get("max_abs"), (int, float)) and isinstance(stats.get("rms"), (int, float)):
            print(f"  {angle:<12} max |error| {stats['max_abs']:.4f}°, rms {stats['rms']:.4f}°")
    signature = cert.get("signature") or {}
    print(f"  signed {escape(signature.get('signed_at'))} by key {escape(signature.get('key_id'))}")
    return 0


def run_certificates_export(args) -> int:
    from rig.certificates import firmware
    from rig.runner import certificate_files

    with closing(store.open_db(args.db)) as db:
        cert = store.get_certificate(db, args.id)["certificate"]
    output = Path(args.output)
    if args.format == "json":
        certificate_files.write_json(cert, output)
    elif args.format == "pdf":
        certificate_files.render_pdf(cert, output)
    else:
        output.write_text(firmware.certificate_coefficient_file(cert), encoding="utf-8")
    print(f"wrote {args.format} of certificate {escape(cert['number'])} to {escape(output)}")
    return 0


def run_certificates_verify(args) -> int:
    """VALID only for an intact certificate signed by a trusted key: the installation's own (current, or retired
    after what it signed), its trust store's, or --trust's. No installation and no --trust: nothing is trusted."""
    from rig.certificates import signing
    from rig.runner import keyring

    trusted = []
    for path in args.trust:
        try:
            trusted.append(signing.TrustedKey.of(Path(path).read_bytes(), label=f"--trust {path}"))
        except OSError as error:
            raise CommandError(f"cannot read the trusted key {escape(path)}: {error.strerror or error}") from None
        except (ValueError, TypeError) as error:
            raise CommandError(f"{escape(path)} is not an Ed25519 public key in PEM form ({error})") from None
    if keyring.installation_exists(args.db):
        if store.resolve_db_path(args.db).exists():
            with closing(store.open_db(args.db)) as db:
                trusted += keyring.trusted_keys(db)
        else:
            trusted += keyring.folder_trusted_keys(args.db)
    if not trusted:
        raise CommandError(signing.NO_TRUSTED_KEYS)
    try:
        verdict = signing.verdict_of_file_bytes(signing.read_certificate_file(args.file), trusted)
    except signing.CertificateFormatError as error:
        print(f"INVALID: {escape(error)}")
        return EXIT_ERROR
    print(("VALID: " if verdict.valid else "INVALID: ") + escape(verdict.reason))
    return 0 if verdict.valid else EXIT_ERROR
