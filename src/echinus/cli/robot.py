"""``echinus robot``: drive a real robot over serial (docs/firmware.md)."""

from __future__ import annotations

import argparse
from pathlib import Path as FsPath
from typing import Any

from echinus.util import files
from echinus.util.validation import ConfigError


def _udp_source(args: argparse.Namespace, arg: str) -> Any:
    """The UDP position source the flags ask for: bound to localhost unless --bind (or udp:HOST:PORT)."""
    from echinus.hw import sources
    from echinus.model.robot import RobotSpec
    from echinus.util import validation as v

    host, _, port_s = arg.rpartition(":")
    if host and args.bind and host != args.bind:
        raise ConfigError(f"--position-source udp:{arg} and --bind {args.bind} name different addresses")
    try:
        port = v.integer(int(port_s) if port_s else 5005, "--position-source udp: PORT", 0, 65535)
    except ConfigError:
        raise
    except ValueError:
        raise ConfigError(f"--position-source udp:{arg}: PORT = {port_s!r} is not a number") from None
    key = None
    if args.udp_key_file:
        kp = FsPath(args.udp_key_file)
        if not kp.is_file():
            raise ConfigError(f"--udp-key-file {kp}: no such file")
        key = kp.read_bytes().strip()
        if not key:
            raise ConfigError(f"--udp-key-file {kp}: the key is empty")
    allow = [a.strip() for a in ",".join(args.allow_from or []).split(",") if a.strip()] or None
    try:
        return sources.UdpSource(host or args.bind or "127.0.0.1", port, allow_from=allow, key=key,
                                 max_speed=sources.max_roll_speed(RobotSpec.paper12()))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    except OSError as e:
        raise ConfigError(f"--position-source udp:{arg}: cannot bind: {e.strerror or e}") from None


BAUD_RATES = (300, 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 250000, 460800, 500000, 921600,
              1000000, 2000000)


def _check_serial(port: str, baud: int) -> None:
    """Before any work: a baud rate a serial line has, and a port that exists (a pyserial URL passes)."""
    if baud not in BAUD_RATES:
        raise ConfigError(f"--baud {baud} is not a serial baud rate; allowed: {', '.join(map(str, BAUD_RATES))}")
    if "://" not in str(port):
        try:
            ok = FsPath(port).exists()
        except OSError:
            ok = False
        if not ok:
            raise ConfigError(f"--port {str(port)[:200]}: no such device (is the robot plugged in? e.g. /dev/ttyACM0)")


def cmd_robot(args: argparse.Namespace) -> int:
    from echinus.control.gait import GaitParams
    from echinus.control.routes import Route
    from echinus.control.sensors import SensorConfig
    from echinus.hw import bridge, runlog, sources
    from echinus.model.robot import RobotSpec
    from echinus.util import validation as v

    latency = v.in_range(SensorConfig().camera_latency if args.camera_latency is None else args.camera_latency,
                         "--camera-latency", 0.0, 1.0, unit="s")
    _check_serial(args.port, args.baud)
    v.in_range(args.timeout, "--timeout", 0.0, 1e6, lo_open=True, unit="s")
    # the names runlog.write_robot_run writes: a user's folder there is refused now, not after the run
    files.check_out_dir(args.out, outputs=("trajectory.csv", "summary.json", "telemetry.csv", "positions.csv"))
    path = Route.preset(args.path) if FsPath(args.path).suffix not in (".csv", ".toml") else (
        Route.from_csv(args.path) if args.path.endswith(".csv") else Route.from_toml(args.path))
    kind, _, arg = args.position_source.partition(":")
    source: Any
    if kind == "csv":
        source = sources.CsvSource(arg, realtime=not args.follow, follow=args.follow)
    elif kind == "udp":
        source = _udp_source(args, arg)
    elif kind == "aruco":
        if not args.camera:
            raise ConfigError("--position-source aruco:DEVICE needs --camera CALIB.toml (docs/firmware.md)")
        source = sources.ArucoSource(int(arg) if arg.isdigit() else arg, sources.tracker_from_toml(args.camera))
    else:
        raise ConfigError(f"--position-source = {args.position_source!r} is unknown; allowed: csv:FILE, "
                          "udp:[HOST:]PORT, aruco:DEVICE")
    spec, gait = RobotSpec.paper12(), GaitParams()
    res = bridge.run_robot(args.port, path, source, gait=gait, spec=spec, timeout=args.timeout, baud=args.baud)
    print(f"outcome {res.outcome}, progress {res.progress:.2f} of {path.length:.2f} m, {len(res.time)} position "
          f"samples, {res.frames_sent} frames sent")
    # the run folder `echinus calibrate` reads (docs/calibration.md)
    for p in runlog.write_robot_run(args.out, res, spec, path, gait, camera_latency=latency, baud=args.baud,
                                    extra={"port": str(args.port), "position_source": args.position_source}):
        print(f"  {p}")
    if isinstance(source, sources.UdpSource):
        print(f"udp: {source.received} fixes accepted; dropped: "
              + ", ".join(f"{k} {n}" for k, n in source.dropped.items()))
    return 0 if res.outcome == "reached" else 1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("robot", help="drive a real robot: tracker on the host, heading commands over serial")
    p.add_argument("--port", required=True, help="serial port of the robot's Arduino, e.g. /dev/ttyACM0")
    p.add_argument("--path", default="s", help="line | s | o | l | eight, or a waypoint file (default: s)")
    p.add_argument("--position-source", required=True,
                   help="csv:FILE (t, x, y rows), udp:[HOST:]PORT (datagrams 't,x,y'), aruco:DEVICE")
    p.add_argument("--camera", help="camera calibration TOML for aruco (docs/firmware.md)")
    p.add_argument("--bind", help="udp: the address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--allow-from", action="append",
                   help="udp: accept fixes only from these senders (addresses or networks, comma-separated)")
    p.add_argument("--udp-key-file", help="udp: a shared key; datagrams must carry HMAC-SHA256 (docs/formats.md)")
    p.add_argument("--follow", action="store_true", help="csv: keep reading as the file grows (live tracker)")
    p.add_argument("--timeout", type=float, default=600.0, help="[s] wall clock (default: %(default)s)")
    p.add_argument("--baud", type=int, default=115200, help="serial baud rate (default: %(default)s)")
    p.add_argument("--out", default="out/robot",
                   help="run folder to record into, as `echinus run` writes it (default: %(default)s)")
    p.add_argument("--camera-latency", type=float,
                   help="[s] the position source's delay from capture to sending (default: camera_latency of "
                        "defaults.toml's [sensors], the prototype camera's 0.05 s)")
    p.set_defaults(func=cmd_robot)
