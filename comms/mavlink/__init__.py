"""The MAVLink bridge: a PX4-SITL-style vehicle endpoint, its microservices and wire plumbing.

``endpoint`` wires the socket-free microservices ``parameters``, ``missions``, ``commands``,
``navigator`` (flight modes), ``offboard`` (setpoints) and ``telemetry`` (streams).
"""

from refswarm.comms.mavlink.endpoint import (
    MODES,
    WHITELIST,
    EndpointConfig,
    Envelope,
    Target,
    VehicleEndpoint,
    VehicleState,
)
from refswarm.comms.mavlink.protocol import expand_url, parse_udp_url, signing_key

__all__ = [
    "MODES",
    "WHITELIST",
    "EndpointConfig",
    "Envelope",
    "Target",
    "VehicleEndpoint",
    "VehicleState",
    "expand_url",
    "parse_udp_url",
    "signing_key",
]
