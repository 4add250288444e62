"""Zenoh session set-up: one router (in the world process) and clients with explicit endpoints.

Multicast scouting and gossip are off everywhere, so no process can discover another around the world's
radio medium (REFERENCE.md, "Discovery bypasses the simulator").
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from protocol.access import Credentials
from protocol.certificates import NodeTls

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
log = logging.getLogger("protocol.session")


def _base(mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


@dataclass(frozen=True)
class RouterSecurity:
    """What the world's router enforces: the users it admits (a ``user:password`` dictionary file),
    its own credentials, and the access-control section (protocol.access)."""

    dictionary_file: Path
    own: Credentials
    access_control: dict


def _tls(conf: zenoh.Config, tls: NodeTls | None, side: str) -> None:
    """Mutual TLS on ``tls/`` endpoints: the deployment's CA, this process's certificate and key."""
    if tls is None:
        return
    conf.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": str(tls.ca_certificate), f"{side}_certificate": str(tls.certificate),
        f"{side}_private_key": str(tls.private_key), "enable_mtls": True}))


def router_config(listen: str = DEFAULT_ENDPOINT, security: RouterSecurity | None = None,
                  tls: NodeTls | None = None) -> zenoh.Config:
    conf = _base("router")
    conf.insert_json5("listen/endpoints", json.dumps([listen]))
    _tls(conf, tls, "listen")
    if security is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({
            "user": security.own.user, "password": security.own.password,
            "dictionary_file": str(security.dictionary_file)}))
        conf.insert_json5("access_control", json.dumps(security.access_control))
    return conf


def client_config(connect: str = DEFAULT_ENDPOINT, lease_ms: int | None = None,
                  credentials: Credentials | None = None, tls: NodeTls | None = None) -> zenoh.Config:
    conf = _base("client")
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    _tls(conf, tls, "connect")
    if lease_ms:
        conf.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    if credentials is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": credentials.user,
                                                                "password": credentials.password}))
    return conf


def validate_endpoint(endpoint: str) -> str:
    """Raise ValueError naming the problem if ``endpoint`` is not ``tcp/HOST:PORT`` or ``udp/HOST:PORT``."""
    proto, sep, rest = endpoint.partition("/")
    host, colon, port = rest.rpartition(":")
    if not sep or proto not in ("tcp", "udp", "tls", "quic") or not colon or not host or not port.isdigit():
        raise ValueError(f"expected an endpoint like tcp/127.0.0.1:7447, got {endpoint!r}")
    if not 0 < int(port) < 65536:
        raise ValueError(f"port out of range in {endpoint!r}")
    return endpoint


def open_router(listen: str = DEFAULT_ENDPOINT, security: RouterSecurity | None = None,
                tls: NodeTls | None = None) -> zenoh.Session:
    return zenoh.open(router_config(listen, security, tls))


def open_client(connect: str = DEFAULT_ENDPOINT, timeout_s: float = 30.0,
                credentials: Credentials | None = None, tls: NodeTls | None = None) -> zenoh.Session:
    """Open a client session, retrying while the router is not up yet (a client fails at once otherwise).

    A router that refuses the credentials looks the same as one that is not up: both fail to connect."""
    deadline = time.monotonic() + timeout_s
    delay = 0.05
    while True:
        try:
            return zenoh.open(client_config(connect, credentials=credentials, tls=tls))
        except Exception as e:  # zenoh raises ZError when the router is not reachable
            if time.monotonic() > deadline:
                refused = f" that accepts user {credentials.user!r}" if credentials is not None else ""
                raise ConnectionError(f"no Zenoh router{refused} at {connect} after {timeout_s:.0f} s: {e}") from e
            time.sleep(delay)
            delay = min(delay * 2, 0.5)


def fetch(session: zenoh.Session, key: str, timeout_s: float = 60.0) -> bytes:
    """Query ``key`` until a reply arrives (the world may not be serving yet)."""
    deadline = time.monotonic() + timeout_s
    while True:
        for reply in session.get(key, timeout=2.0):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        if time.monotonic() > deadline:
            raise TimeoutError(f"no reply on {key} after {timeout_s:.0f} s")
        time.sleep(0.2)
