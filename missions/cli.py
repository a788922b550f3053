"""The ``refswarm`` command line.

Exit codes: 0 success (or mission passed), 1 ran but failed its criteria, 2 bad input,
3 internal failure.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
import warnings
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``refswarm run: WHAT; see `refswarm run --help```."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        print(f"{self.prog}: {message}; see `{self.prog} --help`", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _number(lo: float, hi: float, *, low_open: bool = False, unit: str = ""):
    """An argparse type: a finite float in [lo, hi] (or (lo, hi] with ``low_open``)."""

    def convert(text: str) -> float:
        try:
            val = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        bad = not math.isfinite(val) or val > hi or (val <= lo if low_open else val < lo)
        if bad:
            side = "(" if low_open else "["
            raise argparse.ArgumentTypeError(f"{text} is not in {side}{lo:g}, {hi:g}]{unit}")
        return val

    return convert


def _integer(lo: int, hi: int):
    """An argparse type: an integer in [lo, hi]."""

    def convert(text: str) -> int:
        try:
            val = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= val <= hi:
            raise argparse.ArgumentTypeError(f"{text} is not in [{lo}, {hi}]")
        return val

    return convert


SEED = _integer(0, 2**63 - 1)
VEHICLE_ID = _integer(1, 255)
DELAY = _number(0.0, 60.0, unit=" s")
DURATION = _number(0.0, 1e5, low_open=True, unit=" s")
_ZENOH_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")


def zenoh_endpoint(text: str) -> str:
    """An argparse type: a Zenoh endpoint ``PROTOCOL/HOST:PORT`` (e.g. ``tcp/10.0.0.2:7447``)."""
    import re

    m = re.fullmatch(r"([a-z]+)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})(#.*)?", text)
    hint = "a Zenoh endpoint PROTOCOL/HOST:PORT, e.g. tcp/192.168.1.10:7447"
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r} is not {hint}")
    if m.group(1) not in _ZENOH_PROTOCOLS:
        raise argparse.ArgumentTypeError(
            f"unknown protocol {m.group(1)!r} in {text!r} (use {', '.join(_ZENOH_PROTOCOLS)})"
        )
    if not 0 <= int(m.group(3)) <= 65535:
        raise argparse.ArgumentTypeError(f"port {m.group(3)} out of range in {text!r}")
    return text


LOSS_HELP = (
    "loss on every link: P (Bernoulli probability), ge:GOOD,BAD,BURST_S,GAP_S (Gilbert-Elliott "
    "in simulated time: drop probabilities in the Good and Bad states, mean burst and gap "
    "durations in s, e.g. ge:0.05,0.9,2s,10s) or gm:P_GB,P_BG,GOOD,BAD (per message)"
)


def loss_error(text: str) -> str | None:
    """Why a ``--loss`` value is invalid (None if it is valid)."""
    from refswarm.comms.link import parse_loss

    try:
        parse_loss(text)
    except ValueError as exc:
        return str(exc)
    return None


def loss_arg(text: str) -> str:
    """An argparse type: a ``--loss`` value (see ``LOSS_HELP``), kept as text."""
    err = loss_error(text)
    if err is not None:
        raise argparse.ArgumentTypeError(err)
    return text


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from refswarm.api import reproduce as api_reproduce
    from refswarm.missions.reproduce.registry import examples

    table = examples()
    if args.list or not args.name:
        for name, ex in table.items():
            print(f"{name:28s} {ex.title}")
        return EXIT_OK if args.list else EXIT_BAD_INPUT
    if args.name not in table:
        import difflib

        close = difflib.get_close_matches(args.name, list(table), n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(close)}?" if close else "no close match"
        print(
            f"refswarm reproduce: unknown name {args.name!r}; {hint} "
            "(`refswarm reproduce --list` lists them)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    out = Path(args.out) if args.out else Path("runs") / args.name
    metrics = api_reproduce(args.name, out)
    print(f"{args.name}: wrote {out}/ (figure.png, trajectory.csv, metrics.json)")
    for key in sorted(metrics):
        val = metrics[key]
        if isinstance(val, (int, float)):
            print(f"  {key} = {val:.6g}")
    return EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from refswarm.missions.build import OverrideError, Overrides
    from refswarm.missions.loader import MissionError
    from refswarm.missions.rundir import OutputError, resolve, run_dir

    mavlink = args.mavlink or args.stream_setpoints
    if args.transport == "inproc" and mavlink:
        print(
            "refswarm run: --mavlink and --stream-setpoints need --transport zenoh "
            "(one process per vehicle)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if mavlink:
        args.realtime = True  # MAVLink clients and autopilots follow the wall clock
    if args.transport == "inproc" and (
        args.realtime or args.zenoh_connect or args.external or args.zenoh_listen
    ):
        print(
            "refswarm run: --realtime, --zenoh-* and --external need --transport zenoh",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    external = ()
    if args.external:
        try:
            external = tuple(VEHICLE_ID(x) for x in args.external.split(","))
        except argparse.ArgumentTypeError:
            print("refswarm run: --external takes vehicle ids 1..255, e.g. 3,4", file=sys.stderr)
            return EXIT_BAD_INPUT
    for name in ("delay", "jitter", "duration"):
        val = getattr(args, name)
        if val is not None and not val >= 0:
            print(f"refswarm run: --{name} must be non-negative", file=sys.stderr)
            return EXIT_BAD_INPUT
    if args.loss is not None and (err := loss_error(args.loss)):
        print(f"refswarm run: --loss: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    ov = Overrides.from_args(args)
    path = resolve(args.mission)
    launch = None
    if args.transport == "zenoh":
        from refswarm.missions.launcher import LaunchOptions
        from refswarm.missions.vehicle_process import KEY_ENV

        if external and not os.environ.get(KEY_ENV):
            print(
                f"refswarm run: --external needs the team key in {KEY_ENV} (64 hex digits, "
                "the same on every machine)",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        launch = LaunchOptions(
            connect=args.zenoh_connect,
            listen=args.zenoh_listen,
            realtime=args.realtime,
            external=external,
            run_id=args.run_id,
        )
        if mavlink:
            from refswarm.missions.loader import load
            from refswarm.missions.mavlink_run import vehicle_arguments

            try:
                mission = load(path)[0]
                seed = mission.seed if ov.seed is None else ov.seed
                out_dir = run_dir(mission.name, seed, args.out)
                launch.extra_args = vehicle_arguments(args, mission, out_dir)
            except ValueError as exc:
                print(f"refswarm run: {exc}", file=sys.stderr)
                return EXIT_BAD_INPUT
    try:
        from refswarm.api import load_mission, run_mission

        mission = load_mission(path)
        seed = mission.seed if ov.seed is None else ov.seed
        out_dir = run_dir(mission.name, seed, args.out)
        res = run_mission(
            mission,
            seed=ov.seed,
            delay=ov.delay_s,
            jitter=ov.jitter_s,
            loss=ov.loss,
            duration=ov.duration_s,
            transport=args.transport,
            out=out_dir,
            progress=not args.quiet,
            launch=launch,
        )
        sc, out = res.score, res.out
    except OutputError as exc:
        print(f"refswarm run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OverrideError as exc:
        print(f"refswarm run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MissionError as exc:
        print(f"refswarm: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except _launch_error() as exc:
        print(f"refswarm run: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    if sc.get("interrupted"):
        print(f"refswarm: interrupted; wrote what was recorded to {out}/", file=sys.stderr)
        return 130
    if sc.get("failure"):
        f = sc["failure"]
        print(
            f"{sc['mission']} (seed {sc['seed']}): FAILED at t = {f['t_s']:g} s: vehicle "
            f"{f['vehicle']}: {f['reason']}; wrote {out}/score.json",
            file=sys.stderr,
        )
        return EXIT_FAILED
    print(summary_line(sc))
    for name, c in sc["criteria"].items():
        if not c["passed"]:
            print(f"  failed: {name} = {c['value']} (limit {c['limit']})")
    print(f"wrote {out}/ (score.json, telemetry.csv, decisions.json, figure.png, mission.yaml)")
    return EXIT_OK if sc["passed"] else EXIT_FAILED


def _fmt(value, spec: str, unit: str = "") -> str:
    return "n/a" if value is None else f"{value:{spec}}{unit}"


def summary_line(sc: dict) -> str:
    """The one-line result of a run (a metric that could not be computed reads n/a)."""
    m = sc["metrics"]
    status = "PASSED" if sc["passed"] else "FAILED"
    sent = f"{m['comm_bytes']} B sent"
    if m["comm_bytes"]:
        sent += (
            f" vs {m['baseline_broadcast_bytes']} B baseline "
            f"(x{_fmt(m.get('bandwidth_saving'), '.0f')})"
        )
    return (
        f"{sc['mission']} (seed {sc['seed']}): {status}, score {sc['score']:.0f}; "
        f"min separation {_fmt(m.get('min_separation_m'), '.3f', ' m')}, "
        f"decisions {m['decisions']}, {sent}, "
        f"real-time factor {_fmt(m.get('realtime_factor'), '.1f')}"
    )


def _launch_error():
    from refswarm.missions.launcher import LaunchError

    return LaunchError


def _cmd_vehicle(args: argparse.Namespace) -> int:
    from refswarm.missions.vehicle_process import run_vehicle

    return run_vehicle(args)


def _cmd_check(args: argparse.Namespace) -> int:
    from refswarm.missions.build import advice, build
    from refswarm.missions.loader import MissionError, load
    from refswarm.missions.rundir import resolve

    path = resolve(args.mission)
    try:
        mission, lines, _ = load(path)
        scn = build(mission, lines, str(path))
    except MissionError as exc:
        print(f"refswarm: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"{path}: ok ({mission.name}: {len(scn.vehicles)} vehicles, {len(mission.tasks)} tasks, "
        f"{len(mission.rules)} rules, {mission.duration_s:g} s)"
    )
    facts, warnings = advice(mission)
    for line in facts:
        print(f"  {line}")
    for line in warnings:
        print(f"  warning: {line}")
    return EXIT_OK


def _cmd_list(args: argparse.Namespace) -> int:
    from refswarm.missions.loader import MissionError, load
    from refswarm.missions.rundir import bundled

    for p in bundled():
        try:
            m, _, _ = load(p)
            print(f"{p.stem:30s} {m.description}")
        except MissionError as exc:
            print(f"{p.stem:30s} (invalid: {exc})")
    return EXIT_OK


def _cmd_schema(args: argparse.Namespace) -> int:
    import json

    from refswarm.missions.schema import json_schema

    print(json.dumps(json_schema(), indent=2))
    return EXIT_OK


class BadInput(ValueError):
    """A command-line value that cannot be used (reported in one line, exit code 2)."""


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise BadInput(f"{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise BadInput(f"{what}: expected {n} finite comma-separated numbers, got {text!r}")
    return vals


def _host_port(text: str, what: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        p = int(port)
    except ValueError:
        raise BadInput(f"{what}: expected HOST:PORT, got {text!r}") from None
    if not 0 <= p < 65536:
        raise BadInput(f"{what}: port out of range in {text!r}")
    return host or "127.0.0.1", p


def _key(args: argparse.Namespace) -> bytes | None:
    from refswarm.comms.mavlink.protocol import signing_key

    if not args.mavlink_key:
        return None
    try:
        return signing_key(args.mavlink_key)
    except ValueError as exc:
        raise BadInput(f"--mavlink-key: {exc}") from None


def _cmd_sitl(args: argparse.Namespace) -> int:
    import json

    from refswarm.agents.mavlink_vehicle import (
        StopFlag,
        build_sitl,
        circle_reference,
        constant_reference,
        run_realtime,
    )
    from refswarm.comms.mavlink.endpoint import EndpointConfig

    i = args.id
    if not 1 <= i <= 250:
        raise BadInput(f"--id: system id must be in 1..250, got {i}")
    from refswarm.missions.mavlink_run import sitl_options

    start = _floats(args.start, 3, "--start")
    if args.on_ground:
        start = (start[0], start[1], 0.0)
    try:
        options, plan_home = sitl_options(args)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    if args.home is None and plan_home is not None:
        home = plan_home
    else:
        home = _floats(args.home or "47.397742,8.545594,488.0", 3, "--home")
    bind = _host_port(args.bind, "--bind") if args.bind else ("127.0.0.1", 14580 + i - 1)
    api = args.api_port if args.api_port is not None else 14540 + i - 1
    dests = [("127.0.0.1", api)] if api > 0 else []
    if args.gcs_port > 0:
        dests.append(("127.0.0.1", args.gcs_port))
    for extra in args.send_to or []:
        dests.append(_host_port(extra, "--send-to"))
    if args.duration is not None and not args.duration > 0:
        raise BadInput("--duration must be positive")
    config = EndpointConfig(
        system_id=i,
        bind=bind,
        destinations=tuple(dests),
        home=home,
        signing_key=_key(args),
        tlog=Path(args.tlog) if args.tlog else None,
        armed=not args.on_ground,
        offboard_loss_timeout=args.offboard_loss_timeout,
        **options,
    )
    ref = circle_reference(start, args.circle) if args.circle else constant_reference(start, 0.0)
    stop = StopFlag()
    try:
        sitl = build_sitl(config, start=start, reference=ref, truth_model=args.truth_model)
    except OSError as exc:
        stop.restore()
        raise BadInput(str(exc)) from None
    ep = sitl.endpoint
    host, port = ep.address
    print(
        f"refswarm sitl: vehicle {i} (system id {i}) on udp {host}:{port}, sending to "
        + ", ".join(f"{h}:{p}" for h, p in ep.destinations)
        + (", signing on" if config.signing_key else ""),
        flush=True,
    )
    try:
        report = run_realtime(
            sitl, args.duration, stop, truth=Path(args.truth) if args.truth else None
        )
    finally:
        ep.close()
        stop.restore()
    summary = {
        "steps": report.steps,
        "sim_time_s": round(report.sim_time, 3),
        "wall_time_s": round(report.wall_time, 3),
        "late_steps": report.late_steps,
        "clock_resets": report.clock_resets,
        "stopped_by": report.stopped_by,
        "mode": ep.mode,
        "armed": ep.armed,
        **ep.stats,
    }
    print("refswarm sitl: " + json.dumps(summary), flush=True)
    return EXIT_OK


def _cmd_stream(args: argparse.Namespace) -> int:
    from refswarm.comms.mavlink.endpoint import Target
    from refswarm.comms.mavlink.protocol import expand_url
    from refswarm.comms.setpoint_streamer import SetpointLink, SetpointStreamer

    ids = list(range(1, args.vehicles + 1)) if args.ids is None else args.ids
    pos = _floats(args.setpoint, 4, "--setpoint")
    offsets = _floats(args.spacing, 3, "--spacing")
    links = []
    try:
        for n, i in enumerate(ids):
            p = tuple(pos[k] + n * offsets[k] for k in range(3))
            target = Target(p, yaw=pos[3], source="stream")
            links.append(
                SetpointLink(
                    expand_url(args.url, i, args.base_port), i, lambda t, tg=target: tg,
                    autopilot=args.autopilot, activate=not args.no_activate,
                    takeoff_altitude=args.takeoff_altitude, signing_key=_key(args),
                )
            )  # fmt: skip
        streamer = SetpointStreamer(links, rate_hz=args.rate)
    except (ValueError, OSError) as exc:
        for link in links:
            link.close()
        raise BadInput(str(exc)) from None
    from refswarm.agents.mavlink_vehicle import StopFlag

    stop = StopFlag()
    try:
        report = streamer.run(args.duration, stop)
    finally:
        streamer.close()
        stop.restore()
    failed = 0
    for i, st in zip(ids, report.links, strict=True):
        print(
            f"vehicle {i}: {st.phase}{' (' + st.failure + ')' if st.failure else ''}"
            f"{' (no vehicle heard)' if st.phase == 'waiting' else ''}, "
            f"{st.setpoints_sent} setpoints, offboard={st.vehicle_in_offboard}, "
            f"armed={st.vehicle_armed}"
        )
        failed += st.phase != "active" if not args.no_activate else st.phase == "waiting"
    print(f"refswarm stream: {report.ticks} ticks at {report.rate_hz:.2f} Hz", flush=True)
    return EXIT_FAILED if failed else EXIT_OK


def _cmd_sweep(args: argparse.Namespace) -> int:
    import shlex

    from refswarm.missions.sweep import (
        SweepError,
        make_plan,
        names,
        run_sweep,
        spec_from_args,
    )

    try:
        plan = make_plan(spec_from_args(args))
        if args.workers is not None and args.workers < 1:
            raise SweepError("--workers must be at least 1")
        out = Path(args.out) if args.out else Path("runs") / "sweep"
        where = args.scheduler or f"{args.workers or os.cpu_count()} local workers"
        print(f"refswarm sweep: {len(plan.runs)} runs on {where} -> {out}/", flush=True)
        with _sweep_progress(args.quiet, len(plan.runs)) as progress:
            res = run_sweep(
                plan,
                out,
                workers=args.workers,
                scheduler=args.scheduler,
                keep=args.keep,
                resume=args.resume,
                plots=args.plots,
                progress=progress,
                command="refswarm sweep " + shlex.join(sys.argv[2:] if _argv_is_sweep() else []),
                heatmap=names(args.heatmap or []),
                metrics=names(args.metrics or []),
            )
    except SweepError as exc:
        print(f"refswarm sweep: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    c = res.counts
    if res.skipped:
        print(f"resumed: {res.skipped} runs already finished, {res.executed} run now")
    files = [f for f in ("runs.csv", "summary.md", "junit.xml", "heatmap.png", "metrics.png")
             if (out / f).exists()]  # fmt: skip
    print(
        f"{sum(c.values())} of {res.total} runs: {c['passed']} passed, {c['failed']} failed, "
        f"{c['error']} crashed; wrote {out}/ ({', '.join(files)})"
    )
    if res.interrupted:
        print("refswarm sweep: interrupted; runs.csv holds the finished runs (--resume)",
              file=sys.stderr)  # fmt: skip
        return 130
    return EXIT_OK if c["failed"] == c["error"] == 0 else EXIT_FAILED


def _argv_is_sweep() -> bool:
    return len(sys.argv) > 1 and sys.argv[1] == "sweep"


class _sweep_progress:
    """A rich progress bar with ETA and pass/fail counts (nothing with ``--quiet``)."""

    def __init__(self, quiet: bool, total: int) -> None:
        self.quiet, self.total, self.bar = quiet, total, None

    def __enter__(self):
        if self.quiet:
            return None
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.bar = Progress(
            TextColumn("[bold]sweep"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
        )
        self.bar.__enter__()
        task = self.bar.add_task("sweep", total=self.total, info="")

        def progress(counts, done, total):
            self.bar.update(
                task,
                completed=done,
                info=f"[green]{counts['passed']} passed[/] [red]{counts['failed']} failed[/] "
                f"{counts['error']} crashed",
            )

        return progress

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False


def _cmd_animate(args: argparse.Namespace) -> int:
    from refswarm.missions.animate import animate

    run_dir = Path(args.run_dir)
    if not (run_dir / "telemetry.csv").exists():
        print(f"refswarm animate: {run_dir} is not a run directory (no telemetry.csv)",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT
    try:
        path, frames, took = animate(
            run_dir, args.out, fps=args.fps, speed=args.speed, fmt=args.format, dpi=args.dpi
        )
    except (ValueError, OSError) as exc:
        print(f"refswarm animate: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({frames} frames, {size:.1f} MB) in {took:.1f} s")
    return EXIT_OK


def _cmd_run_animate(args: argparse.Namespace) -> int:
    """``refswarm run`` and, with ``--animate``, the run's animation."""
    code = _cmd_run(args)
    if not args.animate or code not in (EXIT_OK, EXIT_FAILED):
        return code
    from refswarm.missions.loader import load
    from refswarm.missions.rundir import resolve

    mission = load(resolve(args.mission))[0]
    seed = mission.seed if args.seed is None else args.seed
    run_dir = Path(args.out) if args.out else Path("runs") / f"{mission.name}-s{seed}"
    anim = argparse.Namespace(run_dir=str(run_dir), out=None, fps=10.0, speed=None,
                              format="auto", dpi=72)  # fmt: skip
    return _cmd_animate(anim) or code


def _cmd_reproduce_all(args: argparse.Namespace) -> int:
    """``refswarm reproduce --all``, else the single-name command."""
    if not args.all:
        return _cmd_reproduce(args)
    from refswarm.missions.reproduce.gallery import run_all, write_index
    from refswarm.missions.reproduce.registry import examples

    if args.name:
        print("refswarm reproduce: give a name or --all, not both", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.jobs < 1:
        print("refswarm reproduce: --jobs must be at least 1", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = Path(args.out) if args.out else Path("runs") / "reproductions"
    names = list(examples())
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn("[bold]reproduce"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[info]}"), TimeElapsedColumn(), disable=args.quiet,
    ) as bar:  # fmt: skip
        task = bar.add_task("all", total=len(names), info="")

        def progress(name, info, done, total):
            bar.update(task, completed=done, info=f"{name}: {info['status']}")

        results = run_all(out, names, jobs=args.jobs, resume=args.resume, progress=progress)
    entries = write_index(out, results)
    for e in entries:
        print(f"{e.name:28s} {e.verdict}")
    print(f"wrote {out}/index.md, index.html and verdicts.md (the table of docs/reproductions.md)")
    failed = [e for e in entries if e.verdict.startswith("NOT reproduced")]
    return EXIT_FAILED if failed else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from refswarm import __version__
    from refswarm.missions.mavlink_run import add_run_arguments, add_vehicle_arguments

    parser = Parser(
        prog="refswarm",
        description="Cooperative adaptive control of unmanned-vehicle teams (after Morel, 2009).",
    )
    parser.add_argument("--version", action="version", version=f"refswarm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="reproduce a dissertation example (figure + metrics)")
    rep.add_argument("name", nargs="?", help="example name (see --list)")
    rep.add_argument("--out", help="output directory (default runs/NAME/)")
    rep.add_argument("--list", action="store_true", help="list the example names")
    rep.add_argument(
        "--all", action="store_true", help="run every example and write index.md/index.html"
    )
    rep.add_argument("--jobs", type=int, default=2, help="with --all: examples at a time")
    rep.add_argument("--resume", action="store_true", help="with --all: reuse finished ones")
    rep.add_argument("--quiet", action="store_true", help="with --all: no progress bar")
    rep.set_defaults(func=_cmd_reproduce_all)
    run = sub.add_parser("run", help="run a mission (file or bundled name) and score it")
    run.add_argument("mission", help="mission file, or the name of a bundled mission")
    run.add_argument("--out", help="run directory (default runs/<mission>-s<seed>/)")
    run.add_argument("--seed", type=SEED, help="override the mission seed (0..2^63-1)")
    run.add_argument("--delay", type=DELAY, help="override the link delay (s, 0..60), every link")
    run.add_argument("--jitter", type=DELAY, help="override the link jitter (s, 0..60), every link")
    run.add_argument("--loss", type=loss_arg, help=LOSS_HELP)
    run.add_argument("--duration", type=DURATION, help="override the mission duration (s, > 0)")
    run.add_argument(
        "--transport",
        choices=["inproc", "zenoh"],
        default="zenoh",
        help="zenoh (default): one process per vehicle over Zenoh; inproc: all in this process",
    )
    run.add_argument(
        "--realtime", action="store_true", help="simulated time follows the wall clock"
    )
    run.add_argument(
        "--zenoh-connect",
        type=zenoh_endpoint,
        metavar="tcp/HOST:PORT",
        help="use this Zenoh router instead of an embedded one (teams across machines)",
    )
    run.add_argument(
        "--zenoh-listen",
        type=zenoh_endpoint,
        metavar="tcp/ADDR:PORT",
        help="where the embedded router listens (default: a free port on 127.0.0.1); "
        "e.g. tcp/0.0.0.0:7447 to let vehicles on other machines connect",
    )
    run.add_argument("--run-id", help="run id (default: mission-seed-random); for --external")
    run.add_argument(
        "--external",
        metavar="IDS",
        help="vehicles started by hand elsewhere (comma-separated ids; needs REFSWARM_KEY)",
    )
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    add_run_arguments(run)
    run.add_argument(
        "--animate", action="store_true", help="also write the run as animation.gif (or .mp4)"
    )
    run.set_defaults(func=_cmd_run_animate)
    veh = sub.add_parser(
        "vehicle",
        help="run one vehicle process (what `refswarm run` starts; startable by hand)",
        description="One vehicle of MISSION as its own process over Zenoh. The team key is "
        "read from the environment variable REFSWARM_KEY (64 hex digits).",
    )
    veh.add_argument("mission", help="mission file (the same file as the launcher's)")
    veh.add_argument(
        "--id", type=VEHICLE_ID, required=True, help="this vehicle's id in the mission (1..255)"
    )
    veh.add_argument(
        "--connect",
        type=zenoh_endpoint,
        required=True,
        metavar="tcp/HOST:PORT",
        help="the Zenoh router of the run (the launcher prints it)",
    )
    veh.add_argument("--run-id", required=True, help="the launcher's run id (names the Zenoh keys)")
    veh.add_argument("--seed", type=SEED, help="the run's seed (as given to `refswarm run`)")
    veh.add_argument("--delay", type=DELAY, help="link delay override, s (as for `run`)")
    veh.add_argument("--jitter", type=DELAY, help="link jitter override, s (as for `run`)")
    veh.add_argument("--loss", type=loss_arg, help="loss override (as for `run`)")
    veh.add_argument("--duration", type=DURATION, help="duration override, s (as for `run`)")
    veh.add_argument(
        "--realtime", action="store_true", help="follow the wall clock instead of the lockstep"
    )
    veh.add_argument(  # fault injection (tests): an answer lost in transit
        "--drop-truth-of-batch", type=int, default=None, help=argparse.SUPPRESS
    )
    veh.add_argument(  # fault injection (tests): the first history asked for lost in transit
        "--drop-history-once", action="store_true", help=argparse.SUPPRESS
    )
    add_vehicle_arguments(veh)
    veh.set_defaults(func=_cmd_vehicle)
    swp = sub.add_parser(
        "sweep",
        help="many scored runs: missions x seeds x impairments x --set overrides",
        description="Run every combination (or a random --sample) of the listed values and "
        "write runs.csv, summary.md (pass rates with 95%% Wilson intervals), junit.xml, "
        "heatmap.png and metrics.png.  A value list is 0,0.2,0.4 or START:STOP:STEP; seeds also "
        "take 1-40.",
    )
    swp.add_argument("missions", nargs="+", help="mission files or bundled names")
    swp.add_argument("--seeds", help="seeds, e.g. 1-40 or 1,2,7 (default: each file's seed)")
    swp.add_argument("--delay", help="link delay values (s), every link")
    swp.add_argument("--jitter", help="link jitter values (s), every link")
    swp.add_argument("--loss", help="Bernoulli loss probabilities, every link")
    swp.add_argument(
        "--burst-loss",
        help="bursty (Gilbert-Elliott) mean loss probabilities of the default link",
    )
    swp.add_argument(
        "--burst-length", type=float, default=4.0, help="mean burst length, packets (default 4)"
    )
    swp.add_argument("--duration", help="mission durations (s)")
    swp.add_argument(
        "--set",
        action="append",
        metavar="FIELD=V1,V2",
        help="a mission field and its values, e.g. reference.beta=0.3,0.5 (repeatable)",
    )
    swp.add_argument("--sample", type=int, help="run N points drawn at random from the grid")
    swp.add_argument("--sample-seed", type=int, default=0, help="seed of --sample")
    swp.add_argument("--out", help="sweep directory (default runs/sweep/)")
    swp.add_argument("--workers", type=int, help="local worker processes (default: cores)")
    swp.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        help="run on this Dask cluster instead of the local pool (pip install 'refswarm[cluster]')",
    )
    swp.add_argument("--transport", choices=["inproc", "zenoh"], default="inproc")
    swp.add_argument(
        "--keep", choices=["all", "failed", "none"], default="failed",
        help="which run directories to keep under runs/ (default: failed)",
    )  # fmt: skip
    swp.add_argument("--plots", action="store_true", help="write figure.png in each kept run")
    swp.add_argument("--resume", action="store_true", help="continue: skip finished runs")
    swp.add_argument(
        "--heatmap", action="append", metavar="X,Y", help="axes of the pass-rate heat map"
    )
    swp.add_argument(
        "--metrics", action="append", metavar="M1,M2",
        help="metrics of metrics.png (default min_separation_m,tracking_rms_m,comm_bytes)",
    )  # fmt: skip
    swp.add_argument("--quiet", action="store_true", help="no progress bar")
    swp.set_defaults(func=_cmd_sweep)
    ani = sub.add_parser(
        "animate",
        help="write a run directory as an animated GIF (MP4 when ffmpeg is present)",
        description="Vehicles, references, desired points, obstacles, targets with their radii, "
        "and each decision as a caption from the time it is applied.",
    )
    ani.add_argument("run_dir", help="a run directory (refswarm run / sweep --keep)")
    ani.add_argument("--out", help="output file (default RUN_DIR/animation.gif or .mp4)")
    ani.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    ani.add_argument(
        "--speed", type=float, help="simulated seconds per second (default: fits in 30 s)"
    )
    ani.add_argument("--format", choices=["auto", "gif", "mp4"], default="auto")
    ani.add_argument("--dpi", type=int, default=72, help="resolution (default 72: 432x460 px)")
    ani.set_defaults(func=_cmd_animate)
    chk = sub.add_parser(
        "check", help="validate a mission file (as `run` does), print its spacing and warnings"
    )
    chk.add_argument("mission", help="mission file, or the name of a bundled mission")
    chk.set_defaults(func=_cmd_check)
    lst = sub.add_parser("list", help="list the bundled missions")
    lst.set_defaults(func=_cmd_list)
    sch = sub.add_parser(
        "schema",
        help="print the mission files' JSON Schema (fields, units, ranges, metric names)",
    )
    sch.set_defaults(func=_cmd_schema)

    sitl = sub.add_parser(
        "sitl", help="run one flyable quadrotor as a real-time PX4-style MAVLink vehicle"
    )
    sitl.add_argument("--id", type=int, default=1, help="vehicle / system id (1..250)")
    sitl.add_argument(
        "--bind",
        help="local HOST:PORT of the vehicle's socket (default 127.0.0.1:14580+id-1; port 0 = any)",
    )
    sitl.add_argument(
        "--api-port", type=int, help="developer-API port on 127.0.0.1 (default 14540+id-1; 0: none)"
    )
    sitl.add_argument(
        "--gcs-port", type=int, default=14550, help="ground-station port on 127.0.0.1 (0: none)"
    )
    sitl.add_argument(
        "--send-to", action="append", metavar="HOST:PORT", help="another destination (repeatable)"
    )
    sitl.add_argument(
        "--home",
        help="LAT,LON,ALT of the local origin (default: the --plan's planned home, else PX4 "
        "SITL's 47.397742,8.545594,488.0)",
    )
    sitl.add_argument("--plan", help="QGroundControl .plan (or QGC WPL) mission to load")
    sitl.add_argument("--params", help="preset parameters from a QGroundControl .params file")
    sitl.add_argument("--run-dir", help="save parameter changes to RUN_DIR/vehicle-ID.params")
    sitl.add_argument("--start", default="0,0,-10", help="start position N,E,D [m] (hovering)")
    sitl.add_argument(
        "--on-ground", action="store_true", help="start disarmed on the ground below --start"
    )
    sitl.add_argument(
        "--circle",
        type=float,
        default=0.0,
        help="team reference: a circle of this radius [m], 60 s period, flown in MISSION mode "
        "(without it the vehicle starts in HOLD)",
    )
    sitl.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    sitl.add_argument("--mavlink-key", help="MAVLink 2 signing key: 64 hex digits or a passphrase")
    sitl.add_argument("--tlog", help="write the vehicle's MAVLink traffic to this .tlog")
    sitl.add_argument("--truth", help="write the simulated state at 10 Hz to this CSV")
    sitl.add_argument("--truth-model", default="perturbed", choices=("perturbed", "nominal"))
    sitl.add_argument(
        "--offboard-loss-timeout", type=float, default=1.0, help="seconds (PX4 COM_OF_LOSS_T)"
    )
    sitl.set_defaults(func=_cmd_sitl)

    stream = sub.add_parser(
        "stream", help="stream position setpoints to MAVLink autopilots (offboard/guided)"
    )
    stream.add_argument(
        "--url",
        default="udpin:127.0.0.1:{port}",
        help="URL template: {id} = system id, {port} = --base-port + id - 1",
    )
    stream.add_argument("--base-port", type=int, default=14540, help="{port} of vehicle 1 in --url")
    stream.add_argument("--vehicles", type=int, default=1, help="vehicles 1..N (unless --ids)")
    stream.add_argument("--ids", type=int, nargs="+", help="system ids to drive")
    stream.add_argument("--setpoint", default="0,0,-10,0", help="N,E,D,YAW of vehicle 1")
    stream.add_argument(
        "--spacing", default="0,2,0", help="N,E,D offset between successive vehicles"
    )
    stream.add_argument(
        "--rate", type=float, default=50.0, help="setpoints per second per vehicle (>= 20)"
    )
    stream.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    stream.add_argument(
        "--takeoff-altitude", type=float, help="ArduPilot: takeoff to this height after arming"
    )
    stream.add_argument(
        "--no-activate", action="store_true", help="only stream (no mode change, no arming)"
    )
    stream.add_argument("--duration", type=float, help="stop after this many seconds")
    stream.add_argument(
        "--mavlink-key", help="MAVLink 2 signing key: 64 hex digits or a passphrase"
    )
    stream.set_defaults(func=_cmd_stream)
    return parser


def _vehicle_failure():
    from refswarm.missions.build import VehicleFailure

    return VehicleFailure


def _debug() -> bool:
    return os.environ.get("REFSWARM_DEBUG", "") not in ("", "0")


def main(argv: list[str] | None = None) -> int:
    """The ``refswarm`` command line; its exit code."""
    rc = _main(argv)
    if rc == 130 and argv is None:
        # interrupted, about to exit: the interpreter's shutdown (about a second with Zenoh
        # loaded) resets Python-level handlers to the default action, so a further Ctrl-C
        # would kill the process (exit -2) instead of being ignored
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    return rc


def _main(argv: list[str] | None) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    command = (sys.argv[1:] if argv is None else argv)[:1]
    if command == ["vehicle"]:
        from refswarm.missions.lifetime import die_with_parent

        die_with_parent()  # before the heavy imports: a launcher's death ends it at once
    if command in (["run"], ["vehicle"], ["sweep"]):
        # the kernels' ahead-of-time build when there is one (no numba in this process; the
        # same bits as the JIT: docs/determinism.md); set before any kernel module loads
        os.environ.setdefault("REFSWARM_KERNELS", "auto")
    if not _debug():  # numerical warnings of a failing mission are reported as its failure
        warnings.filterwarnings("ignore", category=RuntimeWarning)
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:
            sub = f"refswarm {args.command}"
            print(
                f"{sub}: unrecognized arguments: {' '.join(extra)}; see `{sub} --help`",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
    except SystemExit as exc:  # argparse exits 2 on bad arguments, 0 on --help
        return int(exc.code or 0)
    try:
        return int(args.func(args))
    except BadInput as exc:
        print(f"refswarm {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("refswarm: interrupted", file=sys.stderr)
        return 130
    except _vehicle_failure() as exc:  # a vehicle process: the launcher reads this line
        if not exc.announced:
            exc.announce()
        if _debug():
            traceback.print_exc()
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - the command line must not show a traceback
        reason = str(exc).splitlines()[0][:300] if str(exc) else ""
        print(f"refswarm: internal error: {type(exc).__name__}: {reason}", file=sys.stderr)
        if _debug():
            traceback.print_exc()
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
