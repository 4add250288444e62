"""Zenoh session set-up: one router (in the world process) and clients with explicit endpoints.

Multicast scouting and gossip are off everywhere, so no process can discover another around the world's
radio medium (REFERENCE.md, "Discovery bypasses the simulator"). A deployment's --zenoh-config file
merges over relaymap's defaults and under its explicit settings (protocol/zenoh_config.py).
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from protocol import zenoh_config
from protocol.access import Credentials
from protocol.certificates import NodeTls

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# the world's router's Zenoh id ("relaymap" in hex): a host's router (protocol/router.py) knows the link
# to the world's router by it, since that link carries no user name (the router dials, so it is the one
# that authenticates)
WORLD_ZID = "72656c61796d6170"
log = logging.getLogger("protocol.session")


def _defaults(mode: str) -> dict:
    """relaymap's own settings under a --zenoh-config file: its mode, no discovery, no shared memory.

    Zenoh's shared-memory transport (on by default) gives every process a 16 MiB pool and maps the pool
    of each peer it hears a message over 3 KiB from, all counted in its RSS: 32 MiB in a robot, up to
    30 times that in the world of a 30-robot run (experiments.md, "Scale"). Between hosts it does
    nothing; a deployment file may turn it back on."""
    return {"mode": mode, "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"shared_memory": {"enabled": False}}}


def _layered(mode: str, direction: str, endpoint: str | None, zenoh_file: dict | None,
             explicit: dict) -> zenoh.Config:
    return zenoh_config.build(_layered_settings(mode, direction, endpoint, zenoh_file, explicit))


def _layered_settings(mode: str, direction: str, endpoint: str | None, zenoh_file: dict | None,
                      explicit: dict) -> dict:
    """relaymap's defaults, then the file, then the explicit settings (protocol/zenoh_config.py). The
    process's own endpoints are always a plain list: ``endpoint`` if given, else the file's for this
    mode, else the default."""
    zenoh_file = zenoh_file or {}
    zenoh_config.refuse_owned(zenoh_file)
    chosen = [endpoint] if endpoint is not None else (zenoh_config.endpoints(zenoh_file, direction, mode)
                                                      or [DEFAULT_ENDPOINT])
    explicit = zenoh_config.merged(explicit, {direction: {"endpoints": chosen}})
    return zenoh_config.merged(zenoh_config.merged(_defaults(mode), zenoh_file), explicit)


@dataclass(frozen=True)
class RouterSecurity:
    """What the world's router enforces: the users it admits (a ``user:password`` dictionary file),
    its own credentials, and the access-control section (protocol.access)."""

    dictionary_file: Path
    own: Credentials
    access_control: dict


def _tls(tls: NodeTls | None, *sides: str) -> dict:
    """Mutual TLS on ``tls/`` endpoints: the deployment's CA, this process's certificate and key (for
    each of ``sides``, "listen" and "connect")."""
    if tls is None:
        return {}
    settings = {"root_ca_certificate": str(tls.ca_certificate), "enable_mtls": True}
    for side in sides:
        settings |= {f"{side}_certificate": str(tls.certificate), f"{side}_private_key": str(tls.private_key)}
    return {"transport": {"link": {"tls": settings}}}


def upstream(connect: str, timeout_s: float) -> dict:
    """A router's link to another router: dial ``connect``, and give up (zenoh.open fails) when it is not
    reached within ``timeout_s``; once up, zenoh redials it should it drop."""
    return {"connect": {"endpoints": [connect], "timeout_ms": int(timeout_s * 1000), "exit_on_failure": True}}


def router_config(listen: str | None = DEFAULT_ENDPOINT, security: RouterSecurity | None = None,
                  tls: NodeTls | None = None, zenoh_file: dict | None = None, zid: str | None = None,
                  extra: dict | None = None) -> zenoh.Config:
    """The router's configuration (router_settings), checked by zenoh."""
    return zenoh_config.build(router_settings(listen, security, tls, zenoh_file, zid, extra))


def router_settings(listen: str | None = DEFAULT_ENDPOINT, security: RouterSecurity | None = None,
                    tls: NodeTls | None = None, zenoh_file: dict | None = None, zid: str | None = None,
                    extra: dict | None = None) -> dict:
    """The router's configuration as a dict. ``listen`` None leaves the endpoints to ``zenoh_file`` (a
    --zenoh-config file's settings), else the default. ``zid`` fixes its Zenoh id; ``extra`` is merged
    over the rest (a host's router: its upstream link, protocol/router.py)."""
    explicit = _tls(tls, "listen", *(["connect"] if extra and "connect" in extra else []))
    if zid is not None:
        explicit = zenoh_config.merged(explicit, {"id": zid})
    if extra:
        explicit = zenoh_config.merged(explicit, extra)
    if security is not None:
        explicit = zenoh_config.merged(explicit, {
            "transport": {"auth": {"usrpwd": {"user": security.own.user, "password": security.own.password,
                                              "dictionary_file": str(security.dictionary_file)}}},
            "access_control": security.access_control})
    return _layered_settings("router", "listen", listen, zenoh_file, explicit)


def client_config(connect: str | None = DEFAULT_ENDPOINT, lease_ms: int | None = None,
                  credentials: Credentials | None = None, tls: NodeTls | None = None,
                  zenoh_file: dict | None = None) -> zenoh.Config:
    """A client's configuration. ``connect`` None leaves the endpoints to ``zenoh_file`` (a
    --zenoh-config file's settings), else the default."""
    explicit = _tls(tls, "connect")
    if lease_ms:
        explicit = zenoh_config.merged(explicit, {"transport": {"link": {"tx": {"lease": int(lease_ms)}}}})
    if credentials is not None:
        explicit = zenoh_config.merged(explicit, {"transport": {"auth": {"usrpwd": {
            "user": credentials.user, "password": credentials.password}}}})
    return _layered("client", "connect", connect, zenoh_file, explicit)


def validate_endpoint(endpoint: str) -> str:
    """Raise ValueError naming the problem if ``endpoint`` is not ``tcp/HOST:PORT`` or ``udp/HOST:PORT``."""
    proto, sep, rest = endpoint.partition("/")
    host, colon, port = rest.rpartition(":")
    if not sep or proto not in ("tcp", "udp", "tls", "quic") or not colon or not host or not port.isdigit():
        raise ValueError(f"expected an endpoint like tcp/127.0.0.1:7447, got {endpoint!r}")
    if not 0 < int(port) < 65536:
        raise ValueError(f"port out of range in {endpoint!r}")
    return endpoint


def open_router(listen: str | None = DEFAULT_ENDPOINT, security: RouterSecurity | None = None,
                tls: NodeTls | None = None, zenoh_file: dict | None = None, zid: str | None = None,
                extra: dict | None = None) -> zenoh.Session:
    return zenoh.open(router_config(listen, security, tls, zenoh_file, zid, extra))


def open_client(connect: str | None = DEFAULT_ENDPOINT, timeout_s: float = 30.0,
                credentials: Credentials | None = None, tls: NodeTls | None = None,
                zenoh_file: dict | None = None) -> zenoh.Session:
    """Open a client session, retrying while the router is not up yet (a client fails at once otherwise).

    A router that refuses the credentials looks the same as one that is not up: both fail to connect.
    A configuration zenoh rejects raises ZenohConfigError at once."""
    deadline = time.monotonic() + timeout_s
    delay = 0.05
    while True:
        conf = client_config(connect, credentials=credentials, tls=tls, zenoh_file=zenoh_file)
        try:
            return zenoh.open(conf)
        except Exception as e:  # zenoh raises ZError when the router is not reachable
            if time.monotonic() > deadline:
                refused = f" that accepts user {credentials.user!r}" if credentials is not None else ""
                where = connect or ", ".join(zenoh_config.endpoints(zenoh_file, "connect", "client")
                                             or [DEFAULT_ENDPOINT])
                raise ConnectionError(f"no Zenoh router{refused} at {where} after {timeout_s:.0f} s: {e}") from e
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
