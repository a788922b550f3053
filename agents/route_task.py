"""The waypoint-route task: a ground station's mission for the whole team (docs/mavlink.md).

A decision of task :data:`ROUTE_TASK` carries a :class:`refswarm.comms.messages.Route` (the
waypoints of a mission uploaded to the Master's MAVLink endpoint, in the team frame).  From its
stamp ``t`` every replica gives each selected vehicle (the decision's ids, or every active
vehicle) the desired trajectory

    ``eta_d,i(t') = R(t') + o_i``,  ``o_i = eta_d,i(t) - c``,  ``c = mean over selected j of eta_d,j(t)``

where ``R`` is the stop-and-go route from ``c`` through the waypoints
(:class:`refswarm.dynamics.trajectories.WaypointRoute`): the formation of the desired
trajectories (its offsets ``o_i``, docs/ch10-cooperative.md §1.2) is carried along the route,
and the collision forces (10.7) still act between the references.  The switch is a C^2 blend of
:data:`ROUTE_BLEND_S` (docs/ch10-cooperative.md §3).  Leg speeds are capped by the team
reference's ``speed_max`` and the legs' peak acceleration by its ``accel_max``, so the
reference systems (10.1) can follow.  Everything is a pure function of the mission state at
the stamp and of the decision, so every replica computes the same bits (docs/ch10-cooperative.md §4.5).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from refswarm.comms.messages import Decision
from refswarm.dynamics.trajectories import Blend, Offset, WaypointRoute

if TYPE_CHECKING:  # plan.py imports this module
    from refswarm.agents.plan import MissionState, TeamPlan

#: Task number of a route decision (mission files number their tasks from 1).
ROUTE_TASK = 0
#: Blend from the old desired trajectories onto the route, s.
ROUTE_BLEND_S = 2.0


def formation(
    state: MissionState, t: float, sel: Sequence[int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The centre ``c`` of the desired positions at ``t`` of the active vehicles (of those in
    ``sel``, indices, if given) and every vehicle's offset ``o_i`` from it, (n, dim)."""
    P, _, _ = state.desired(t)
    mask = state.active.copy()
    if sel is not None:
        chosen = np.zeros_like(mask)
        chosen[list(sel)] = True
        mask &= chosen
    centre = P[mask].mean(axis=0)
    return centre, P - centre


def route_path(dec: Decision, plan: TeamPlan, centre: np.ndarray) -> WaypointRoute:
    """The team's route of decision ``dec`` starting from ``centre`` at its stamp."""
    r = dec.route
    cap = plan.params.speed_max
    speeds = [0.0] + [float(v) if cap is None else min(float(v), float(cap)) for v in r.speeds]
    pts = np.vstack([centre[None, :], np.array(r.points, dtype=float)])
    return WaypointRoute(
        pts, (0.0, *r.holds), tuple(speeds), plan.params.accel_max, dec.tick * plan.dt
    )


def apply_route(state: MissionState, dec: Decision, plan: TeamPlan) -> MissionState:
    """The mission state after route decision ``dec``; ``state`` is not modified.  A route of
    the wrong dimension leaves the state unchanged (every replica ignores it alike)."""
    if dec.route is None or dec.route.dim != plan.dim:
        return state
    t = dec.tick * plan.dt
    if dec.vehicles:
        sel = [plan.index[v] for v in dec.vehicles if v in plan.index]
    else:
        sel = list(range(plan.n))
    sel = [i for i in sel if state.active[i]]
    if not sel:
        return state
    centre, offsets = formation(state, t, sel)
    path = route_path(dec, plan, centre)
    new = state.copy()
    for i in sel:
        old = new.traj[i]
        if isinstance(old, Blend) and old.settled(t):
            old = old.new
        target = Offset(path, offsets[i]) if np.any(offsets[i]) else path
        new.traj[i] = Blend(old, target, t, ROUTE_BLEND_S)
    new._refresh()
    return new


__all__ = ["ROUTE_BLEND_S", "ROUTE_TASK", "apply_route", "formation", "route_path"]
