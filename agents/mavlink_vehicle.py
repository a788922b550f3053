"""A flyable quadrotor as a real-time MAVLink vehicle (PX4-SITL style; issue 6).

The composition, wired in one visible place (:class:`MavlinkQuadrotor`):

- the plant and its flyable controller (:class:`refswarm.agents.quadrotor_flight.FlyableQuadrotor`,
  Chapter 3: controller (3.42)-(3.44) with the position outer loop and PWM limits);
- the MAVLink endpoint (:class:`refswarm.comms.mavlink.VehicleEndpoint`), which at every control step
  receives the measured state and the team reference and returns the target to track;
- a reference ``reference(t) -> Target`` (the team reference; constant or a slow circle when
  the vehicle runs alone).

:func:`run_realtime` paces the steps on the wall clock (step ``k`` at ``t0 + k dt``) and waits
for datagrams in the idle time.  ``refswarm sitl`` runs one vehicle on its own.

Use from a vehicle process (issue 5)::

    config = EndpointConfig(system_id=i, home=(lat, lon, alt),
                            tlog=run_dir / f"vehicle-{i}.tlog", signing_key=key)
    sitl = MavlinkQuadrotor(flyable_vehicle, VehicleEndpoint(config), reference=replica_target)
    run_realtime(sitl, duration, should_stop)      # or call sitl.step(time.monotonic())
                                                   # from the process's own real-time loop
    sitl.endpoint.close()

``reference(t)`` returns the team reference of this vehicle at simulated time ``t`` as a
:class:`refswarm.comms.mavlink.Target`; ``sitl.last_target`` is what was actually tracked (the team
reference, or the OFFBOARD/HOLD/TAKEOFF/LAND target), for the recorder.

What belongs to the vehicle rather than to the MAVLink side lives here: the ground at
``z = 0`` (:func:`ground_contact`: a vehicle that touches down stops there, so landing
detection sees it resting), the restart of the controller when the vehicle is armed again, and
the binding of the ``RS_POS_*`` / ``MPC_TILTMAX_AIR`` parameters to the position loop
(:func:`apply_gains`).  The Chapter 3 controller's numerics are not touched.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from refswarm.agents.quadrotor_flight import FlyableQuadrotor, Setpoint, flyable_configuration
from refswarm.agents.route_task import ROUTE_TASK
from refswarm.comms.mavlink.endpoint import EndpointConfig, Target, VehicleEndpoint, VehicleState
from refswarm.comms.mavlink.team_mission import TeamProgress, compile_route
from refswarm.dynamics.quadrotor import Quadrotor, QuadrotorParams, hover_state, perturbed

#: parameters bound to the position loop's gains (refswarm.agents.control.position)
GAIN_PARAMETERS = {"RS_POS_KP": "kp", "RS_POS_KV": "kv", "RS_POS_KPZ": "kpz", "RS_POS_KVZ": "kvz"}

Reference = Callable[[float], Target]

#: Lead of a route decision (a mission started on the Master for the team), s: receivers get
#: it before it is due over the usual links, and the operator sees the team react at once.
ROUTE_LEAD_S = 0.5


def constant_reference(position, yaw: float = 0.0) -> Reference:
    """A team reference that holds ``position`` (NED) and ``yaw``."""
    p = tuple(float(c) for c in position)
    target = Target(p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), float(yaw), "team")
    return lambda t: target


def circle_reference(centre, radius: float, period: float = 60.0) -> Reference:
    """A slow horizontal circle about ``centre`` (NED) with its exact velocity and acceleration."""
    c = tuple(float(v) for v in centre)
    w = 2.0 * math.pi / period

    def ref(t: float) -> Target:
        s, co = math.sin(w * t), math.cos(w * t)
        return Target(
            (c[0] + radius * co - radius, c[1] + radius * s, c[2]),
            (-radius * w * s, radius * w * co, 0.0),
            (-radius * w * w * co, -radius * w * w * s, 0.0),
            0.0,
            "team",
        )

    return ref


def vehicle_state(veh: FlyableQuadrotor) -> VehicleState:
    """The endpoint's view of the vehicle: NED position/velocity (3.4), Euler angles, rates."""
    x = veh.x.tolist()
    v = veh.ned_velocity().tolist()
    return VehicleState(veh.t, (x[0], x[1], x[2]), (v[0], v[1], v[2]), (x[3], x[4], x[5]),
                        (x[9], x[10], x[11]))  # fmt: skip


def apply_gains(vehicle: FlyableQuadrotor, params) -> None:
    """Give the vehicle's position loop the gains and tilt limit of the parameter table
    (``RS_POS_*``, ``MPC_TILTMAX_AIR``); the inner Chapter 3 controller is untouched."""
    gains = vehicle.config.position
    new = dataclasses.replace(
        gains,
        tilt_max=math.radians(params["MPC_TILTMAX_AIR"]),
        **{field: params[name] for name, field in GAIN_PARAMETERS.items()},
    )
    if new != gains:
        vehicle.config = dataclasses.replace(vehicle.config, position=new)


def ground_contact(vehicle: FlyableQuadrotor) -> bool:
    """The ground at ``z = 0`` (NED, down positive): a vehicle that reaches it stops there.

    Returns True if the plant touched the ground (its height, velocity and rates are zeroed;
    the attitude is kept).  The controller's own state is not changed.
    """
    x = vehicle.state
    if x[2] <= 0.0:
        return False
    x[2] = 0.0
    x[6:12] = 0.0  # body velocities (u, v, w) and rates (p, q, r)
    return True


class MavlinkQuadrotor:
    """Plant + flyable controller + MAVLink endpoint + reference, advanced one step at a time.

    The ground is at ``z = 0`` (:func:`ground_contact`).  When the endpoint reports the vehicle
    disarmed (landed, motors off) the plant is not advanced: it rests where it is.  Arming
    again restarts the controller from the vehicle's state (motors spinning up at rest).
    Simulated time still runs (``time_boot_ms``).  Parameter changes reach the position loop
    (:func:`apply_gains`).
    """

    def __init__(
        self, vehicle: FlyableQuadrotor, endpoint: VehicleEndpoint, reference: Reference
    ) -> None:
        self.vehicle = vehicle
        self.endpoint = endpoint
        self.reference = reference
        self.t = vehicle.t
        self.last_target: Target | None = None
        self._was_armed = endpoint.armed
        apply_gains(vehicle, endpoint.params)
        endpoint.params.listeners.append(
            lambda _name, _value: apply_gains(self.vehicle, endpoint.params)
        )

    def _restart(self) -> None:
        """A fresh controller at the vehicle's position and yaw, level, at rest."""
        veh = self.vehicle
        x = veh.x
        x0 = hover_state(veh.plant.params, (float(x[0]), float(x[1]), float(x[2])), float(x[5]))
        self.vehicle = FlyableQuadrotor(veh.config, veh.plant, x0, t0=veh.t)

    def step(self, now: float) -> Target:
        """One control step at wall-clock ``now``: endpoint service, then ``dt`` of flight."""
        veh = self.vehicle
        state = vehicle_state(veh)
        state = VehicleState(self.t, state.position, state.velocity, state.attitude, state.rates)
        target = self.endpoint.service(now, state, self.reference(self.t))
        self.last_target = target
        armed = self.endpoint.armed
        if armed and not self._was_armed:
            self._restart()
            veh = self.vehicle
        self._was_armed = armed
        if armed:
            veh.step(Setpoint(np.array(target.position), np.array(target.velocity),
                              np.array(target.acceleration), target.yaw))  # fmt: skip
            ground_contact(veh)
        self.t += veh.dt
        return target


@dataclass
class RunReport:
    """What a real-time run did: steps, simulated and wall time, late steps, clock resets."""

    steps: int
    sim_time: float
    wall_time: float
    late_steps: int
    clock_resets: int
    stopped_by: str


def run_realtime(
    sitl: MavlinkQuadrotor,
    duration: float | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    truth: Path | None = None,
    max_lag: float = 0.25,
) -> RunReport:
    """Advance ``sitl`` at wall-clock pace until ``duration`` (simulated s) or ``should_stop()``.

    Step ``k`` is due at ``t0 + k dt``; a step later than ``max_lag`` resets the schedule
    (counted in ``clock_resets``) rather than racing to catch up.  Datagrams arriving between
    steps are handled at once (:meth:`VehicleEndpoint.poll`).  ``truth`` writes the simulated
    state at 10 Hz as CSV (``wall,t,x,y,z,vx,vy,vz,yaw,mode``) for comparisons.
    """
    dt = sitl.vehicle.dt
    ep = sitl.endpoint
    t0 = time.monotonic()
    k = 0
    late = resets = 0
    stopped_by = "duration"
    out = open(truth, "w") if truth is not None else None  # noqa: SIM115
    if out is not None:
        out.write("wall,t,x,y,z,vx,vy,vz,yaw,mode\n")
    every = max(1, round(0.1 / dt))
    try:
        while True:
            if should_stop():
                stopped_by = "signal"
                break
            if duration is not None and k * dt >= duration - 1e-9:
                break
            now = time.monotonic()
            if now - (t0 + k * dt) > max_lag:
                resets += 1
                t0 = now - k * dt
            elif now - (t0 + k * dt) > dt:
                late += 1
            sitl.step(now)
            if out is not None and k % every == 0:
                st = vehicle_state(sitl.vehicle)
                out.write(
                    f"{time.time():.4f},{sitl.t:.4f},"
                    + ",".join(f"{v:.5f}" for v in (*st.position, *st.velocity, st.attitude[2]))
                    + f",{ep.mode}\n"
                )
            k += 1
            deadline = t0 + k * dt
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0 or should_stop():
                    break
                if ep.wait(remaining):
                    ep.poll(time.monotonic())
    finally:
        if out is not None:
            out.close()
    return RunReport(k, sitl.t, time.monotonic() - t0, late, resets, stopped_by)


class StopFlag:
    """SIGINT/SIGTERM set a flag instead of raising, so the loop ends cleanly (no traceback)."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)

    def _handler(self, signum, _frame) -> None:
        self.signal = signum

    def __call__(self) -> bool:
        return self.signal is not None

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def build_sitl(
    config: EndpointConfig,
    start=(0.0, 0.0, -10.0),
    reference: Reference | None = None,
    truth_model: str = "perturbed",
    yaw: float = 0.0,
) -> MavlinkQuadrotor:
    """A flyable quadrotor at ``start`` (hovering; on the ground and disarmed if ``start``'s
    altitude is 0 and ``config.armed`` is False) wired to a new endpoint.

    ``truth_model`` is ``"perturbed"`` (the +30 % mass, -20 % inertia robustness case of
    issue 3; the controller knows only the nominal model) or ``"nominal"``.
    """
    nominal = QuadrotorParams(convention="P")
    if truth_model not in ("perturbed", "nominal"):
        raise ValueError("truth model must be 'perturbed' or 'nominal'")
    true = perturbed(nominal) if truth_model == "perturbed" else nominal
    cfg = flyable_configuration(nominal)
    x0 = hover_state(true, tuple(float(c) for c in start), yaw=yaw)
    vehicle = FlyableQuadrotor(cfg, Quadrotor(true), x0)
    endpoint = VehicleEndpoint(config, g=nominal.g)
    ref = reference if reference is not None else constant_reference(start, yaw)
    return MavlinkQuadrotor(vehicle, endpoint, ref)


# --------------------------------------------------------------------------- team vehicles
class TeamBridge:
    """The MAVLink side of one team vehicle of a mission (``refswarm run --mavlink`` and
    ``--stream-setpoints``), attached to its :class:`refswarm.agents.vehicle_kinds.QuadrotorMover`
    through the mover's ``retarget`` hook, so the vehicle's own tick (Figure 10.1) is unchanged.

    At every controller step (200 Hz) the hook receives the team setpoint (the vehicle's
    reference ``S_i`` in NED, with velocity, acceleration and yaw) and

    - with an ``endpoint``: calls ``endpoint.service(clock(), state, team)`` and returns the
      target the endpoint resolved (the team setpoint in MISSION mode, the streamed setpoint
      in OFFBOARD, the hold point in HOLD, ...), or None while disarmed (the plant rests);
    - with a ``streamer`` (:class:`refswarm.comms.setpoint_streamer.SetpointStreamer`, run on its own
      thread at its own rate): publishes the team setpoint as the streamer's reference.

    On the Master (``team``: its :class:`refswarm.agents.vehicle.Vehicle`, with an endpoint
    configured ``team_master``) a mission started there becomes a route decision for the whole
    team (:meth:`_team_step`, docs/mavlink.md); on any other vehicle an uploaded mission, like
    offboard setpoints, steers that vehicle alone.

    ``t`` is the vehicle's simulated time since start (``time_boot_ms`` of its telemetry);
    ``offboard_steps`` counts the controller steps flown on an external setpoint.
    """

    def __init__(
        self,
        mover,
        endpoint: VehicleEndpoint | None = None,
        streamer=None,
        clock: Callable[[], float] = time.monotonic,
        team=None,
    ) -> None:
        if not hasattr(mover, "retarget") or not hasattr(mover, "vehicle"):
            raise ValueError("the MAVLink bridge needs a quadrotor vehicle (kind: quadrotor)")
        self.mover = mover
        self.endpoint = endpoint
        self.clock = clock
        self.team = team if endpoint is not None and endpoint.config.team_master else None
        self.t = 0.0
        self.offboard_steps = 0
        self.latest: Target = self._team_target(None)
        self.streamer = streamer
        self.stream_status = None
        self.closed = False
        self._thread = None
        self._stop = False
        mover.retarget = self._retarget
        if endpoint is not None:
            apply_gains(mover.vehicle, endpoint.params)
            endpoint.params.listeners.append(
                lambda _name, _value: apply_gains(self.mover.vehicle, endpoint.params)
            )

    def _team_target(self, fsp) -> Target:
        if fsp is None:
            x = self.mover.vehicle.x
            return Target((float(x[0]), float(x[1]), float(x[2])), yaw=self.mover.yaw)
        p, v, a = fsp.position.tolist(), fsp.velocity.tolist(), fsp.acceleration.tolist()
        return Target(tuple(p), tuple(v), tuple(a), float(fsp.yaw), "team")

    def reference(self, t: float) -> Target:
        """The latest team setpoint (the streamer's ``reference(t)``; ``t`` unused)."""
        return self.latest

    def _retarget(self, fsp):
        team = self._team_target(fsp)
        self.latest = team
        veh = self.mover.vehicle
        t = self.t  # the state's time: the start of this controller step
        self.t += veh.dt
        if self.endpoint is None:
            return fsp
        ground_contact(veh)
        st = vehicle_state(veh)
        st = VehicleState(t, st.position, st.velocity, st.attitude, st.rates)
        if self.team is not None:
            self._team_step()
        target = self.endpoint.service(self.clock(), st, team)
        if not self.endpoint.armed:
            return None
        if target is team:
            return fsp
        self.offboard_steps += target.source == "offboard"
        return Setpoint(np.array(target.position), np.array(target.velocity),
                        np.array(target.acceleration), target.yaw)  # fmt: skip

    def _team_step(self) -> None:
        """The Master's side of a team mission: the team's reference centre for the progress
        report, and a started mission turned into a route decision (docs/mavlink.md)."""
        ep, v = self.endpoint, self.team
        if ep.team_progress is None and not ep.team_requests:
            return
        rep = v.replica
        plan = rep.plan
        centre = rep.X[rep.state.active, : plan.dim].mean(axis=0)
        ep.team_centre = tuple(centre.tolist())
        seq = ep.take_team_request()
        if seq is None:
            return
        got = compile_route(ep.missions.items, seq, ep.home, plan.dim, ep.team_centre,
                            ep.nav.cruise(), ep.params["NAV_ACC_RAD"])  # fmt: skip
        if isinstance(got, str):
            ep.team_refused(got)
            return
        v.decider.request(ROUTE_TASK, got.route, (), math.ceil(ROUTE_LEAD_S / plan.dt - 1e-9))
        ep.team_progress = TeamProgress(got, ep.nav)
        ep.stats["team_routes"] += 1

    def start(self) -> None:
        """Start the streamer's thread (if any)."""
        import threading

        if self.streamer is None:
            return
        self._thread = threading.Thread(
            target=self.streamer.run, kwargs={"should_stop": lambda: self._stop}, daemon=True
        )
        self._thread.start()

    def summary_json(self) -> str:
        """One JSON line: endpoint mode, armed state and counters; stream phase and counts."""
        import json

        out: dict = {"sim_time_s": round(self.t, 3), "offboard_steps": self.offboard_steps}
        if self.endpoint is not None:
            ep = self.endpoint
            out.update(mode=ep.mode, armed=ep.armed, **ep.stats)
        if self.stream_status is not None:
            st = self.stream_status
            out["stream"] = {"phase": st.phase, "failure": st.failure,
                             "setpoints_sent": st.setpoints_sent,
                             "vehicle_in_offboard": st.vehicle_in_offboard,
                             "vehicle_armed": st.vehicle_armed}  # fmt: skip
        return json.dumps(out)

    def close(self) -> None:
        """Stop the stream, close sockets and logs (idempotent)."""
        self._stop = True
        self.closed = True
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.streamer is not None:
            self.stream_status = self.streamer.links[0].status
            self.streamer.close()
            self.streamer = None
        if self.endpoint is not None:
            self.endpoint.close()
