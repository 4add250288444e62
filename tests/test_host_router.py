"""A host's router (protocol/router.py) linked to the world's: its configuration as pure functions, the
command line's checks, and the access control of both routers on real Zenoh routers in this process,
configured as a run configures them: a robot behind the host router may do exactly what it may at the
world's, and a subverted host router cannot act for another host's robots."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from protocol import access, keys
from protocol.certificates import NodeTls
from protocol.router import DEFAULT_LISTEN, settings
from protocol.session import WORLD_ZID, RouterSecurity, client_config, open_client, open_router, upstream
from protocol.zenoh_config import build
from relaymap.launcher import free_port, router_groups

ROOT = Path(__file__).resolve().parents[1]
WORLD = "tcp/127.0.0.1:7447"


def test_the_team_is_split_in_contiguous_groups_the_first_on_the_world_s_router():
    assert router_groups(2, 1) == [(1, 2)]
    assert router_groups(2, 2) == [(1,), (2,)]
    assert router_groups(3, 2) == [(1, 2), (3,)]
    assert router_groups(7, 3) == [(1, 2, 3), (4, 5), (6, 7)]
    with pytest.raises(ValueError, match="at least one robot"):
        router_groups(2, 3)


def test_a_host_router_dials_the_world_listens_for_its_robots_and_discovers_nothing(tmp_path):
    own = access.Credentials("router-hostb", "pw")
    conf = settings("hostb", (2, 3), WORLD, "tcp/127.0.0.1:7448", tmp_path / "users-hostb.txt", own,
                    timeout_s=30)
    assert conf["mode"] == "router"
    assert conf["listen"]["endpoints"] == ["tcp/127.0.0.1:7448"]
    assert conf["connect"] == {"endpoints": [WORLD], "timeout_ms": 30000, "exit_on_failure": True}
    assert conf["scouting"] == {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    assert conf["transport"]["auth"]["usrpwd"] == {"user": "router-hostb", "password": "pw",
                                                   "dictionary_file": str(tmp_path / "users-hostb.txt")}
    acl = conf["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert set(subjects) == {"robot2", "robot3", "world"}  # neither central, the operator nor robot 1
    assert subjects["world"] == {"id": "world", "zids": [WORLD_ZID]}
    rules = {r["id"]: r for r in acl["rules"]}
    # each robot's rights are the ones it has at the world's router
    world_rules = {r["id"]: r for r in access.access_control([1, 2, 3])["rules"]}
    for k in (2, 3):
        for rid in (f"robot{k}-put", f"robot{k}-subscribe", f"robot{k}-receive", f"robot{k}-alive"):
            assert rules[rid] == world_rules[rid]
    assert rules["world-upstream"]["key_exprs"] == [keys.PREFIX + "/**"]
    assert set(rules["world-upstream"]["flows"]) == {"ingress", "egress"}
    build(conf)  # zenoh accepts it


def test_over_tls_both_links_carry_the_router_s_certificate_and_the_world_is_known_by_its_own(tmp_path):
    tls = NodeTls.in_folder(tmp_path, "router-hostb")
    conf = settings("hostb", (2,), "tls/world.lab:7447", "tls/0.0.0.0:7448", tmp_path / "u.txt",
                    access.Credentials("router-hostb", "pw"), tls=tls)
    t = conf["transport"]["link"]["tls"]
    assert t["enable_mtls"] and t["root_ca_certificate"] == str(tls.ca_certificate)
    for side in ("listen", "connect"):
        assert t[f"{side}_certificate"] == str(tls.certificate) and t[f"{side}_private_key"] == str(tls.private_key)
    subjects = {s["id"]: s for s in conf["access_control"]["subjects"]}
    assert subjects["world"]["cert_common_names"] == ["world"] and subjects["world"]["zids"] == [WORLD_ZID]
    assert subjects["robot2"]["cert_common_names"] == ["robot2"]


def test_an_open_host_router_for_an_open_world_has_no_access_control():
    conf = settings("hostb", (2,), WORLD, None, None, None)
    assert "access_control" not in conf and "auth" not in conf.get("transport", {})
    assert conf["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"]  # the caller gives DEFAULT_LISTEN; None is the default
    assert DEFAULT_LISTEN == "tcp/127.0.0.1:7448"


def test_the_world_allows_a_host_router_what_its_robots_may_do_and_nothing_else():
    acl = access.access_control([1, 2, 3], routers={"hostb": (2, 3)})
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["router-hostb"] == {"id": "router-hostb", "usernames": ["router-hostb"]}
    policy = next(p for p in acl["policies"] if p["subjects"] == ["router-hostb"])
    rules = {r["id"]: r for r in acl["rules"] if r["id"] in policy["rules"]}
    puts = {k for r in rules.values() if r["messages"] == ["put"] and r["flows"] == ["ingress"] for k in r["key_exprs"]}
    assert puts == {keys.radio_tx(k) for k in (2, 3)} | {keys.cmd(k) for k in (2, 3)} | {
        f(k) for f in (keys.eval_stats, keys.eval_estimate, keys.eval_team, keys.working) for k in (2, 3)}
    receives = {k for r in rules.values() if r["messages"] == ["put"] and r["flows"] == ["egress"] for k in r["key_exprs"]}
    assert keys.radio_rx(1) not in receives and keys.sensors(1) not in receives and keys.EVAL_TRUTH not in receives
    assert {keys.radio_rx(2), keys.radio_rx(3), keys.sensors(3), keys.CLOCK} <= receives
    assert len({r["id"] for r in acl["rules"]}) == len(acl["rules"])  # rule ids stay unique
    with_tls = access.access_control([1, 2], certificates=True, routers={"hostb": (2,)})
    assert {s["id"]: s for s in with_tls["subjects"]}["router-hostb"]["cert_common_names"] == ["router-hostb"]


def test_a_host_router_s_dictionary_holds_only_its_robots(tmp_path):
    creds = access.new_credentials([1, 2, 3], routers=["hostb"])
    assert "router-hostb" in creds
    paths = access.write_run_credentials(tmp_path / "c", creds, {"hostb": (2, 3)})
    assert [ln.split(":")[0] for ln in paths["dictionary-hostb"].read_text().splitlines()] == ["robot2", "robot3"]
    assert "router-hostb:" in paths["dictionary"].read_text()
    assert access.read_credentials(paths["router-hostb"]) == creds["router-hostb"]


def _run(module_args, *extra):
    return subprocess.run([sys.executable, *module_args, *extra], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, flag, words", [
    (["--name", "HostB", "--robots", "2"], "--name", "lower-case"),
    (["--name", "hostb", "--robots", "0"], "--robots", "positive"),
    (["--name", "hostb", "--robots", "3-2"], "--robots", "range goes up"),
    (["--name", "hostb", "--robots", "2,2"], "--robots", "twice"),
    (["--name", "hostb", "--robots", "2", "--connect", "127.0.0.1:7447"], "--connect", "tcp/127.0.0.1:7447"),
    (["--name", "hostb", "--robots", "2", "--listen", "tcp/127.0.0.1:99999"], "--listen", "out of range"),
    (["--name", "hostb", "--robots", "2", "--timeout", "-1"], "--timeout", "positive"),
    (["--name", "hostb", "--robots", "2", "--users", "/nonexistent/users.txt"], "--users", "no such file"),
    (["--name", "hostb", "--robots", "2", "--no-auth", "--users", "x"], "--no-auth", "not with"),
    (["--name", "hostb", "--robots", "2", "--listen", "tls/127.0.0.1:7448"], "--tls", "tls/"),
])
def test_a_bad_router_flag_stops_with_a_message_naming_it(args, flag, words):
    p = _run(["-m", "protocol.router"], *args)
    assert p.returncode == 2, p.stderr
    assert flag in p.stderr and words in p.stderr, p.stderr


def test_the_router_s_own_credentials_must_be_its_own(tmp_path):
    paths = access.write_run_credentials(tmp_path / "c", access.new_credentials([1, 2], ["hostb"]), {"hostb": (2,)})
    p = _run(["-m", "protocol.router"], "--name", "hostb", "--robots", "2", "--users", str(paths["dictionary-hostb"]),
             "--credentials", str(paths["robot2"]))
    assert p.returncode == 2 and "--credentials" in p.stderr and "router-hostb" in p.stderr, p.stderr


def test_a_router_that_cannot_reach_the_world_gives_up_and_says_so(tmp_path):
    p = _run(["-m", "protocol.router"], "--name", "hostb", "--robots", "2", "--no-auth", "--timeout", "1.5",
             "--connect", f"tcp/127.0.0.1:{free_port()}", "--listen", f"tcp/127.0.0.1:{free_port()}")
    assert p.returncode == 1 and "no world router" in p.stderr, p.stderr


@pytest.mark.parametrize("args, flag, words", [
    (["-m", "world", "--no-auth", "--robots", "2", "--router", "hostb"], "--router", "NAME=ROBOTS"),
    (["-m", "world", "--no-auth", "--robots", "2", "--router", "hostb=3"], "--router", "team is 2 robots"),
    (["-m", "world", "--no-auth", "--robots", "3", "--router", "hostb=2", "--router", "hostc=2,3"], "--router",
     "robot 2 is on both"),
    (["-m", "relaymap.cli", "run", "--robots", "2", "--routers", "3"], "--routers", "3 routers for 2 robots"),
    (["-m", "relaymap.cli", "run", "--robots", "2", "--routers", "0"], "--routers", "positive"),
    (["-m", "relaymap.cli", "credentials", "--robots", "2", "--out", "/tmp/never", "--router", "hostb=2",
      "--router", "hostb=1"], "--router", "given twice"),
])
def test_a_bad_router_value_elsewhere_stops_with_a_message_naming_it(args, flag, words):
    p = _run(args)
    assert p.returncode == 2, p.stderr
    assert flag in p.stderr and words in p.stderr, p.stderr


@pytest.fixture()
def two_routers(tmp_path):
    """The world's router (ACL of robots 1..3, host router hostb carrying robots 2 and 3) and hostb's
    router linked to it, as a run configures them; yields (world endpoint, hostb endpoint, credentials,
    what the world heard, what alive tokens it saw, the world's session)."""
    creds = access.new_credentials([1, 2, 3], routers=["hostb", "rogue"])
    routers = {"hostb": (2, 3), "rogue": (3,)}
    paths = access.write_run_credentials(tmp_path / "c", creds, routers)
    world_ep, host_ep = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    world = open_router(world_ep, RouterSecurity(paths["dictionary"], creds["world"],
                                                 access.access_control([1, 2, 3], routers=routers)), zid=WORLD_ZID)
    heard: list[str] = []
    alive: list[str] = []
    decl = [world.declare_subscriber(keys.PREFIX + "/**", lambda s: heard.append(str(s.key_expr))),
            world.declare_queryable(keys.CONFIG_ALL, lambda q: q.reply(q.key_expr, b"config")),
            world.liveliness().declare_subscriber(keys.ALIVE_ALL, lambda s: alive.append(str(s.key_expr)),
                                                  history=True)]
    host = zenoh.open(build(settings("hostb", (2, 3), world_ep, host_ep, paths["dictionary-hostb"],
                                     creds["router-hostb"], timeout_s=10)))
    try:
        yield world_ep, host_ep, creds, paths, heard, alive, world
    finally:
        for d in decl:
            d.undeclare()
        host.close()
        world.close()


def _settle(heard, n, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and len(set(heard)) < n:
        time.sleep(0.1)
    time.sleep(0.5)


def test_behind_the_host_router_robot2_may_do_only_what_robot2_does(two_routers):
    world_ep, host_ep, creds, _, heard, alive, world = two_routers
    s = open_client(host_ep, timeout_s=10.0, credentials=creds["robot2"])
    try:
        got: list[tuple[str, bytes]] = []
        subs = [s.declare_subscriber(k, lambda x: got.append((str(x.key_expr), x.payload.to_bytes())))
                for k in (keys.CLOCK, keys.radio_rx(2), keys.sensors(2), keys.sensors(3), keys.radio_rx(3),
                          keys.radio_rx(1), keys.PREFIX + "/eval/**")]
        tokens = [s.liveliness().declare_token(keys.alive(2)), s.liveliness().declare_token(keys.alive(3))]
        time.sleep(1.0)
        allowed = [keys.radio_tx(2), keys.cmd(2), keys.eval_estimate(2), keys.eval_stats(2), keys.eval_team(2)]
        denied = [keys.radio_tx(3), keys.radio_tx(1), keys.cmd(3), keys.radio_rx(3), keys.CLOCK, keys.CONTROL_END,
                  keys.EVAL_MAP, keys.eval_estimate(3)]
        for k in allowed + denied:
            s.put(k, b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        replies = {n: [r for r in s.get(keys.config(n), timeout=3.0) if r.ok is not None] for n in (1, 2, 3)}
        for k in (keys.CLOCK, keys.radio_rx(2), keys.sensors(2), keys.sensors(3), keys.radio_rx(3), keys.radio_rx(1),
                  keys.EVAL_TRUTH):
            world.put(k, b"y", allowed_destination=zenoh.Locality.REMOTE)
        _settle(heard, len(allowed))
        assert sorted(set(heard)) == sorted(allowed)  # through both routers, and nothing denied
        assert alive == [keys.alive(2)]
        assert len(replies[2]) == 1 and replies[1] == [] and replies[3] == []
        assert sorted({k for k, data in got if data == b"y"}) == sorted({keys.CLOCK, keys.radio_rx(2), keys.sensors(2)})
        for sub in subs:
            sub.undeclare()
        for t in tokens:
            t.undeclare()
    finally:
        s.close()


def test_the_host_router_admits_only_its_robots(two_routers):
    _, host_ep, creds, _, _, _, _ = two_routers
    for user in ("robot1", "central", "operator"):
        with pytest.raises(ConnectionError):
            open_client(host_ep, timeout_s=1.0, credentials=creds[user])
    with pytest.raises(ConnectionError):
        open_client(host_ep, timeout_s=1.0)


def test_a_subverted_host_router_cannot_act_for_robots_it_does_not_carry(two_routers, tmp_path):
    """A router that joins as router-rogue (which carries robot 3 only) but lets robot 1 in with robot 1's
    rights: robot 1's transmissions through it never reach the world, nor do robot 1's deliveries reach it."""
    world_ep, _, creds, paths, heard, _, world = two_routers
    rogue_ep = f"tcp/127.0.0.1:{free_port()}"
    users = tmp_path / "rogue-users.txt"
    users.write_text(f"robot1:{creds['robot1'].password}\nrobot3:{creds['robot3'].password}\n")
    rogue = zenoh.open(build(settings("rogue", (1, 3), world_ep, rogue_ep, users, creds["router-rogue"], timeout_s=10)))
    try:
        r1 = open_client(rogue_ep, timeout_s=10.0, credentials=creds["robot1"])
        r3 = open_client(rogue_ep, timeout_s=10.0, credentials=creds["robot3"])
        got: list[str] = []
        subs = [r1.declare_subscriber(keys.radio_rx(1), lambda x: got.append(str(x.key_expr)))]
        time.sleep(1.0)
        r1.put(keys.radio_tx(1), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        r1.put(keys.cmd(1), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        r3.put(keys.radio_tx(3), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        world.put(keys.radio_rx(1), b"y", allowed_destination=zenoh.Locality.REMOTE)
        _settle(heard, 1)
        assert sorted(set(heard)) == [keys.radio_tx(3)]
        assert got == []
        for sub in subs:
            sub.undeclare()
        r1.close()
        r3.close()
    finally:
        rogue.close()


def test_the_world_refuses_a_host_router_with_a_wrong_password(two_routers, tmp_path):
    world_ep, _, creds, paths, _, _, _ = two_routers
    conf = settings("hostb", (2,), world_ep, f"tcp/127.0.0.1:{free_port()}", paths["dictionary-hostb"],
                    access.Credentials("router-hostb", "guess"), timeout_s=1.5)
    with pytest.raises(Exception):
        zenoh.open(build(conf)).close()


def test_upstream_is_a_router_link_that_gives_up_in_time():
    assert upstream(WORLD, 2.5) == {"connect": {"endpoints": [WORLD], "timeout_ms": 2500, "exit_on_failure": True}}


def test_over_mutual_tls_a_robot_behind_the_host_router_reaches_the_world(tmp_path):
    """TLS on both links: the host router presents router-hostb's certificate to the world's router, and
    knows the world's by its certificate (common name world) as well as its Zenoh id."""
    from protocol.certificates import make_deployment

    certs = make_deployment(tmp_path / "tls", 2, routers=["hostb"])
    creds = access.new_credentials([1, 2], routers=["hostb"])
    paths = access.write_run_credentials(tmp_path / "c", creds, {"hostb": (2,)})
    world_ep, host_ep = f"tls/localhost:{free_port()}", f"tls/localhost:{free_port()}"
    world = open_router(world_ep, RouterSecurity(paths["dictionary"], creds["world"], access.access_control(
        [1, 2], certificates=True, routers={"hostb": (2,)})), tls=certs["world"], zid=WORLD_ZID)
    heard: list[str] = []
    sub = world.declare_subscriber(keys.PREFIX + "/**", lambda s: heard.append(str(s.key_expr)))
    host = zenoh.open(build(settings("hostb", (2,), world_ep, host_ep, paths["dictionary-hostb"],
                                     creds["router-hostb"], tls=certs["router-hostb"], timeout_s=10)))
    try:
        s = open_client(host_ep, timeout_s=10.0, credentials=creds["robot2"], tls=certs["robot2"])
        got: list[str] = []
        rx = s.declare_subscriber(keys.radio_rx(2), lambda x: got.append(x.payload.to_bytes().decode()))
        time.sleep(1.0)
        s.put(keys.radio_tx(2), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        s.put(keys.radio_tx(1), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        world.put(keys.radio_rx(2), b"y", allowed_destination=zenoh.Locality.REMOTE)
        _settle(heard, 1)
        assert sorted(set(heard)) == [keys.radio_tx(2)] and got == ["y"]
        # with the world's router gone, a process with robot 2's password and certificate that claims the
        # world's Zenoh id gets no world's rights: over TLS the link must also carry the world's certificate
        sub.undeclare()
        world.close()
        time.sleep(1.0)
        conf = client_config(host_ep, credentials=creds["robot2"], tls=certs["robot2"])
        conf.insert_json5("id", json.dumps(WORLD_ZID))
        spoof = zenoh.open(conf)
        time.sleep(1.0)
        spoof.put(keys.radio_rx(2), b"forged", congestion_control=zenoh.CongestionControl.BLOCK)
        time.sleep(1.0)
        spoof.close()
        assert got == ["y"]
        rx.undeclare()
        s.close()
    finally:
        host.close()
        world.close()


def test_an_open_host_router_carries_an_open_world_s_traffic():
    """relaymap run --no-auth --routers 2: both routers open, the robots without credentials."""
    world_ep, host_ep = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    world = open_router(world_ep, zid=WORLD_ZID)
    heard: list[str] = []
    sub = world.declare_subscriber(keys.PREFIX + "/**", lambda s: heard.append(str(s.key_expr)))
    host = zenoh.open(build(settings("hostb", (2,), world_ep, host_ep, None, None, timeout_s=10)))
    try:
        s = open_client(host_ep, timeout_s=10.0)
        got: list[bytes] = []
        rx = s.declare_subscriber(keys.radio_rx(2), lambda x: got.append(x.payload.to_bytes()))
        time.sleep(1.0)
        s.put(keys.radio_tx(2), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
        world.put(keys.radio_rx(2), b"y", allowed_destination=zenoh.Locality.REMOTE)
        _settle(heard, 1)
        assert keys.radio_tx(2) in heard and got == [b"y"]
        rx.undeclare()
        s.close()
    finally:
        sub.undeclare()
        host.close()
        world.close()
