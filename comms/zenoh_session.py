"""One process's Eclipse Zenoh session, owned in one place (zenoh-python 1.x).

refswarm's processes talk over key expressions under ``refswarm/<run-id>/`` (DESIGN.md):
``team/**`` (counted team traffic), ``clock`` and ``ack/<id>`` (lockstep), ``truth/<id>``
(recorder only) and liveliness tokens ``alive/<id>``.  :class:`ZenohBus` opens the session from
an explicit loopback configuration (no multicast scouting), hands out publishers, subscribers
that push into thread-safe :class:`Inbox` queues, and liveliness, and closes everything
explicitly: a Zenoh session with callback subscribers that is not closed hangs its process at
exit (seen with zenoh-python 1.x).  :class:`EmbeddedRouter` is the launcher's router-mode
session, so that a team needs nothing installed beyond the Python package.
"""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from refswarm.comms.thread_slice import short_slice, shorten_zenoh_threads

#: How samples reach Python: "channel" (default): Zenoh queues them in a FIFO channel without
#: the GIL and one pump thread per subscription hands them over; "callback": Zenoh's own
#: threads call Python, waiting for the GIL while this process computes (and, in the
#: launcher, holding up the embedded router's routing meanwhile: docs/performance.md).
DELIVERY_ENV = "REFSWARM_ZENOH_DELIVERY"
#: Capacity of a subscription's channel (samples); never reached while its pump runs.
CHANNEL_CAPACITY = 1 << 20

#: Link lease (ms): a peer silent this long has its link closed (a killed peer's closes at
#: once).  Zenoh's own default: a process starved or stopped for a second keeps its link
#: (with 1 s it lost it, and with it every clock message sent meanwhile).  Losses are found
#: by the launcher (process exit, deadline), not by liveliness.
DEFAULT_LEASE_MS = 10_000

#: Zenoh's own ``congestion_control.block.wait_before_close`` (5 s: a link whose queue stays
#: full that long is closed, and what it carried is lost) is kept.  120 s was tried: a reader
#: stopped for 6.5 s then lost nothing, but in the test suite the launcher's process (probably
#: because its router and its own session share one Zenoh runtime) stalled while 64 vehicles sent
#: their summaries: 63 of 64 did not arrive, and later runs in that process got no Zenoh
#: service at all (docs/performance.md).  A message lost with a closed link is asked for again
#: (the launcher's re-ask, the vehicles' re-sent summaries).

#: Messages above this size (bytes) travel through Zenoh's shared memory (its default: 3 kB).
#: A shared-memory chunk is invalidated by a watchdog if the receiving thread has not mapped
#: it within about 0.1-0.2 s, and the message is then dropped silently (no error, no counter:
#: zenoh issue 2628).  With the default, 6 of 51 64-vehicle runs beside a CPU hog lost a
#: vehicle's ground truth of a batch that way (a few kB; its small acknowledgement arrived):
#: the false losses of docs/performance.md.  A batch's truth stays below 64 kB; what is
#: larger (a replica history the launcher asks for at the end of a run, the summaries of an
#: interrupted run: 0.1-10 MB) keeps shared memory: when the summaries carried the histories,
#: 64 of them at once over TCP through the router did not arrive within 30 s.
SHARED_MEMORY_THRESHOLD = 64 * 1024

#: Set to a Zenoh log filter (for example ``warn`` or ``zenoh_transport=debug``) to have
#: every refswarm process print Zenoh's own log (transport closures, reconnections).
ZENOH_LOG_ENV = "REFSWARM_ZENOH_LOG"


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/HOST:PORT`` endpoint on a port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        port = sock.getsockname()[1]
    return f"tcp/{host}:{port}"


def session_config(
    mode: str,
    *,
    connect: list[str] | tuple[str, ...] = (),
    listen: list[str] | tuple[str, ...] = (),
    lease_ms: int = DEFAULT_LEASE_MS,
    auth: dict | None = None,
    tls: dict | None = None,
    extra: dict | None = None,
) -> dict:
    """A strict Zenoh JSON5 configuration: explicit endpoints, multicast scouting off.

    ``auth`` is the ``transport.auth`` block, ``tls`` the ``transport.link.tls`` block and
    ``extra`` further top-level blocks (``access_control``) from
    :mod:`refswarm.comms.zenoh_security`."""
    if mode not in ("router", "peer", "client"):
        raise ValueError(f"zenoh mode must be router, peer or client, got {mode!r}")
    cfg: dict = {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tx": {
                    "lease": int(lease_ms),
                }
            },
            "shared_memory": {
                "transport_optimization": {"message_size_threshold": SHARED_MEMORY_THRESHOLD}
            },
        },
    }
    if auth:
        cfg["transport"]["auth"] = auth
    if tls:
        cfg["transport"]["link"]["tls"] = tls
    for name, block in (extra or {}).items():
        if name == "transport":
            cfg["transport"].update(block)
        else:
            cfg[name] = block
    if mode != "client":
        cfg["scouting"]["gossip"] = {"enabled": True}
    if connect:
        cfg["connect"] = {"endpoints": list(connect)}
    if listen:
        cfg["listen"] = {"endpoints": list(listen)}
    return cfg


_log_started = False


def _start_zenoh_log(zenoh) -> None:
    """Zenoh's own log on stderr, once per process, if :data:`ZENOH_LOG_ENV` asks for it."""
    global _log_started
    level = os.environ.get(ZENOH_LOG_ENV)
    if level and not _log_started:
        _log_started = True
        zenoh.init_log_from_env_or(level)


class Inbox:
    """A bounded thread-safe queue that a Zenoh callback fills and the owner drains."""

    def __init__(self, maxlen: int = 100_000) -> None:
        self._items: deque = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._event = threading.Event()
        self.overflowed = 0

    def push(self, item) -> None:
        with self._lock:
            if len(self._items) == self._items.maxlen:
                self.overflowed += 1
            self._items.append(item)
        self._event.set()

    def drain(self) -> list:
        """Everything received so far, in arrival order, and empty the queue."""
        with self._lock:
            items = list(self._items)
            self._items.clear()
            self._event.clear()
        return items

    def newest(self):
        """The last item queued (not taken), or None."""
        with self._lock:
            return self._items[-1] if self._items else None

    def wait(self, timeout: float) -> bool:
        """Block until something arrives (True) or ``timeout`` seconds pass (False)."""
        return self._event.wait(timeout)


@dataclass(frozen=True)
class Received:
    """One sample: key expression, payload bytes, attachment bytes (or None), arrival time
    (``time.monotonic()`` in the Zenoh callback)."""

    key: str
    payload: bytes
    attachment: bytes | None
    t: float = 0.0


class ZenohBus:
    """A Zenoh session scoped to ``refswarm/<run_id>/``; close it (or use ``with``)."""

    def __init__(
        self,
        run_id: str,
        *,
        mode: str = "client",
        connect: list[str] | tuple[str, ...] = (),
        listen: list[str] | tuple[str, ...] = (),
        lease_ms: int = DEFAULT_LEASE_MS,
        credentials=None,
        tls: dict | None = None,
        short_slices: bool = False,
    ) -> None:
        """``credentials``: a :class:`refswarm.comms.zenoh_security.Credentials` to present
        to a router that requires one; ``tls``: a ``transport.link.tls`` block;
        ``short_slices``: Zenoh's threads and the pumps ask for a short scheduler slice
        (:mod:`refswarm.comms.thread_slice`; real-time runs)."""
        import zenoh  # imported here: the in-process transport never needs it

        from refswarm.comms.zenoh_security import client_auth

        self._zenoh = zenoh
        self.prefix = f"refswarm/{run_id}"
        cfg = session_config(
            mode,
            connect=connect,
            listen=listen,
            lease_ms=lease_ms,
            auth=client_auth(credentials),
            tls=tls,
        )
        _start_zenoh_log(zenoh)
        self._declared: list = []
        self._publishers: dict[str, object] = {}
        self._closed = False
        self._spawner: tuple | None = None
        self._short = short_slices
        with short_slice(short_slices):  # Zenoh's threads and the pumps' spawner inherit it
            self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
            if os.environ.get(DELIVERY_ENV, "channel") != "callback":
                self._spawn(lambda: None, "zenoh-pump-start")  # the spawner, at this priority
        self._shorten()

    def key(self, suffix: str) -> str:
        return f"{self.prefix}/{suffix}"

    def put(self, suffix: str, payload: bytes, attachment: bytes | None = None) -> None:
        """Publish on ``refswarm/<run>/<suffix>`` (express, reliable, blocking congestion)."""
        pub = self._publishers.get(suffix)
        if pub is None:
            z = self._zenoh
            pub = self.session.declare_publisher(
                self.key(suffix),
                express=True,
                reliability=z.Reliability.RELIABLE,
                congestion_control=z.CongestionControl.BLOCK,
            )
            self._publishers[suffix] = pub
            self._declared.append(pub)
            self._shorten()  # a runtime this declaration started
        if attachment is None:
            pub.put(payload)
        else:
            pub.put(payload, attachment=attachment)

    def listen(self, key_expr: str, on_sample: Callable) -> None:
        """Call ``on_sample(sample)`` for every sample on the full key expression ``key_expr``,
        on a pump thread of this process (``DELIVERY_ENV``): Zenoh's threads never wait for
        the GIL, so a busy Python thread delays only its own process's reading, never the
        routing of other processes' messages through this one.  Ends when the session closes."""
        if os.environ.get(DELIVERY_ENV, "channel") == "callback":
            self._declared.append(self.session.declare_subscriber(key_expr, on_sample))
            return
        sub = self.session.declare_subscriber(
            key_expr, self._zenoh.handlers.FifoChannel(CHANNEL_CAPACITY)
        )
        self._declared.append(sub)
        handler = sub.handler  # recv() on the handler, not the subscriber: undeclare may run

        def pump() -> None:
            while True:
                try:
                    sample = handler.recv()  # releases the GIL while it waits
                except Exception:  # noqa: BLE001 - ZError: channel closed (undeclared)
                    return
                on_sample(sample)

        self._spawn(pump, f"zenoh-pump {key_expr}")
        self._shorten()

    def _shorten(self) -> None:
        if self._short:
            shorten_zenoh_threads()

    def _spawn(self, target: Callable[[], None], name: str) -> None:
        """Start a daemon thread at the priority this session was opened with: a thread
        inherits its creator's, and a vehicle's computing thread lowers its own once the
        session is open (``compute_below_link``), so the pumps are started by a thread made
        here, before that."""
        if self._spawner is None:
            q: deque = deque()
            ev = threading.Event()

            def spawner() -> None:
                while True:
                    ev.wait()
                    ev.clear()
                    while q:
                        item = q.popleft()
                        if item is None:
                            return
                        threading.Thread(target=item[0], name=item[1], daemon=True).start()

            self._spawner = (q, ev)
            threading.Thread(target=spawner, name="zenoh-pump-spawner", daemon=True).start()
        q, ev = self._spawner
        q.append((target, name))
        ev.set()

    def subscribe(self, suffix: str, inbox: Inbox | None = None) -> Inbox:
        """Push every sample on ``refswarm/<run>/<suffix>`` into ``inbox`` (made if None)."""
        box = inbox if inbox is not None else Inbox()

        def on_sample(sample) -> None:
            att = sample.attachment
            box.push(
                Received(
                    str(sample.key_expr),
                    sample.payload.to_bytes(),
                    None if att is None else att.to_bytes(),
                    time.monotonic(),
                )
            )

        self.listen(self.key(suffix), on_sample)
        return box

    def declare_alive(self, name: str) -> None:
        """Hold the liveliness token ``refswarm/<run>/alive/<name>`` until close."""
        self._declared.append(self.session.liveliness().declare_token(self.key(f"alive/{name}")))

    def watch_alive(self, callback: Callable[[str, bool], None]) -> None:
        """Call ``callback(name, alive)`` for every token under ``alive/`` (history included)."""
        prefix = self.key("alive/")
        delete = self._zenoh.SampleKind.DELETE

        def on_change(sample) -> None:
            name = str(sample.key_expr)[len(prefix) :]
            callback(name, sample.kind != delete)

        self._declared.append(
            self.session.liveliness().declare_subscriber(
                self.key("alive/**"), on_change, history=True
            )
        )

    def close(self) -> None:
        """Undeclare everything and close the session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for item in reversed(self._declared):
            try:
                item.undeclare()
            except Exception:  # noqa: BLE001 - already gone with its session
                pass
        self._declared.clear()
        if self._spawner is not None:
            self._spawner[0].append(None)
            self._spawner[1].set()
        try:
            self.session.close()
        except Exception:  # noqa: BLE001 - ZError "close operation timed out" (a loaded
            pass  # machine): the process is ending; nothing it could still send matters

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class EmbeddedRouter:
    """A router-mode Zenoh session on loopback that the team's sessions connect to.

    ``endpoint`` is the ``tcp/127.0.0.1:PORT`` the vehicles are told to connect to.
    ``security`` (a :class:`refswarm.comms.zenoh_security.RouterSecurity`) turns on Zenoh's
    user/password authentication and access control; ``tls`` is a ``transport.link.tls``
    block for ``tls/`` endpoints; ``short_slices`` as for :class:`ZenohBus`.
    """

    def __init__(
        self,
        endpoint: str | None = None,
        attempts: int = 5,
        security=None,
        tls: dict | None = None,
        short_slices: bool = False,
    ) -> None:
        import zenoh

        last: Exception | None = None
        extra = security.config() if security is not None else None
        _start_zenoh_log(zenoh)
        for _ in range(attempts):
            ep = endpoint or free_tcp_endpoint()
            cfg = session_config("router", listen=[ep], tls=tls, extra=extra)
            try:
                with short_slice(short_slices):
                    self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))
            except Exception as exc:  # noqa: BLE001 - port taken between probe and bind
                last = exc
                if endpoint:
                    break
                continue
            self.endpoint = ep
            if short_slices:
                shorten_zenoh_threads()
            return
        raise RuntimeError(f"could not start the embedded Zenoh router: {last}")

    def close(self) -> None:
        try:
            self.session.close()
        except Exception:  # noqa: BLE001 - ZError "close operation timed out" (as ZenohBus)
            pass

    def __enter__(self) -> EmbeddedRouter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
