"""Zenoh's own security for a run: per-run user/password authentication and access control.

The embedded router (:class:`refswarm.comms.zenoh_session.EmbeddedRouter`) refuses every
session without one of the run's credentials (``transport.auth.usrpwd``: the router holds a
dictionary file ``user:password``), and its access control (``access_control``, default deny)
lets each authenticated user do only its own part under ``refswarm/<run-id>/``:

* ``launcher`` publishes ``clock`` and ``beat``, holds ``alive/launcher`` and is the only one
  that receives ``ack/*`` and ``truth/*``;
* ``v<id>`` publishes only ``ack/<id>``, ``truth/<id>``, ``team/<id>`` and holds only
  ``alive/<id>``; it receives ``clock``, ``beat``, ``team/**`` and liveliness.

Passwords are HMAC-SHA256 of the run's team key (so a vehicle started by hand on another
machine with ``REFSWARM_KEY`` derives its own), never written anywhere but the router's
dictionary file (mode 0600, removed with the router).  TLS for a team spanning machines is
configured from the environment (:func:`tls_from_env`, docs/multi-machine.md).

This is the mechanism rmw_zenoh uses to secure ROS 2 graphs; the rule layout (ingress for what
a session sends, egress for what the router forwards to it) is Zenoh's.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass

#: Environment: ``1`` makes a vehicle authenticate (the launcher sets it for its vehicles).
AUTH_ENV = "REFSWARM_ZENOH_AUTH"
#: Environment: paths of the TLS files (PEM) of a multi-machine team.
TLS_CA_ENV = "REFSWARM_ZENOH_TLS_CA"
TLS_CERT_ENV = "REFSWARM_ZENOH_TLS_CERT"
TLS_KEY_ENV = "REFSWARM_ZENOH_TLS_KEY"

LAUNCHER = "launcher"

#: Declarations a member may make anywhere under the run (subscribing, liveliness queries).
_DECLARE = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
#: What the router may forward to a member besides data (declarations, tokens, replies).
_FORWARD = [*_DECLARE, "liveliness_token", "reply"]


@dataclass(frozen=True)
class Credentials:
    """One Zenoh user of a run."""

    user: str
    password: str


def user_name(member: str | int) -> str:
    """Zenoh user name of ``launcher`` or of vehicle ``member``."""
    return LAUNCHER if member == LAUNCHER else f"v{int(member)}"


def credentials(key: bytes, run_id: str, member: str | int) -> Credentials:
    """The run's credential of ``launcher`` or vehicle ``member`` (derived from the team key)."""
    user = user_name(member)
    mac = hmac.new(key, f"refswarm-zenoh-usrpwd|{run_id}|{user}".encode(), hashlib.sha256)
    return Credentials(user, mac.hexdigest()[:40])


def client_auth(cred: Credentials | None) -> dict:
    """The ``transport.auth`` block of a session that presents ``cred`` (empty if None)."""
    if cred is None:
        return {}
    return {"usrpwd": {"user": cred.user, "password": cred.password}}


def _rule(rid: str, flow: str, messages: list[str], keys: list[str]) -> dict:
    return {
        "id": rid,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": keys,
    }


def access_control(run_id: str, ids: Iterable[int]) -> dict:
    """The router's ``access_control`` block: default deny, each member its own keys."""
    p = f"refswarm/{run_id}"
    rules = [
        _rule("declare", "ingress", _DECLARE, [f"{p}/**"]),
        _rule("forward", "egress", _FORWARD, [f"{p}/**"]),
        _rule("launcher-send", "ingress", ["put"], [f"{p}/clock", f"{p}/beat"]),
        _rule("launcher-token", "ingress", ["liveliness_token"], [f"{p}/alive/{LAUNCHER}"]),
        _rule("launcher-hear", "egress", ["put"], [f"{p}/ack/*", f"{p}/truth/*"]),
        _rule("vehicle-hear", "egress", ["put"], [f"{p}/clock", f"{p}/beat", f"{p}/team/**"]),
    ]
    subjects = [{"id": LAUNCHER, "usernames": [LAUNCHER]}]
    policies = [
        {
            "id": "p-launcher",
            "rules": ["declare", "forward", "launcher-send", "launcher-token", "launcher-hear"],
            "subjects": [LAUNCHER],
        },
    ]
    for vid in ids:
        u = user_name(vid)
        rules.append(
            _rule(
                f"{u}-send",
                "ingress",
                ["put"],
                [f"{p}/ack/{vid}", f"{p}/truth/{vid}", f"{p}/team/{vid}"],
            )
        )
        rules.append(_rule(f"{u}-token", "ingress", ["liveliness_token"], [f"{p}/alive/{vid}"]))
        subjects.append({"id": u, "usernames": [u]})
        policies.append(
            {
                "id": f"p-{u}",
                "rules": ["declare", "forward", "vehicle-hear", f"{u}-send", f"{u}-token"],
                "subjects": [u],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def tls_from_env(listening: bool) -> dict:
    """``transport.link.tls`` from :data:`TLS_CA_ENV` / :data:`TLS_CERT_ENV` /
    :data:`TLS_KEY_ENV` (empty if unset).  The listening side (router) presents its
    certificate and, with a CA, requires one from every client (mutual TLS); a connecting
    side verifies the router against the CA and presents its own certificate if given."""
    ca, cert, key = (os.environ.get(n) for n in (TLS_CA_ENV, TLS_CERT_ENV, TLS_KEY_ENV))
    tls: dict = {}
    if ca:
        tls["root_ca_certificate"] = ca
    if listening:
        if cert and key:
            tls["listen_certificate"] = cert
            tls["listen_private_key"] = key
            if ca:
                tls["enable_mtls"] = True
    elif cert and key:
        tls["connect_certificate"] = cert
        tls["connect_private_key"] = key
        tls["enable_mtls"] = True  # without it a client does not present its certificate
    return tls


class RouterSecurity:
    """The router side of a run's security: the dictionary file and the ACL block.

    ``config()`` is merged into the router's configuration; ``close()`` removes the file."""

    def __init__(self, key: bytes, run_id: str, ids: Iterable[int]) -> None:
        self.run_id = run_id
        self.ids = [int(v) for v in ids]
        self._dir = tempfile.mkdtemp(prefix="refswarm-zenoh-")
        self.dictionary = os.path.join(self._dir, "users.txt")
        members = [LAUNCHER, *self.ids]
        lines = []
        for m in members:
            c = credentials(key, run_id, m)
            lines.append(f"{c.user}:{c.password}\n")
        fd = os.open(self.dictionary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.writelines(lines)
        # The router's own credential (used only if it connects to another router).
        self.router = credentials(key, run_id, LAUNCHER)

    def config(self) -> dict:
        return {
            "transport": {
                "auth": {
                    "usrpwd": {
                        "user": "router",
                        "password": self.router.password,
                        "dictionary_file": self.dictionary,
                    }
                }
            },
            "access_control": access_control(self.run_id, self.ids),
        }

    def close(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)


__all__ = [
    "AUTH_ENV",
    "Credentials",
    "LAUNCHER",
    "RouterSecurity",
    "TLS_CA_ENV",
    "TLS_CERT_ENV",
    "TLS_KEY_ENV",
    "access_control",
    "client_auth",
    "credentials",
    "tls_from_env",
    "user_name",
]
