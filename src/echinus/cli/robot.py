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


def _position_source(args: argparse.Namespace) -> Any:
    from echinus.hw import sources

    kind, _, arg = args.position_source.partition(":")
    if kind == "csv":
        return sources.CsvSource(arg, realtime=not args.follow, follow=args.follow)
    if kind == "udp":
        return _udp_source(args, arg)
    if kind == "aruco":
        if not args.camera:
            raise ConfigError("--position-source aruco:DEVICE needs --camera CALIB.toml (docs/firmware.md)")
        return sources.ArucoSource(int(arg) if arg.isdigit() else arg, sources.tracker_from_toml(args.camera))
    raise ConfigError(f"--position-source = {args.position_source!r} is unknown; allowed: csv:FILE, "
                      "udp:[HOST:]PORT, aruco:DEVICE")


def _config(args: argparse.Namespace) -> Any:
    """The run file (--config) with the flags over it; the flags alone without one."""
    from echinus.control.routes import Route
    from echinus.eval.robot_config import RobotRunConfig

    cfg = RobotRunConfig.from_toml(args.config) if args.config else RobotRunConfig()
    if args.path is not None:
        cfg.path = Route.preset(args.path) if FsPath(args.path).suffix not in (".csv", ".toml") else (
            Route.from_csv(args.path) if args.path.endswith(".csv") else Route.from_toml(args.path))
    if args.timeout is not None:
        cfg.timeout = args.timeout
    if args.gait and args.policy:
        raise ConfigError("--gait (an open-loop gait file) and --policy (a learned closed loop) exclude each other")
    if args.gait:
        cfg.controller = "open"
    elif cfg.controller == "open":
        raise ConfigError(f"{args.config}: run.controller = 'open' on a robot streams a gait file: give --gait "
                          "gait.csv (`echinus gait --config ...` writes one)")
    return cfg


def cmd_robot(args: argparse.Namespace) -> int:
    from echinus.control.gaitfile import GaitFile
    from echinus.control.routes import Route
    from echinus.hw import bridge, leg_stream, runlog, sources
    from echinus.util import validation as v

    cfg = _config(args)
    latency = v.in_range(cfg.sensors.camera_latency if args.camera_latency is None else args.camera_latency,
                         "--camera-latency", 0.0, 1.0, unit="s")
    _check_serial(args.port, args.baud)
    if cfg.timeout is not None:
        v.in_range(cfg.timeout, "--timeout", 0.0, 1e6, lo_open=True, unit="s")
    # the names runlog.write_robot_run writes: a user's folder there is refused now, not after the run
    files.check_out_dir(args.out, outputs=("trajectory.csv", "summary.json", "telemetry.csv", "positions.csv"))
    spec, path = cfg.robot, cfg.path
    gait_file = GaitFile.read(args.gait, robot=spec) if args.gait else None
    policy = None
    if args.policy:  # the policy's [gait] is the law under it, as for `echinus run --policy`
        from echinus.control.law_files import load_policy

        policy = load_policy(args.policy)
        cfg.gait = policy.gait
    if gait_file is None and not args.position_source:
        raise ConfigError("--position-source is needed to track a path (or give --gait FILE: open loop)")
    source = _position_source(args) if args.position_source else None
    extra: dict[str, Any] = {"port": str(args.port), "position_source": args.position_source}
    if gait_file is not None:  # open loop: the gait's commands streamed as LEGS frames (paper Fig. 10)
        pinfo = gait_file.meta.get("path")
        if isinstance(pinfo, dict) and "points" in pinfo:
            path = Route(pinfo["points"], name=str(pinfo.get("name", "gait")), closed=bool(pinfo.get("closed", False)))
        timeout = cfg.timeout if cfg.timeout is not None else gait_file.duration + 5.0
        res = leg_stream.run_legs(args.port, leg_stream.GaitPlayer(gait_file), spec, rate=1.0 / gait_file.tick_period,
                                  timeout=timeout, position_source=source, baud=args.baud)
        extra["gait_file"] = str(args.gait)
        print(f"outcome {res.outcome}, {len(res.commands if res.commands is not None else [])} of "
              f"{gait_file.ticks} gait ticks sent, {res.frames_sent} frames sent")
    elif policy is not None:  # the tracker and the learned policy on the host, LEGS frames at 100 Hz
        from echinus.hw.host_controller import HostController

        assert source is not None  # checked above
        host = HostController(spec, path, policy=policy, yaw_align=cfg.yaw_align, camera_latency=latency)
        res = leg_stream.run_legs(args.port, host, spec, rate=host.rate,
                                  timeout=cfg.timeout if cfg.timeout is not None else 600.0,
                                  position_source=source, baud=args.baud)
        res.progress = float(host.ctl.tracker.progress)
        cost = host.cost()
        extra.update({"policy_file": str(args.policy), "host_law": "policy", "host_cpu_us_per_tick": cost,
                      "host_yaw_align": host.align.sent})
        print(f"outcome {res.outcome}, progress {res.progress:.2f} of {path.length:.2f} m, {len(res.time)} position "
              f"samples, {res.frames_sent} frames sent; the policy on the host: {cost['mean_us']:.0f} us CPU a "
              f"tick (median {cost['median_us']:.0f}, max {cost['max_us']:.0f})")
    else:
        assert source is not None  # checked above
        res = bridge.run_robot(args.port, path, source, gait=cfg.gait, spec=spec,
                               timeout=cfg.timeout if cfg.timeout is not None else 600.0, baud=args.baud,
                               yaw_align=cfg.yaw_align, camera_latency=latency)
        print(f"outcome {res.outcome}, progress {res.progress:.2f} of {path.length:.2f} m, {len(res.time)} position "
              f"samples, {res.frames_sent} frames sent")
    # the run folder `echinus calibrate` reads (docs/calibration.md)
    for p in runlog.write_robot_run(args.out, res, spec, path, cfg.gait, camera_latency=latency, baud=args.baud,
                                    terrain=cfg.terrain, contact=cfg.contact, extra=extra,
                                    controller=cfg.controller):
        print(f"  {p}")
    if args.mcap:  # the run folder also as MCAP (docs/formats.md "MCAP logs")
        from echinus.hw.mcap_log import write_mcap

        print(f"  {write_mcap(args.out)}")
    if isinstance(source, sources.UdpSource):
        print(f"udp: {source.received} fixes accepted; dropped: "
              + ", ".join(f"{k} {n}" for k, n in source.dropped.items()))
    return 0 if res.outcome in ("reached", "done") else 1


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("robot", help="drive a real robot: tracker on the host, heading commands over serial")
    p.add_argument("--port", required=True, help="serial port of the robot's Arduino, e.g. /dev/ttyACM0")
    p.add_argument("--config", help="run TOML as for `echinus run` ([path], [gait], [sensors], [yaw_align], "
                                    "[terrain], [contact]); what a robot cannot honour is refused, naming the key")
    p.add_argument("--gait", help="open loop: stream this gait file (`echinus gait`'s gait.csv) as LEGS frames "
                                  "(protocol 5), the paper's Fig. 10 on the robot; no position source needed")
    p.add_argument("--policy", help="a learned policy.toml (echinus train): it runs on the host with the tracker "
                                    "and streams the leg speeds as LEGS frames (protocol 5) at 100 Hz; needs "
                                    "--position-source")
    p.add_argument("--path", help="line | s | o | l | eight, or a waypoint file (default: the config's, else s)")
    p.add_argument("--position-source",
                   help="csv:FILE (t, x, y rows), udp:[HOST:]PORT (datagrams 't,x,y'), aruco:DEVICE; needed to "
                        "track a path, optional (recorded only) with --gait")
    p.add_argument("--camera", help="camera calibration TOML for aruco (docs/firmware.md)")
    p.add_argument("--bind", help="udp: the address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--allow-from", action="append",
                   help="udp: accept fixes only from these senders (addresses or networks, comma-separated)")
    p.add_argument("--udp-key-file", help="udp: a shared key; datagrams must carry HMAC-SHA256 (docs/formats.md)")
    p.add_argument("--follow", action="store_true", help="csv: keep reading as the file grows (live tracker)")
    p.add_argument("--timeout", type=float,
                   help="[s] wall clock (default: the config's run.timeout, else 600; --gait: its duration + 5)")
    p.add_argument("--baud", type=int, default=115200, help="serial baud rate (default: %(default)s)")
    p.add_argument("--mcap", action="store_true", help="also write run.mcap (Foxglove; needs echinus[logs])")
    p.add_argument("--out", default="out/robot",
                   help="run folder to record into, as `echinus run` writes it (default: %(default)s)")
    p.add_argument("--camera-latency", type=float,
                   help="[s] the position source's delay from capture to sending (default: the config's "
                        "sensors.camera_latency, else defaults.toml's, the prototype camera's 0.05 s)")
    p.set_defaults(func=cmd_robot)
