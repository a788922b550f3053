"""Message encoding and authentication."""

import struct

import numpy as np
import pytest

from refswarm.comms import messages
from refswarm.comms.inproc import InProcTransport
from refswarm.comms.link import LinkModel, LinkParameters, LossModel
from refswarm.comms.messages import (
    TAG_BYTES,
    Ack,
    AuthenticationError,
    Checksum,
    Codec,
    Decision,
    MessageError,
    Report,
    Route,
    run_key,
    run_tag,
    state_message_size,
)
from refswarm.comms.reliable import ReliableChannel

CODEC = Codec(run_key("test-run", 1), run_tag("test-run"))


@pytest.mark.parametrize(
    "msg",
    [
        Decision(1, 7, 2, 1500),
        Decision(3, 65535, 2, 405, ref=4, point=(8.1, -27.3), vehicles=(3, 2)),
        Decision(3, 2, 9, 2**32 - 1, point=(1.0, 2.0, -3.0)),
        Report(2, 5, 1, 356, ref=0, point=(8.0, -27.0), vehicles=(1,)),
        Ack(2, 1, ord("D"), 7),
        Checksum(4, 1000, b"12345678"),
    ],
)
def test_roundtrip(msg):
    assert CODEC.decode(CODEC.encode(msg)) == msg


def test_sizes_and_tag_length():
    assert TAG_BYTES * 8 >= 64
    # the run id is authenticated, not sent (24 and 34 bytes when it was)
    assert len(CODEC.encode(Decision(1, 1, 2, 1500))) == 20
    assert len(CODEC.encode(Decision(1, 1, 2, 405, point=(8.0, -27.0), vehicles=(3, 2)))) == 30
    assert len(CODEC.encode(Ack(2, 1, ord("D"), 1))) == 18
    assert state_message_size(2) == 34


def test_point_is_float32_at_construction_so_issuer_and_receivers_agree():
    d = Decision(1, 1, 2, 10, point=(0.1, 1 / 3))
    assert CODEC.decode(CODEC.encode(d)).point == d.point


def test_forged_corrupted_and_foreign_messages_are_rejected():
    data = bytearray(CODEC.encode(Decision(1, 1, 2, 1500)))
    data[10] ^= 0x01
    with pytest.raises(AuthenticationError):
        CODEC.decode(bytes(data))
    outsider = Codec(b"k" * 32, run_tag("test-run"))
    with pytest.raises(AuthenticationError):
        CODEC.decode(outsider.encode(Decision(1, 2, 2, 1500)))
    other_run = Codec(run_key("test-run", 1), run_tag("other"))
    with pytest.raises(AuthenticationError):
        CODEC.decode(other_run.encode(Decision(1, 2, 2, 1500)))


MALFORMED = [b"", b"D", b"D" * 12, b"Z" + b"\0" * 30, b"A" + b"\0" * 12]


@pytest.mark.parametrize("data", MALFORMED)
def test_malformed_messages_raise_message_error_not_authentication_error(data):
    with pytest.raises(MessageError) as err:
        CODEC.decode(data)
    assert not isinstance(err.value, AuthenticationError)  # malformed, not forged


def test_forged_and_malformed_are_counted_apart_by_the_receiver():
    """Through a real in-process bus: 3 forged (bad tag, outsider key, other run) and the
    malformed messages above reach vehicle 2's channel; each lands in its own counter."""
    links = LinkModel(LinkParameters(0.0, 0.0, LossModel("bernoulli", p=0.0)), 1, 0.01)
    bus = InProcTransport(links)
    rx = ReliableChannel(bus.open_endpoint(2), CODEC, {1, 2}, 0.01)
    flipped = bytearray(CODEC.encode(Decision(1, 1, 2, 1500)))
    flipped[10] ^= 0x01
    forged = [
        bytes(flipped),
        Codec(b"k" * 32, run_tag("test-run")).encode(Decision(1, 2, 2, 1500)),
        Codec(run_key("test-run", 1), run_tag("other")).encode(Decision(1, 3, 2, 1500)),
    ]
    for data in forged + MALFORMED:
        bus.inject(data, 0, src=1)
    bus.inject(CODEC.encode(Decision(1, 4, 2, 1500)), 0, src=1)  # and one genuine message
    msgs = [m for k in range(3) for m in rx.poll(k)[0]]
    assert [m.seq for m in msgs if isinstance(m, Decision)] == [4]
    assert rx.counters.rejected_forged == len(forged)
    assert rx.counters.rejected_malformed == len(MALFORMED)


# --------------------------------------------------------------------------- route decisions
ROUTE = Route(((8.0, 8.0, 12.0), (20.1, 0.3, 12.0), (0.0, 0.0, 12.0)), (0.0, 2.5, 0.0),
              (1.5, 3.0, 3.0))  # fmt: skip


def test_route_decision_roundtrip_size_and_quantisation():
    dec = Decision(1, 9, 0, 123456, route=ROUTE)
    data = CODEC.encode(dec)
    assert CODEC.decode(data) == dec
    # header 14 + flags, count 2 + route head 2 + 16 per 3-D waypoint + tag 8
    assert len(data) == 10 + 2 + 2 + 3 * 16 + TAG_BYTES
    r2 = Route(((0.1, 1 / 3),), (1.04,), (1.234,))  # 2-D: 12 bytes a waypoint
    assert len(CODEC.encode(Decision(1, 1, 0, 5, route=r2))) == 10 + 2 + 2 + 12 + TAG_BYTES
    # what the issuer applies is what every receiver decodes: float32, 0.1 s, 1 cm/s
    assert r2.points == ((float(np.float32(0.1)), float(np.float32(1 / 3))),)
    assert r2.holds == (1.0,) and r2.speeds == (1.23,)
    assert CODEC.decode(CODEC.encode(Decision(1, 1, 0, 5, route=r2))).route == r2
    # a point and vehicle ids travel with a route too
    both = Decision(2, 3, 0, 7, point=(1.0, 2.0, 3.0), vehicles=(1, 4), route=ROUTE)
    assert CODEC.decode(CODEC.encode(both)) == both


@pytest.mark.parametrize(
    "points, holds, speeds",
    [
        ((), (), ()),
        (((1.0, 2.0, 3.0),), (0.0,), (0.0,)),  # speed 0
        (((1.0, float("nan"), 3.0),), (0.0,), (1.0,)),
        (((1.0,),), (0.0,), (1.0,)),
        (((1.0, 2.0),), (-1.0,), (1.0,)),
        (((1.0, 2.0),) * 101, (0.0,) * 101, (1.0,) * 101),  # over MAX_ROUTE
    ],
)
def test_routes_that_cannot_be_sent_are_refused(points, holds, speeds):
    with pytest.raises(MessageError):
        Route(points, holds, speeds)


def _signed(body: bytes) -> bytes:
    """An authentic decision (the run's key and id) with an arbitrary body."""
    return body + CODEC._tag(struct.pack("<I", CODEC.run) + body)


def _route_bodies() -> list[bytes]:
    """Authentic decisions whose route part is malformed, one way each."""
    good = CODEC.encode(Decision(1, 5, 0, 100, route=ROUTE))[:-TAG_BYTES]
    head = 10 + 2  # message header, flags, vehicle count
    route = good[head:]
    wp = 16
    nan = struct.pack("<3f", float("nan"), 0.0, 0.0) + route[2 + 12 : 2 + wp]
    return [
        good[:head] + route[:-1],  # truncated waypoint
        good[:head] + route + b"\0",  # trailing byte
        good[:head] + bytes([0, 3]),  # no waypoint
        good[:head] + bytes([3, 4]) + route[2:],  # dimension 4
        good[:head] + bytes([101, 3]) + route[2:] * 34,  # more than MAX_ROUTE
        good[:head] + bytes([1, 3]) + nan,  # a NaN coordinate
        good[:head] + bytes([1, 3]) + route[2 : 2 + 12] + struct.pack("<HH", 0, 0),  # speed 0
        good[:head],  # the flag says a route follows, none does
    ]


def test_malformed_route_decisions_are_dropped_and_counted():
    """Authentic (correct tag) decisions with a malformed route reach vehicle 2's channel
    through a real in-process bus: each is dropped, counted as malformed (not forged), and
    the genuine route decision sent after them is delivered intact."""
    bad = [_signed(b) for b in _route_bodies()]
    for data in bad:
        with pytest.raises(MessageError) as err:
            CODEC.decode(data)
        assert not isinstance(err.value, AuthenticationError)
    links = LinkModel(LinkParameters(0.0, 0.0, LossModel("bernoulli", p=0.0)), 1, 0.01)
    bus = InProcTransport(links)
    rx = ReliableChannel(bus.open_endpoint(2), CODEC, {1, 2}, 0.01)
    for data in bad:
        bus.inject(data, 0, src=1)
    genuine = Decision(1, 6, 0, 100, route=ROUTE)
    bus.inject(CODEC.encode(genuine), 0, src=1)
    msgs = [m for k in range(3) for m in rx.poll(k)[0]]
    assert [m for m in msgs if isinstance(m, Decision)] == [genuine]
    assert rx.counters.rejected_malformed == len(bad)
    assert rx.counters.rejected_forged == 0


def test_a_state_payload_position_and_velocity_round_trips_and_bad_ones_are_dropped():
    """A ``vehicle_back`` report and decision carry a state (position, velocity): flag bit 6,
    2 dim float32 (16 bytes in 2-D, 24 in 3-D); a state flag without a dimension, or a
    truncated state, is malformed (authentic, not forged)."""
    two = Decision(1, 4, 9, 3150, ref=3, point=(32.5, 0.95, 1.0, 0.0), vehicles=(3,))
    three = Report(3, 2, 5, 3000, ref=3, point=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3))
    for msg in (two, three):
        assert CODEC.decode(CODEC.encode(msg)) == msg
    assert len(CODEC.encode(two)) == len(CODEC.encode(Decision(1, 4, 9, 3150, 3, (1, 2), (3,)))) + 8
    with pytest.raises(MessageError):
        CODEC.encode(Decision(1, 1, 9, 1, point=(1.0, 2.0, 3.0, 4.0, 5.0)))
    body = CODEC.encode(two)[:-TAG_BYTES]
    head = messages._HEAD.size  # message header; then the flags byte
    for bad in (
        body[:head] + bytes([0x40]) + body[head + 1 :],  # a state of dimension 0
        body[:head] + body[head : head + 1 + 12] + body[head + 17 :],  # a truncated state
    ):
        with pytest.raises(MessageError) as err:
            CODEC.decode(_signed(bad))
        assert not isinstance(err.value, AuthenticationError)
