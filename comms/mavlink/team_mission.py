"""A mission uploaded to the Master's endpoint, flown by the whole team (docs/mavlink.md).

:func:`compile_route` turns the Master's uploaded mission (from item ``start`` on) into the
waypoint :class:`refswarm.comms.messages.Route` a route decision carries, in the team frame
(x North, y East and, in a 3-D team, z Up, about the MAVLink home; a 2-D team keeps its own
altitude).  What each item becomes:

- NAV_WAYPOINT, NAV_LOITER_TIME: a waypoint (hold ``param1`` s; acceptance radius ``param2``
  or ``NAV_ACC_RAD``), NAV_LOITER_UNLIM: the last waypoint (held for good);
- NAV_TAKEOFF: a climb to the item's altitude above the previous waypoint (the team's
  centre for a first item);
- DO_CHANGE_SPEED: the speed of the following legs (``-2``: back to ``MPC_XY_CRUISE``);
- NAV_LAND, NAV_RETURN_TO_LAUNCH: the last waypoint, over the landing point (home for a
  return) at the previous waypoint's altitude: a formation does not land as one, so the team
  holds there (each vehicle can then be landed with Land or Return).

Items without a position (latitude and longitude 0) are "here": the previous waypoint's
horizontal position.  :class:`TeamProgress` reports the team's progress on the Master's
endpoint as PX4 reports a mission's: an item is reached when the centre of the team's
references is within its acceptance radius (and ``NAV_MC_ALT_RAD`` vertically, in 3-D) and
its hold time is over; MISSION_ITEM_REACHED and MISSION_CURRENT follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from refswarm.comms.mavlink.geodesy import to_local
from refswarm.comms.mavlink.missions import DO_COMMANDS, MissionItem
from refswarm.comms.mavlink.protocol import mavlink
from refswarm.comms.messages import MAX_ROUTE, MessageError, Route

M = mavlink
_ENDS = (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_NAV_LOITER_UNLIM)


@dataclass(frozen=True)
class TeamRoute:
    """A compiled team mission: the route, and per waypoint its mission item and acceptance."""

    route: Route
    seqs: tuple[int, ...]
    radii: tuple[float, ...]
    forever: bool  # the last waypoint is a NAV_LOITER_UNLIM (never reached)
    route_end: bool = True  # the last waypoint is the mission's last positional item


def _team_frame(ned, dim: int) -> tuple[float, ...]:
    return (ned[0], ned[1]) if dim == 2 else (ned[0], ned[1], -ned[2])


def compile_route(
    items: list[MissionItem],
    start: int,
    home: tuple[float, float, float],
    dim: int,
    here: tuple[float, ...],
    cruise: float,
    acc_rad: float,
) -> TeamRoute | str:
    """The team route of ``items[start:]`` (module docstring), or why there is none.

    ``here`` is the team's centre now (team frame), ``cruise`` the speed of legs before any
    DO_CHANGE_SPEED, ``acc_rad`` the default acceptance radius (``NAV_ACC_RAD``).
    """
    prev = tuple(float(c) for c in here)
    speed = cruise
    points, holds, speeds, seqs, radii = [], [], [], [], []
    forever = False
    ended = False
    for seq in range(max(start, 0), len(items)):
        it = items[seq]
        c = it.command
        if c == M.MAV_CMD_DO_CHANGE_SPEED:
            if it.param2 > 0:
                speed = it.param2
            elif it.param2 == -2:
                speed = cruise
            continue
        if it.has_position() and c != M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ned = to_local(home, it.lat, it.lon, it.altitude_amsl(home[2]))
            p = _team_frame(ned, dim)
        elif c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            p = (0.0, 0.0) + prev[2:]
        else:
            p = prev[:2] + _team_frame((0.0, 0.0, home[2] - it.altitude_amsl(home[2])), dim)[2:]
        if c == M.MAV_CMD_NAV_TAKEOFF:
            p = prev[:2] + p[2:]
        elif c in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            p = p[:2] + prev[2:]
        hold = it.param1 if c in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME) else 0.0
        radius = it.param2 if c == M.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else acc_rad
        points.append(p)
        holds.append(hold)
        speeds.append(speed)
        seqs.append(seq)
        radii.append(radius)
        prev = p
        if c in _ENDS:
            forever = c == M.MAV_CMD_NAV_LOITER_UNLIM
            ended = any(i.command not in DO_COMMANDS for i in items[seq + 1 :])
            break
    if not points:
        return "Team mission rejected: no waypoint"
    if len(points) > MAX_ROUTE:
        return f"Team mission rejected: more than {MAX_ROUTE} waypoints"
    try:
        route = Route(tuple(points), tuple(holds), tuple(speeds))
    except MessageError as exc:
        return f"Team mission rejected: {exc}"
    return TeamRoute(route, tuple(seqs), tuple(radii), forever, not ended)


class TeamProgress:
    """The team's progress along a :class:`TeamRoute`, reported through the Master's navigator
    (``finish_item`` sends MISSION_ITEM_REACHED and moves MISSION_CURRENT on)."""

    def __init__(self, team: TeamRoute, nav) -> None:
        self.team = team
        self.nav = nav
        self.items = nav.mission  # a new upload or a clear ends this report
        self.j = 0  # the waypoint flown to
        self.since: float | None = None  # when the centre came within acceptance

    @property
    def done(self) -> bool:
        return self.j >= len(self.team.seqs)

    def _finish_to(self, seq: int) -> None:
        """Announce every item before ``seq`` as done (do-items complete at once, as in PX4)."""
        nav = self.nav
        while not nav.mission_done and nav.mission_current < seq:
            nav.finish_item()

    def update(self, centre: tuple[float, ...], now: float) -> None:
        """Check the current waypoint against the team's reference centre at time ``now``."""
        team, nav = self.team, self.nav
        if nav.mission is not self.items:
            self.j = len(team.seqs)
        if self.done:
            return
        self._finish_to(team.seqs[self.j])
        last = self.j == len(team.seqs) - 1
        if last and team.forever:
            return
        p = team.route.points[self.j]
        horiz = math.hypot(centre[0] - p[0], centre[1] - p[1])
        vert = abs(centre[2] - p[2]) if len(p) == 3 else 0.0
        if self.since is None:
            if horiz > team.radii[self.j] or vert > nav.p("NAV_MC_ALT_RAD"):
                return
            self.since = now
        if now - self.since < team.route.holds[self.j]:
            return
        self._finish_to(team.seqs[self.j] + 1)
        self.j += 1
        self.since = None
        if not self.done:
            self._finish_to(team.seqs[self.j])
        elif team.route_end:  # do-items after the last waypoint (MAVSDK's speed items)
            while not nav.mission_done and nav.mission[nav.mission_current].command in DO_COMMANDS:
                nav.finish_item()


__all__ = ["TeamProgress", "TeamRoute", "compile_route"]
