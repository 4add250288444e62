"""Who may connect and what each may do: per-run credentials and the router's access-control rules.

Every process authenticates to the world's router with Zenoh's user/password authentication
(``transport/auth/usrpwd``); the router holds a dictionary of every user, each process only its own
credentials. The router's ``access_control`` denies by default and allows each user exactly what its
role needs (docs/security.md):

- robot k puts its radio transmissions, motor commands, its liveliness token and its own evaluator
  outputs, and receives only the clock, its own sensors, its own radio deliveries, the shutdown and its
  own configuration;
- central (node 0) likewise for node 0, plus the end of the run and its evaluator outputs (merged maps,
  iterations, placements);
- the operator (``relaymap ctl``) may only ask the world's console (``control/operator``: status, pause,
  resume, home) and hear its answer; it reads no ``eval/**``, no radio and no sensor;
- the world is the router: its own session is local and needs no rule. Nobody else reads ``eval/**``.
"""
from __future__ import annotations

import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path

from protocol import keys

CENTRAL = 0
WORLD_USER = "world"
OPERATOR_USER = "operator"
# what a user name may look like: it is written into files and ACL rules
_USER_RE = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")
CREDENTIALS_ENV = "RELAYMAP_CREDENTIALS"
ROUTER_PREFIX = "router-"
_ROUTER_NAME_RE = re.compile(r"^[a-z][a-z0-9_-]{0,23}$")
MAX_CREDENTIALS_BYTES = 4096


class CredentialsError(ValueError):
    """A credentials file that cannot be used, with the reason."""


@dataclass(frozen=True)
class Credentials:
    user: str
    password: str


def user_for(node: int) -> str:
    """The user name of lockstep node ``node``: central for 0, robotK for robot K."""
    return "central" if node == CENTRAL else f"robot{int(node)}"


def router_user(name: str) -> str:
    """The user name a host's router (python -m protocol.router) authenticates to the world's as."""
    if not isinstance(name, str) or not _ROUTER_NAME_RE.match(name):
        raise ValueError(f"a router name is a lower-case letter, then up to 23 lower-case letters, digits, "
                         f"- or _, got {name!r}")
    return f"{ROUTER_PREFIX}{name}"


def new_credentials(robots, routers=()) -> dict[str, Credentials]:
    """Fresh random credentials for one run: the world, central, every robot in ``robots``, the
    operator, and the router of each host named in ``routers``."""
    users = [WORLD_USER, user_for(CENTRAL), *(user_for(r) for r in sorted(robots)), OPERATOR_USER,
             *(router_user(n) for n in routers)]
    return {u: Credentials(u, secrets.token_urlsafe(24)) for u in users}


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` readable by its owner only (0600), never briefly world-readable."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)  # an existing file keeps its old mode through O_CREAT


def write_run_credentials(folder: Path, creds: dict[str, Credentials], routers: dict | None = None) -> dict[str, Path]:
    """The router's dictionary (``users.txt``) and one file per user (``<user>.cred``), all 0600 in
    ``folder``; returns {user: path of its file}, and the dictionary under the key ``"dictionary"``.
    For each host's router of ``routers`` ({name: its robots}), also the dictionary of the robots it
    admits, ``users-NAME.txt``, under the key ``"dictionary-NAME"``: that host gets no other password."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    paths = {}
    for user, c in creds.items():
        paths[user] = folder / f"{user}.cred"
        _write_private(paths[user], f"{c.user}:{c.password}\n")
    paths["dictionary"] = folder / "users.txt"
    _write_private(paths["dictionary"], "".join(f"{c.user}:{c.password}\n" for c in creds.values()))
    for name, robots in (routers or {}).items():
        paths[f"dictionary-{name}"] = folder / f"users-{name}.txt"
        _write_private(paths[f"dictionary-{name}"],
                       "".join(f"{creds[user_for(r)].user}:{creds[user_for(r)].password}\n" for r in sorted(robots)))
    return paths


def read_credentials(path: Path) -> Credentials:
    """One ``user:password`` line from ``path``; CredentialsError names what is wrong."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_CREDENTIALS_BYTES:
            raise CredentialsError(f"{path}: larger than {MAX_CREDENTIALS_BYTES} bytes, not a credentials file")
        text = path.read_text()
    except OSError as e:
        raise CredentialsError(f"{path}: cannot read: {e.strerror or e}") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if len(lines) != 1:
        raise CredentialsError(f"{path}: expected one line user:password, found {len(lines)} lines")
    user, sep, password = lines[0].partition(":")
    if not sep or not _USER_RE.match(user) or not password:
        raise CredentialsError(f"{path}: expected user:password with a user like robot3, got {user!r}")
    return Credentials(user, password)


def credentials_from(path: Path | None) -> Credentials | None:
    """The credentials a process was given: ``path``, else the file named by $RELAYMAP_CREDENTIALS, else
    None (an unauthenticated session, which a router with authentication refuses)."""
    if path is None and os.environ.get(CREDENTIALS_ENV):
        path = Path(os.environ[CREDENTIALS_ENV])
    return None if path is None else read_credentials(path)


def _rule(rule_id: str, messages, key_exprs, flows=("ingress",)) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": list(flows), "messages": list(messages),
            "key_exprs": sorted(key_exprs)}


def _node_rules(node: int, prefix: str = "") -> list[dict]:
    """What lockstep node ``node`` may do, seen from the router: ingress is what it sends, egress what
    the router forwards to it. ``prefix`` goes before every rule id."""
    u = prefix + user_for(node)
    puts = {keys.radio_tx(node), keys.eval_stats(node), keys.eval_team(node), keys.working(node)}
    receives = {keys.CLOCK, keys.radio_rx(node), keys.CONTROL_SHUTDOWN, keys.CONTROL_PAUSED, keys.CONTROL_STARTING}
    if node == CENTRAL:
        puts |= {keys.CONTROL_END, keys.EVAL_MAP, keys.EVAL_ITERATION, keys.EVAL_PLACEMENT}
        receives |= {keys.CONTROL_HOME}
    else:
        puts |= {keys.cmd(node), keys.eval_estimate(node)}
        receives |= {keys.sensors(node)}
    return [
        _rule(f"{u}-put", ["put"], puts),
        # a client's declared publisher sends only where it knows of a subscriber: the router must be
        # allowed to tell it of the world's one subscriber, on relaymap/** (a declaration, not data)
        _rule(f"{u}-put-routes", ["declare_subscriber"], [keys.PREFIX + "/**"], flows=("egress",)),
        _rule(f"{u}-alive", ["liveliness_token"], [keys.alive(node)]),
        _rule(f"{u}-subscribe", ["declare_subscriber"], receives),
        _rule(f"{u}-receive", ["put"], receives, flows=("egress",)),
        _rule(f"{u}-config", ["query"], [keys.config(node)]),
        _rule(f"{u}-config-reply", ["reply"], [keys.config(node)], flows=("egress",)),
    ]


def _operator_rules() -> list[dict]:
    """The operator asks the world's console and hears its answer; nothing else."""
    u = OPERATOR_USER
    return [
        _rule(f"{u}-ask", ["query"], [keys.CONTROL_OPERATOR]),
        _rule(f"{u}-answer", ["reply"], [keys.CONTROL_OPERATOR], flows=("egress",)),
    ]


def _router_rules(name: str, robots) -> list[dict]:
    """What the router of host ``name`` may do at the world's router: exactly what the robots it carries
    may do (it forwards their traffic), and hear of the world's queryables (the configuration), which
    it must know of to route its robots' queries there (a declaration, not data)."""
    u = router_user(name)
    rules = [r for k in sorted(robots) for r in _node_rules(k, prefix=f"{u}-")]
    return [*rules, _rule(f"{u}-query-routes", ["declare_queryable"], [keys.PREFIX + "/**"], flows=("egress",))]


def _subject(user: str, certificates: bool) -> dict:
    return {"id": user, "usernames": [user], **({"cert_common_names": [user]} if certificates else {})}


def _acl(entries) -> dict:
    """Deny by default; each (subject, rules) pair allowed its rules only."""
    rules, subjects, policies = [], [], []
    for subject, subject_rules in entries:
        rules += subject_rules
        subjects.append(subject)
        policies.append({"id": f"{subject['id']}-policy", "rules": [r["id"] for r in subject_rules],
                         "subjects": [subject["id"]]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def access_control(robots, certificates: bool = False, routers: dict | None = None) -> dict:
    """The router's ``access_control`` section for a run of central and ``robots``: deny by default,
    each node's user allowed its own keys only. With ``certificates`` (mutual TLS), a user's rights hold
    only on a link whose certificate names the same node (protocol/certificates.py). ``routers``
    ({name: robots}) are the other hosts' routers that connect to this one (protocol/router.py), each
    allowed what its robots are."""
    entries = [(_subject(user_for(n), certificates), _node_rules(n)) for n in (CENTRAL, *sorted(robots))]
    entries.append((_subject(OPERATOR_USER, certificates), _operator_rules()))
    entries += [(_subject(router_user(name), certificates), _router_rules(name, served))
                for name, served in sorted((routers or {}).items())]
    return _acl(entries)


UPSTREAM_MESSAGES = ("put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                     "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")


def host_access_control(robots, world_zid: str, certificates: bool = False) -> dict:
    """The access control of a host's router (protocol/router.py) that carries ``robots`` to the
    world's router: each robot allowed exactly what it is at the world's router, nobody else admitted,
    and the link to the world's router (the session with the world's Zenoh id ``world_zid``, and with
    ``certificates`` the world's certificate too) allowed everything under relaymap/**: what flows
    there is what this router's own rules and the world's let through."""
    world = {"id": WORLD_USER, "zids": [world_zid], **({"cert_common_names": [WORLD_USER]} if certificates else {})}
    upstream = [_rule(f"{WORLD_USER}-upstream", UPSTREAM_MESSAGES, [keys.PREFIX + "/**"], flows=("ingress", "egress"))]
    return _acl([*((_subject(user_for(k), certificates), _node_rules(k)) for k in sorted(robots)),
                 (world, upstream)])
