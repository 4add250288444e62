"""python -m protocol.router: a host's Zenoh router, linked to the world's, for the robots of that host.

Across hosts (docs/deployment.md, "Across hosts"), the world's host runs the world (which hosts the
first router) and each robot host runs one of these: it dials the world's router, authenticates to it as
``router-NAME`` and listens for the robots of its host, which connect to it as they would to the world's.
It carries their traffic, and only theirs, to the world's router; the world's radio medium still decides
every frame, since a robot may still put only on its own transmit key and hear only its own receive key:

- this router admits only its robots (``--users``, the dictionary ``relaymap credentials --router``
  writes for it) and enforces each one's rights exactly as the world's router does
  (protocol/access.py ``host_access_control``);
- the world's router allows ``router-NAME`` only what the robots it carries may do (``python -m world
  --router NAME=ROBOTS``), so even a subverted host router cannot act for another host's robots.

Discovery stays off: the two routers know each other only through the explicit endpoint. The config
building is pure (``settings``); this module only parses, checks and waits.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from protocol import access, zenoh_config
from protocol.certificates import NodeTls
from protocol.cli import (add_common, endpoint, endpoints_in_use, own_credentials, own_tls, own_zenoh_config,
                          positive_float, robot_list, router_name, setup_logging)
from protocol.session import DEFAULT_ENDPOINT, WORLD_ZID, RouterSecurity, router_settings, upstream

DEFAULT_LISTEN = "tcp/127.0.0.1:7448"


def settings(name: str, robots, connect: str, listen: str | None, users: Path | None,
             own: access.Credentials | None, tls: NodeTls | None = None, zenoh_file: dict | None = None,
             timeout_s: float = 60.0, world_zid: str = WORLD_ZID) -> dict:
    """The configuration of host router ``name`` carrying ``robots``: a router that listens on ``listen``
    (None: the --zenoh-config file's listen endpoints, else DEFAULT_ENDPOINT), dials the world's router
    at ``connect`` (giving up after ``timeout_s``), authenticates to it with ``own`` and admits the users
    of the ``users`` dictionary with each robot's rights. ``users`` None is an open router (a world with
    --no-auth)."""
    security = None
    if users is not None:
        security = RouterSecurity(users, own, access.host_access_control(robots, world_zid, tls is not None))
    return router_settings(listen, security, tls, zenoh_file, extra=upstream(connect, timeout_s))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m protocol.router", description=__doc__.split("\n\n")[0])
    p.add_argument("--name", type=router_name, required=True,
                   help="this router's name, e.g. hostb: it authenticates to the world's router as router-NAME, "
                        "and the world must be started with --router NAME=ROBOTS")
    p.add_argument("--robots", type=robot_list, required=True, metavar="IDS",
                   help="the robots of this host, e.g. 2,3 or 2-4: the only users this router admits")
    p.add_argument("--connect", type=endpoint, default=DEFAULT_ENDPOINT, metavar="ENDPOINT",
                   help=f"the world's router (default {DEFAULT_ENDPOINT})")
    p.add_argument("--listen", type=endpoint, default=None, metavar="ENDPOINT",
                   help=f"where this host's robots connect (default: the --zenoh-config file's listen/endpoints, "
                        f"else {DEFAULT_LISTEN}); tcp/0.0.0.0:PORT would listen on every interface")
    p.add_argument("--users", type=Path, default=None, metavar="FILE",
                   help="the user:password dictionary of this host's robots (relaymap credentials --router "
                        "NAME=ROBOTS writes it as users-NAME.txt)")
    p.add_argument("--no-auth", action="store_true",
                   help="an open router, for a world started with --no-auth (protocol experiments only)")
    p.add_argument("--timeout", type=positive_float, default=60.0,
                   help="seconds to wait for the world's router before giving up (default 60)")
    add_common(p, connect=False)
    return p


def _checked(p: argparse.ArgumentParser, args) -> dict:
    """The router's settings from the command line; a bad or missing value stops with a message naming
    its flag (exit 2)."""
    user = access.router_user(args.name)
    zenoh_file = own_zenoh_config(p, args.zenoh_config, "router")
    listen = args.listen
    if listen is None and not zenoh_config.endpoints(zenoh_file, "listen", "router"):
        listen = DEFAULT_LISTEN
    tls = own_tls(p, args.tls, user, [*endpoints_in_use(listen, zenoh_file, "listen", "router"), args.connect])
    if args.no_auth:
        if args.users is not None or args.credentials is not None:
            p.error("argument --no-auth: not with --users or --credentials")
        return settings(args.name, args.robots, args.connect, listen, None, None, tls, zenoh_file, args.timeout)
    if args.users is None:
        p.error("the router requires authentication: give --users FILE (its robots' dictionary) and "
                "--credentials FILE (its own, router-NAME.cred; relaymap credentials --router makes both), "
                "or --no-auth for an open run")
    if not args.users.is_file():
        p.error(f"argument --users: no such file: {args.users}")
    own = own_credentials(p, args.credentials, user)
    if own is None:
        p.error(f"argument --credentials: the router needs its own credentials ({user}.cred) to join the "
                f"world's router")
    return settings(args.name, args.robots, args.connect, listen, args.users, own, tls, zenoh_file, args.timeout)


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    setup_logging(args.log_level, f"router-{args.name}")
    conf = _checked(p, args)
    import zenoh

    try:
        config = zenoh_config.build(conf)
    except zenoh_config.ZenohConfigError as e:
        p.error(f"the router's configuration: {e}")
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    try:
        session = zenoh.open(config)
    except Exception as e:  # zenoh raises ZError when the world's router is not reached in time
        print(f"router {args.name}: no world router at {args.connect} after {args.timeout:.0f} s "
              f"(or it refused user {access.router_user(args.name)}): {e}", file=sys.stderr, flush=True)
        return 1
    try:
        listen = ", ".join(conf["listen"]["endpoints"])
        print(f"router {args.name}: robots {','.join(map(str, args.robots))} connect on {listen}; linked to the "
              f"world's router at {args.connect}", flush=True)
        while not stop.wait(0.5):
            pass
        print(f"router {args.name}: stopping", flush=True)
        return 0
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
