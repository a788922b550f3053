"""``refswarm run --mavlink`` and ``--stream-setpoints``: the MAVLink bridge in mission runs
(issue 6, items 1-3 and 5 in a multi-process run).

The launcher (``refswarm run``) turns its MAVLink options into per-vehicle arguments of the
``refswarm vehicle`` processes (:func:`vehicle_arguments`); each vehicle process attaches a
:class:`refswarm.agents.mavlink_vehicle.TeamBridge` to its quadrotor (:func:`attach`) right after
building it, so the vehicle's tick and the launcher's clock are untouched:

- ``--mavlink``: vehicle ``i`` is the PX4-SITL-style MAVLink vehicle with system id ``i``
  (:class:`refswarm.comms.mavlink.VehicleEndpoint`): telemetry to 127.0.0.1:``api_base + i - 1``
  (default 14540, MAVSDK / MAVSDK-Python listen there) and to 127.0.0.1:``gcs_port`` (default
  14550, QGroundControl / MAVProxy), bound to ``bind_base + i - 1`` (default 14580; 0 = any
  free port), its traffic logged to ``<run dir>/vehicle-<i>.tlog``.  Outside OFFBOARD it flies
  its team reference (shown in POSITION_TARGET_LOCAL_NED); in OFFBOARD the streamed setpoint
  replaces the team reference as its controller's target (the replica, the decisions and the
  reference of the team are unchanged: teammates still plan with the reference).
- ``--stream-setpoints URL_TEMPLATE``: each vehicle process streams its own team reference
  (position, velocity, acceleration, yaw, NED) to the external autopilot at
  ``URL_TEMPLATE.format(id=i, port=stream_base + i - 1)`` with a
  :class:`refswarm.comms.setpoint_streamer.SetpointLink` (default 50 Hz, PX4 offboard sequence or
  ArduPilot GUIDED), on its own thread.  The run's own vehicles keep flying their references
  (they are the simulated shadow of the external vehicles; the score is the shadow's).

Both need the real-time clock: they imply ``--realtime`` (a lockstep run goes as fast as the
processes can, which no autopilot or ground station can follow).
"""

from __future__ import annotations

import os
from pathlib import Path

MAVLINK_KEY_ENV = "REFSWARM_MAVLINK_KEY"
DEFAULT_HOME = "47.397742,8.545594,488.0"  # PX4 SITL's default home (Zurich)


def add_run_arguments(run) -> None:
    """The MAVLink options of ``refswarm run``."""
    g = run.add_argument_group("MAVLink (real time; quadrotor missions)")
    g.add_argument(
        "--mavlink",
        action="store_true",
        help="every vehicle is a PX4-SITL-style MAVLink vehicle (implies --realtime)",
    )
    g.add_argument(
        "--mavlink-api-base", type=int, default=14540,
        help="vehicle i sends to 127.0.0.1:BASE+i-1 (developer API; default 14540; 0: none)",
    )  # fmt: skip
    g.add_argument(
        "--mavlink-gcs-port", type=int, default=14550,
        help="every vehicle also sends to 127.0.0.1:PORT (ground station; default 14550; 0: none)",
    )  # fmt: skip
    g.add_argument(
        "--mavlink-bind-base", type=int, default=14580,
        help="vehicle i's socket is bound to 127.0.0.1:BASE+i-1 (default 14580; 0: any port)",
    )  # fmt: skip
    g.add_argument(
        "--home",
        help="LAT,LON,ALT of the local origin (GLOBAL_POSITION_INT, HOME_POSITION; default: "
        "the mission's home, else PX4 SITL's 47.397742,8.545594,488.0)",
    )  # fmt: skip
    g.add_argument("--mavlink-key", help="MAVLink 2 signing key: 64 hex digits or a passphrase")
    g.add_argument(
        "--mavlink-params", metavar="FILE",
        help="preset every vehicle's parameters from this QGroundControl .params file "
        "(changes are saved to <run dir>/vehicle-<i>.params)",
    )  # fmt: skip
    g.add_argument(
        "--stream-setpoints", metavar="URL_TEMPLATE",
        help="stream each vehicle's team reference to an external autopilot, e.g. "
        "udpin:127.0.0.1:{port} ({id} = vehicle id, {port} = --stream-base-port + id - 1); "
        "implies --realtime",
    )  # fmt: skip
    g.add_argument("--stream-base-port", type=int, default=14540, help="{port} of vehicle 1")
    g.add_argument("--stream-rate", type=float, default=50.0, help="setpoints per second (20..500)")
    g.add_argument("--stream-autopilot", default="px4", choices=("px4", "ardupilot"))
    g.add_argument(
        "--stream-takeoff-altitude", type=float, help="ArduPilot: takeoff height after arming"
    )


def add_vehicle_arguments(veh) -> None:
    """The per-vehicle MAVLink options of ``refswarm vehicle`` (set by the launcher)."""
    veh.add_argument(
        "--mavlink", action="store_true", help="be a PX4-SITL-style MAVLink vehicle too"
    )
    veh.add_argument("--mavlink-bind", type=int, default=0, help="local UDP port (0: any)")
    veh.add_argument(
        "--mavlink-dest", action="append", default=[], metavar="HOST:PORT",
        help="send MAVLink telemetry there (repeatable)",
    )  # fmt: skip
    veh.add_argument("--home", default=DEFAULT_HOME, help="LAT,LON,ALT of the local origin")
    veh.add_argument("--tlog", help="MAVLink traffic log of this vehicle")
    veh.add_argument("--mavlink-params", help="preset parameters from this .params file")
    veh.add_argument("--mavlink-params-path", help="save parameter changes to this file")
    veh.add_argument("--stream-url", help="stream the team reference to this autopilot")
    veh.add_argument("--stream-rate", type=float, default=50.0, help="setpoints per second")
    veh.add_argument(
        "--stream-autopilot", default="px4", choices=("px4", "ardupilot"),
        help="the autopilot's offboard/guided sequence",
    )  # fmt: skip
    veh.add_argument(
        "--stream-takeoff-altitude", type=float, help="ArduPilot: takeoff height after arming"
    )
    veh.add_argument("--stream-tlog", help="log of the stream's traffic")


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise ValueError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def vehicle_arguments(args, mission, out_dir: Path) -> dict[int, list[str]]:
    """Per-vehicle ``refswarm vehicle`` arguments for the run's MAVLink options.

    Raises ValueError (one line) for unusable options or a mission without quadrotors.  Sets
    ``REFSWARM_MAVLINK_KEY`` in this process's environment (inherited by the vehicles; a key
    never goes on a command line).
    """
    from refswarm.comms.mavlink.protocol import expand_url, signing_key

    if not (args.mavlink or args.stream_setpoints):
        return {}
    kinds = {v.id: v.kind or mission.team.kind for v in mission.team.vehicles}
    others = sorted(i for i, k in kinds.items() if k != "quadrotor")
    if others:
        raise ValueError(
            f"--mavlink / --stream-setpoints fly quadrotors: vehicles {others} are not of "
            "kind quadrotor"
        )
    if args.home is not None:
        home = args.home
        _floats(home, 3, "--home")
    elif mission.home is not None:
        home = ",".join(repr(float(x)) for x in mission.home)
    else:
        home = DEFAULT_HOME
    for name in ("mavlink_api_base", "mavlink_gcs_port", "mavlink_bind_base", "stream_base_port"):
        val = getattr(args, name)
        if not 0 <= val < 65536 - 250:
            raise ValueError(f"--{name.replace('_', '-')}: port out of range ({val})")
    if not 20.0 <= args.stream_rate <= 500.0:
        raise ValueError(f"--stream-rate must be in [20, 500] Hz, got {args.stream_rate:g}")
    if args.mavlink_key:
        os.environ[MAVLINK_KEY_ENV] = signing_key(args.mavlink_key).hex()
    params_file = getattr(args, "mavlink_params", None)
    if params_file:
        from refswarm.comms.mavlink.parameters import load_params_file

        load_params_file(params_file)  # ParamFileError (a ValueError) names file, line, field
        params_file = str(Path(params_file).resolve())
    out = {}
    run_dir = Path(out_dir).resolve()
    for i in kinds:
        a: list[str] = []
        if args.mavlink:
            bind = args.mavlink_bind_base + i - 1 if args.mavlink_bind_base else 0
            a += ["--mavlink", "--mavlink-bind", str(bind), "--home", home]
            if args.mavlink_api_base:
                a += ["--mavlink-dest", f"127.0.0.1:{args.mavlink_api_base + i - 1}"]
            if args.mavlink_gcs_port:
                a += ["--mavlink-dest", f"127.0.0.1:{args.mavlink_gcs_port}"]
            a += ["--tlog", str(run_dir / f"vehicle-{i}.tlog")]
            a += ["--mavlink-params-path", str(run_dir / f"vehicle-{i}.params")]
            if params_file:
                a += ["--mavlink-params", params_file]
        if args.stream_setpoints:
            url = expand_url(args.stream_setpoints, i, args.stream_base_port)
            a += ["--stream-url", url, "--stream-rate", repr(args.stream_rate)]
            a += ["--stream-autopilot", args.stream_autopilot]
            a += ["--stream-tlog", str(run_dir / f"stream-{i}.tlog")]
            if args.stream_takeoff_altitude is not None:
                a += ["--stream-takeoff-altitude", repr(args.stream_takeoff_altitude)]
        out[i] = a
    run_dir.mkdir(parents=True, exist_ok=True)
    return out


def attach(vehicle, args):
    """The vehicle process's hook: a started :class:`TeamBridge` on ``vehicle.mover``, or None
    without MAVLink options.  Raises ValueError / OSError (one line) if it cannot be set up."""
    if not (getattr(args, "mavlink", False) or getattr(args, "stream_url", None)):
        return None
    from refswarm.agents.mavlink_vehicle import TeamBridge
    from refswarm.comms.mavlink.endpoint import EndpointConfig, VehicleEndpoint
    from refswarm.comms.mavlink.protocol import signing_key
    from refswarm.comms.setpoint_streamer import SetpointLink, SetpointStreamer

    if not getattr(args, "realtime", False):
        # lockstep batches are checkpointed by deep copy (and run faster than the wall clock)
        raise ValueError("--mavlink and --stream-url need --realtime")
    key_hex = os.environ.get(MAVLINK_KEY_ENV)
    key = signing_key(key_hex) if key_hex else None
    endpoint = streamer = None
    i = vehicle.id
    if args.mavlink:
        from refswarm.comms.mavlink.parameters import load_params_file

        preset = load_params_file(args.mavlink_params) if args.mavlink_params else {}
        dests = []
        for d in args.mavlink_dest:
            host, _, port = d.rpartition(":")
            dests.append((host, int(port)))
        config = EndpointConfig(
            system_id=i,
            bind=("127.0.0.1", int(args.mavlink_bind)),
            destinations=tuple(dests),
            home=_floats(args.home, 3, "--home"),
            signing_key=key,
            tlog=Path(args.tlog) if args.tlog else None,
            params=preset,
            params_path=Path(args.mavlink_params_path) if args.mavlink_params_path else None,
            team_master=vehicle.decider.master == i,
        )
        endpoint = VehicleEndpoint(config)
    bridge = TeamBridge(vehicle.mover, endpoint, team=vehicle)
    if args.stream_url:
        try:
            link = SetpointLink(
                args.stream_url, i, bridge.reference, autopilot=args.stream_autopilot,
                takeoff_altitude=args.stream_takeoff_altitude, signing_key=key,
                tlog=Path(args.stream_tlog) if args.stream_tlog else None,
            )  # fmt: skip
            streamer = SetpointStreamer([link], rate_hz=args.stream_rate)
        except (ValueError, OSError):
            bridge.close()
            raise
        bridge.streamer = streamer
    bridge.start()
    return bridge


def sitl_options(args) -> tuple[dict, tuple[float, float, float] | None]:
    """EndpointConfig keywords of ``refswarm sitl --plan/--params/--run-dir/--circle`` and the
    plan's home (None without one).  Raises ValueError naming file, line and field."""
    from refswarm.comms.mavlink.missions import load_plan
    from refswarm.comms.mavlink.parameters import load_params_file

    flying_reference = bool(args.circle) and not args.on_ground
    out: dict = {"team_reference": bool(args.circle),
                 "mode": "mission" if flying_reference else "hold"}  # fmt: skip
    home = None
    if args.plan:
        out["mission"], home = load_plan(args.plan)
    if args.params:
        out["params"] = load_params_file(args.params)
    if args.run_dir:
        out["params_path"] = Path(args.run_dir) / f"vehicle-{args.id}.params"
    return out, home


__all__ = ["MAVLINK_KEY_ENV", "add_run_arguments", "add_vehicle_arguments", "attach",
           "sitl_options", "vehicle_arguments"]  # fmt: skip
