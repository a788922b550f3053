"""The MAVLink bridge: a PX4-SITL-style vehicle endpoint and its wire plumbing (issue 6)."""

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
