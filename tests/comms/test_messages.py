"""Message encoding and authentication."""

import pytest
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
    assert len(CODEC.encode(Decision(1, 1, 2, 1500))) == 24
    assert len(CODEC.encode(Decision(1, 1, 2, 405, point=(8.0, -27.0), vehicles=(3, 2)))) == 34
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
