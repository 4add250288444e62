"""Command-line value parsers shared by every process: a bad value stops with a message naming the flag."""
from __future__ import annotations

import argparse
import logging
import math

from pathlib import Path

from protocol.access import CREDENTIALS_ENV, Credentials, CredentialsError, credentials_from
from protocol.certificates import NodeTls
from protocol.session import DEFAULT_ENDPOINT, validate_endpoint
from protocol.zenoh_config import MAX_FILE_BYTES


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return v


def non_negative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def point(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be x,y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"must be finite x,y, got {text!r}")
    return (x, y)


def robot_list(text: str) -> tuple[int, ...]:
    """Robot ids as ``2,3`` or ``2-4`` (or both, ``1,3-5``): positive, each once, in order."""
    ids: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            span = range(int(lo), int(hi) + 1) if dash else [int(lo)]
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be robot ids like 2,3 or 2-4, got {text!r}") from None
        if not span or min(span) < 1:
            raise argparse.ArgumentTypeError(f"robot ids are positive and a range goes up, like 2-4, got {text!r}")
        ids.extend(span)
    if len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"names a robot twice: {text!r}")
    return tuple(sorted(ids))


def router_name(text: str) -> str:
    from protocol.access import router_user

    try:
        router_user(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def router_spec(text: str) -> tuple[str, tuple[int, ...]]:
    """A host's router and the robots it carries, ``NAME=ROBOTS`` (e.g. ``hostb=2,3``)."""
    name, sep, robots = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"must be NAME=ROBOTS, e.g. hostb=2,3, got {text!r}")
    return router_name(name), robot_list(robots)


def routers_of(parser: argparse.ArgumentParser, specs, robots: int, flag: str = "--router") -> dict:
    """{name: robots} of repeated ``flag`` values, checked against a team of ``robots``: each name and each
    robot once, every robot one of the team. Stops with a message naming the flag otherwise."""
    out: dict[str, tuple[int, ...]] = {}
    for name, ids in specs or ():
        if name in out:
            parser.error(f"argument {flag}: router {name} is given twice")
        for other, theirs in out.items():
            if set(ids) & set(theirs):
                parser.error(f"argument {flag}: robot {min(set(ids) & set(theirs))} is on both {other} and {name}")
        if max(ids) > robots:
            parser.error(f"argument {flag}: {name} carries robot {max(ids)}, but the team is {robots} robots")
        out[name] = ids
    return out


def endpoint(text: str) -> str:
    try:
        return validate_endpoint(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def add_common(parser: argparse.ArgumentParser, connect: bool = True) -> None:
    if connect:
        parser.add_argument("--connect", type=endpoint, default=None, metavar="ENDPOINT",
                            help=f"Zenoh router to connect to (default: the --zenoh-config file's "
                                 f"connect/endpoints, else {DEFAULT_ENDPOINT})")
    parser.add_argument("--credentials", type=Path, default=None, metavar="FILE",
                        help=f"this process's user:password file for the router (default: the file named by "
                             f"${CREDENTIALS_ENV}; relaymap run makes one per process, relaymap credentials "
                             f"makes a set)")
    parser.add_argument("--tls", type=Path, default=None, metavar="FOLDER",
                        help="mutual TLS with the deployment's certificates in FOLDER (relaymap certificates "
                             "makes them: ca.pem, and NAME.pem and NAME.key for this process); the endpoint "
                             "must then be tls/HOST:PORT")
    parser.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                        help="log verbosity (default INFO)")
    add_zenoh_config(parser)


def add_zenoh_config(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                        help=f"a Zenoh configuration (JSON5, at most {MAX_FILE_BYTES // 1024} KiB) merged over "
                             f"relaymap's defaults, e.g. timeouts, queue sizes, TLS options; the endpoint, "
                             f"TLS and credential flags override it, and it may not set mode, access_control, "
                             f"transport/auth, scouting/multicast, scouting/gossip, adminspace or plugins "
                             f"(docs/architecture.md, \"Zenoh configuration\")")


def own_zenoh_config(parser: argparse.ArgumentParser, path: Path | None, mode: str) -> dict | None:
    """The settings of --zenoh-config, checked on their own and over relaymap's defaults for ``mode``
    ("router" or "client"); a bad file stops the process with a message naming the flag (exit 2)."""
    if path is None:
        return None
    from protocol.session import client_config, router_config
    from protocol.zenoh_config import ZenohConfigError, load

    try:
        settings = load(path)
        (router_config if mode == "router" else client_config)(None, zenoh_file=settings)
    except ZenohConfigError as e:
        parser.error(f"argument --zenoh-config: {path}: {e}")
    return settings


def endpoints_in_use(flag: str | None, zenoh_file: dict | None, direction: str, mode: str) -> list[str]:
    """The endpoints a process uses: its flag's if given, else its --zenoh-config file's, else the default."""
    from protocol.zenoh_config import endpoints

    return [flag] if flag is not None else endpoints(zenoh_file, direction, mode) or [DEFAULT_ENDPOINT]


def add_state(parser: argparse.ArgumentParser) -> None:
    """--state and --resume, for the lockstep nodes (central and the robots)."""
    parser.add_argument("--state", type=Path, default=None, metavar="FILE",
                        help="save this node's state here as it changes, so that a restarted process can "
                             "resume (relaymap run gives OUT/state/NODE.pkl)")
    parser.add_argument("--resume", action="store_true",
                        help="start from the state saved in --state (a restart after a crash)")


def check_state(parser: argparse.ArgumentParser, args) -> None:
    """--resume needs --state, and the file must be there."""
    if args.resume and args.state is None:
        parser.error("argument --resume: needs --state FILE")
    if args.resume and not args.state.exists():
        parser.error(f"argument --resume: no saved state at {args.state}")


def own_credentials(parser: argparse.ArgumentParser, path: Path | None, user: str) -> Credentials | None:
    """The credentials given by --credentials or the environment, which must be ``user``'s; a bad file
    stops the process with a message naming the flag (exit 2). None when none are given."""
    try:
        creds = credentials_from(path)
    except CredentialsError as e:
        parser.error(f"argument --credentials: {e}")
    if creds is not None and creds.user != user:
        parser.error(f"argument --credentials: these are {creds.user}'s credentials, not {user}'s")
    return creds


def own_tls(parser: argparse.ArgumentParser, folder: Path | None, name: str,
            endpoint: str | list[str] | None) -> NodeTls | None:
    """This process's TLS files from --tls, checked: all there, and tls/ endpoints to use them on
    (``endpoint`` is the one endpoint or the list in use; None is the default endpoint)."""
    in_use = [endpoint or DEFAULT_ENDPOINT] if not isinstance(endpoint, list) else endpoint
    if folder is None:
        for e in in_use:
            if e.startswith("tls/"):
                parser.error(f"a tls/ endpoint ({e}) needs --tls FOLDER with the deployment's certificates")
        return None
    tls = NodeTls.in_folder(folder, name)
    missing = tls.missing()
    if missing:
        parser.error(f"argument --tls: missing {', '.join(str(p) for p in missing)}")
    for e in in_use:
        if not e.startswith("tls/"):
            parser.error(f"argument --tls: the endpoint must be tls/HOST:PORT, got {e}")
    return tls


def setup_logging(level: str, who: str) -> None:
    logging.basicConfig(level=getattr(logging, level), format=f"%(asctime)s {who} %(levelname)s %(message)s")
