"""Device commands: `rig sim`, `rig stand status|move|stop|home STAND`, `rig probe read|identify PROBE`,
`rig probe drivers`.

STAND and PROBE are URLs (see rig.stand.open_stand / rig.probe.open_probe) or names from a stations
file (docs/stations.md: the one format `rig calibrate` and `rig serve` read too; a stand's name also
names its probe), given by --stations (or --config) or RIG_STATIONS (or RIG_DEVICES). Device errors
become one-line messages that name the device.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading

from rig.cli.errors import CommandError
from rig.transport.errors import DeviceError


def register(subparsers) -> None:
    sim = subparsers.add_parser("sim", help="run simulated stands with probes over Modbus TCP/RTU, ASCII and serial")
    sim.add_argument("--stands", type=int, default=1, help="number of stands (default 1)")
    sim.add_argument("--modbus-port", type=int, default=5020,
                     help="Modbus TCP port of stand 1; stand k gets PORT+k-1 (default 5020; 0: free ports)")
    sim.add_argument("--probe-port", type=int, default=None,
                     help="probe TCP port of stand 1 (default MODBUS_PORT + 10·ceil(N/10))")
    sim.add_argument("--control-port", type=int, default=0, help="control socket port (default: a free one)")
    sim.add_argument("--time-scale", type=float, default=1.0, help="sim seconds per wall second (default 1)")
    sim.add_argument("--seed", type=int, default=1, help="seed of stand 1's probe and pose errors (default 1)")
    sim.add_argument("--map", default="tx3s", help="register map name or TOML path (default tx3s)")
    sim.add_argument("--commands", default="tx3s-ascii", help="ASCII command set name or TOML path")
    sim.add_argument("--fault", action="append", default=[], metavar="[STAND:]NAME[=VALUE]",
                     help="switch a fault on at start, e.g. sim-1:estop, 2:delay_s=0.3, drop_rate=0.1 (repeatable)")
    sim.add_argument("--magnetometer", action="store_true",
                     help="probes with a magnetometer too (channels bx, by, bz in nT)")
    sim.add_argument("--field-nt", type=float, default=None, help="the site's total field, nT (with --magnetometer)")
    sim.add_argument("--dip-deg", type=float, default=None, help="the site's dip, degrees (with --magnetometer)")
    sim.add_argument("--probe-format", default=None, metavar="FILE",
                     help="the probes speak this probe format (a shipped name such as vendor-c, or a TOML path; "
                          "it needs a [simulator] table) instead of the project's own sentences")
    sim.set_defaults(handler=run_sim)

    stand = subparsers.add_parser("stand", help="talk to a stand: status, move, stop, home")
    stand_actions = stand.add_subparsers(dest="action", metavar="ACTION", required=True)
    for action, help_text in (("status", "print pose, motion and alarms"), ("move", "move to a pose"),
                              ("stop", "stop the axes"), ("home", "home the axes"),
                              ("reset", "clear latched alarms")):
        sub = stand_actions.add_parser(action, help=help_text)
        sub.add_argument("stand", metavar="STAND", help="URL (modbus-tcp://HOST:PORT, ...) or configured name")
        _device_options(sub)
        if action in ("move", "home"):
            if action == "move":
                sub.add_argument("--inclination", type=float, required=True, metavar="DEG")
                sub.add_argument("--toolface", type=float, required=True, metavar="DEG")
                sub.add_argument("--azimuth", type=float, default=0.0, metavar="DEG")
            sub.add_argument("--wait", action="store_true", help="wait until in position")
            sub.add_argument("--wait-timeout", type=float, default=120.0, metavar="S")
            sub.add_argument("--tolerance", type=float, default=0.01, metavar="DEG")
            sub.add_argument("--dwell", type=float, default=0.2, metavar="S")
        sub.set_defaults(handler=run_stand)

    probe = subparsers.add_parser("probe", help="talk to a probe: identify, read; list the probe drivers")
    probe_actions = probe.add_subparsers(dest="action", metavar="ACTION", required=True)
    for action, help_text in (("read", "sample N readings and print their statistics"),
                              ("identify", "print serial, firmware and channels")):
        sub = probe_actions.add_parser(action, help=help_text)
        sub.add_argument("probe", metavar="PROBE", help="URL (serial:///dev/pts/9, socket://HOST:PORT) or name")
        _device_options(sub)
        sub.add_argument("--format", default=None, metavar="FILE",
                         help="probe format file or shipped name (default: the URL's ?format=, else rig-sentences)")
        if action == "read":
            sub.add_argument("--count", type=int, default=64, help="readings to average (default 64)")
            sub.add_argument("--raw", action="store_true",
                             help="print every line sent and received, and how the format parsed it")
        sub.set_defaults(handler=run_probe)
    drivers = probe_actions.add_parser("drivers", help="list the probe and stand drivers: built in, formats, plugins")
    drivers.add_argument("--json", action="store_true", help="machine-readable output")
    drivers.set_defaults(handler=run_probe_drivers)


def _device_options(parser) -> None:
    parser.add_argument("--stations", "--config", dest="config",
                        default=os.environ.get("RIG_STATIONS") or os.environ.get("RIG_DEVICES"), metavar="FILE",
                        help="stations file that names the stands and their probes (default: $RIG_STATIONS, "
                             "else $RIG_DEVICES)")
    parser.add_argument("--timeout", type=float, default=None, metavar="S", help="per-request timeout")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def load_devices_config(path: str | None) -> dict | None:
    """The names a stations file gives (its stands, and each stand's probe under the stand's name)."""
    if not path:
        return None
    from rig.runner.stations import StationsError, devices_config, load_stations

    try:
        return devices_config(load_stations(path, need_probe=False))
    except StationsError as error:
        raise CommandError(str(error)) from None


def run_stand(args) -> int:
    from rig.stand import open_stand

    stand = open_stand(args.stand, load_devices_config(args.config), timeout_s=args.timeout)
    try:
        if args.action == "move":
            stand.move_to(args.inclination, args.toolface, args.azimuth)
        elif args.action == "home":
            stand.home()
        elif args.action == "stop":
            stand.stop()
        elif args.action == "reset":
            stand.reset_alarms()  # NoResetCommand (a DeviceError) says the stand has none
        if getattr(args, "wait", False):
            state = stand.wait_in_position(args.wait_timeout, args.tolerance, args.dwell)
        else:
            state = stand.read_state()
    except DeviceError as error:
        raise CommandError(str(error)) from None
    finally:
        stand.close()
    _print_state(stand.name, state, args.json)
    return 0


def _print_state(name: str, state, as_json: bool) -> None:
    data = {"stand": name, "inclination_deg": state.inclination_deg, "toolface_deg": state.toolface_deg,
            "azimuth_deg": state.azimuth_deg, "moving": state.moving, "in_position": state.in_position,
            "alarms": state.alarms}
    if as_json:
        print(json.dumps(data))
        return
    motion = "moving" if state.moving else ("in position" if state.in_position else "idle")
    print(f"{name}: inclination {state.inclination_deg:9.4f} deg  toolface {state.toolface_deg:9.4f} deg  "
          f"azimuth {state.azimuth_deg:9.4f} deg  {motion}  alarms: {', '.join(state.alarms) or 'none'}")


def run_probe(args) -> int:
    from rig.probe import open_probe

    options = {"format": args.format} if args.format else {}
    probe = open_probe(args.probe, load_devices_config(args.config), timeout_s=args.timeout, **options)
    raw = getattr(args, "raw", False)
    if raw:
        if not hasattr(probe, "trace"):
            probe.close()
            raise CommandError(f"{probe.name}: --raw shows the lines of a probe format; this driver has none")
        probe.trace = []
    identity = sample = None
    failure = None
    try:
        identity = probe.identify()
        sample = probe.sample(args.count) if args.action == "read" else None
    except DeviceError as error:
        failure = str(error)
    finally:
        probe.close()
    if raw:
        _print_trace(probe, identity, args.json)
    if failure is not None:
        raise CommandError(failure)
    if raw:
        return 0
    if args.json:
        data = {"serial": identity.serial, "firmware": identity.firmware, "channels": identity.channels,
                "sample_rate_hz": identity.sample_rate_hz}
        if sample is not None:
            data.update(stats={k: vars(v) for k, v in sample.channels.items()}, rejected=sample.rejected,
                        stationary=sample.stationary, spread_g=sample.spread_g, drift_g=sample.drift_g)
        print(json.dumps(data))
        return 0
    print(f"probe {identity.serial}  firmware {identity.firmware or '-'}  channels {', '.join(identity.channels)}")
    if sample is not None:
        for name, stats in sample.channels.items():
            print(f"  {name:14s} mean {stats.mean:+.6f}  std {stats.std:.6f}  n {stats.count}")
        rejected = ", ".join(f"{k} {v}" for k, v in sample.rejected.items())
        verdict = "stationary" if sample.stationary else "NOT stationary"
        print(f"  {verdict} (spread {sample.spread_g:.6f} g, drift {sample.drift_g:.6f} g); rejected: {rejected}")
    return 0


def _print_trace(probe, identity, as_json: bool) -> None:
    """Every line of the exchange, in order: what was sent, what came back, and what the format made of it."""
    channels = identity.channels if identity is not None else list(probe.format.channels)
    if as_json:
        for direction, text, parsed in probe.trace:
            entry = {"direction": {">": "sent", "<": "received", "!": "timeout"}[direction], "line": text}
            if parsed is not None:
                entry.update(kind=parsed.kind, reason=parsed.reason or None, detail=parsed.detail or None,
                             groups=parsed.groups or None,
                             values=dict(zip(channels, parsed.values)) if parsed.kind == "frame" else None)
            print(json.dumps({k: v for k, v in entry.items() if v is not None}))
        return
    print(f"format {probe.format.name} ({probe.format.source}), {probe.format.mode} mode")
    for direction, text, parsed in probe.trace:
        if parsed is None:
            print(f"> {text!r}" if direction == ">" else f"! {text}")
            continue
        if parsed.kind == "frame":
            meaning = "frame    " + "  ".join(f"{n}={v:.6g}" for n, v in zip(channels, parsed.values))
        elif parsed.kind == "rejected":
            meaning = f"REJECTED ({parsed.reason}) {parsed.detail}"
        elif parsed.kind == "skipped":
            meaning = f"skipped  {parsed.detail}"
        else:
            meaning = f"{parsed.kind:8s} " + "  ".join(f"{k}={v}" for k, v in parsed.groups.items())
        shown = f"< {text!r}" if parsed.kind != "skipped" else "< ..."
        print(f"{shown:44s} {meaning}")


def run_probe_drivers(args) -> int:
    from rig.probe import BUILTIN_SCHEMES, PLUGIN_GROUP
    from rig.probe.probe_format import FORMATS_DIR, load_probe_format, shipped_formats
    from rig.stand import SCHEMES as STAND_SCHEMES
    from rig.transport.plugins import describe, installed

    formats = []
    for name in shipped_formats():
        try:
            loaded = load_probe_format(name)
            formats.append({"name": name, "device": loaded.name, "mode": loaded.mode,
                            "path": str(FORMATS_DIR / f"{name}.toml")})
        except ValueError as error:  # a broken shipped file is shown, not hidden
            formats.append({"name": name, "error": str(error)})
    data = {"probes": {"built_in": [f"{s}://" for s in BUILTIN_SCHEMES], "formats": formats,
                       "plugins": [describe(e) for e in installed(PLUGIN_GROUP).values()]},
            "stands": {"built_in": [f"{s}://" for s in STAND_SCHEMES],
                       "plugins": [describe(e) for e in installed("rig.stands").values()]}}
    if args.json:
        print(json.dumps(data))
        return 0
    print("probe drivers")
    print(f"  built in: {', '.join(data['probes']['built_in'])}  (any probe format: ?format=NAME_OR_PATH)")
    for entry in formats:
        detail = entry.get("error") or f"{entry['device']}, {entry['mode']} mode  {entry['path']}"
        print(f"  format {entry['name']:16s} {detail}")
    for kind in ("probes", "stands"):
        if kind == "stands":
            print("stand drivers")
            print(f"  built in: {', '.join(data['stands']['built_in'])}")
        plugins = data[kind]["plugins"]
        if not plugins:
            print(f"  plugins (entry points rig.{kind}): none installed")
        for plugin in plugins:
            print(f"  plugin {plugin['scheme'] + '://':16s} {plugin['object']}  from {plugin['package']} "
                  f"{plugin['version']}".rstrip())
    return 0


def run_sim(args) -> int:
    from rig.runner.gc_pauses import freeze_startup_objects
    from rig.sim import SimulatedLine, parse_fault_option

    faults = [parse_fault_option(text) for text in args.fault]
    if (args.field_nt is not None or args.dip_deg is not None) and not args.magnetometer:
        raise CommandError("--field-nt and --dip-deg describe the field a magnetometer sees: add --magnetometer")
    line = SimulatedLine(args.stands, args.modbus_port, args.time_scale, args.seed, probe_port=args.probe_port,
                         control_port=args.control_port, register_map=args.map, command_set=args.commands,
                         magnetometer=args.magnetometer, field_nT=args.field_nt, dip_deg=args.dip_deg,
                         probe_format=args.probe_format)
    for stand, name, value in faults:  # before serving, so the first request already sees them
        line.set_fault(stand, name, value)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        line.start()
        freeze_startup_objects()
        print(json.dumps(line.endpoints()), flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        line.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("rig sim: stopped", file=sys.stderr)
    return 0
