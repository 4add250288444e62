"""--zenoh-config: a deployment's JSON5 file merged over relaymap's defaults and under its explicit flags,
the keys relaymap keeps refused, bad files stopping with the flag named; and real sessions and processes
that find each other only through the files."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from protocol import access, keys
from protocol.access import Credentials
from protocol.certificates import NodeTls
from protocol.session import DEFAULT_ENDPOINT, RouterSecurity, client_config, open_client, open_router, router_config
from protocol.zenoh_config import MAX_FILE_BYTES, RELAYMAP_OWNS, ZenohConfigError, load, merged
from relaymap.launcher import free_port

ROOT = Path(__file__).resolve().parents[1]


def conf(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


def write(tmp_path: Path, text: str, name: str = "zenoh.json5") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def run(*args, module="relaymap.cli"):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)


# --- merging -------------------------------------------------------------------------------------------

def test_objects_merge_key_by_key_and_lists_are_replaced():
    base = {"a": {"x": 1, "y": {"p": 1, "q": 2}}, "l": [1, 2], "s": "keep"}
    over = {"a": {"y": {"q": 3}, "z": 4}, "l": [9]}
    assert merged(base, over) == {"a": {"x": 1, "y": {"p": 1, "q": 3}, "z": 4}, "l": [9], "s": "keep"}
    assert base == {"a": {"x": 1, "y": {"p": 1, "q": 2}}, "l": [1, 2], "s": "keep"}  # inputs untouched
    # a value of another type replaces an object, and an object replaces a list
    assert merged({"e": {"router": [1]}}, {"e": [2]}) == {"e": [2]}
    assert merged({"e": [1]}, {"e": {"router": [2]}}) == {"e": {"router": [2]}}


def test_without_a_file_the_configuration_is_as_before():
    """What relaymap sets when no file is given, built key by key on zenoh's defaults."""
    tls = NodeTls(Path("/d/ca.pem"), Path("/d/robot1.pem"), Path("/d/robot1.key"))
    router = zenoh.Config()
    router.insert_json5("mode", '"router"')
    router.insert_json5("scouting/multicast/enabled", "false")
    router.insert_json5("scouting/gossip/enabled", "false")
    router.insert_json5("transport/shared_memory/enabled", "false")
    router.insert_json5("listen/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    assert json.loads(str(router_config())) == json.loads(str(router))
    client = zenoh.Config()
    client.insert_json5("mode", '"client"')
    client.insert_json5("scouting/multicast/enabled", "false")
    client.insert_json5("scouting/gossip/enabled", "false")
    client.insert_json5("transport/shared_memory/enabled", "false")
    client.insert_json5("connect/endpoints", '["tls/world.lab:7447"]')
    client.insert_json5("transport/link/tls", json.dumps({
        "root_ca_certificate": "/d/ca.pem", "connect_certificate": "/d/robot1.pem",
        "connect_private_key": "/d/robot1.key", "enable_mtls": True}))
    client.insert_json5("transport/link/tx/lease", "3000")
    client.insert_json5("transport/auth/usrpwd", '{"user": "robot1", "password": "pw"}')
    assert json.loads(str(client_config("tls/world.lab:7447", 3000, Credentials("robot1", "pw"), tls))) == \
        json.loads(str(client))


# --- precedence: relaymap's defaults < the file < explicit settings ---------------------------------------

def test_the_file_sets_what_relaymap_leaves_to_zenoh():
    f = {"transport": {"link": {"tx": {"lease": 4000, "queue": {"size": {"data": 8}}}}},
         "queries_default_timeout": 2500}
    c = client_config(zenoh_file=f)
    assert conf(c, "transport/link/tx/lease") == 4000
    assert conf(c, "transport/link/tx/queue/size/data") == 8
    assert conf(c, "transport/link/tx/queue/size/data_low") == \
        conf(zenoh.Config(), "transport/link/tx/queue/size/data_low")  # zenoh's default beside it stays
    assert conf(c, "queries_default_timeout") == 2500
    assert conf(c, "mode") == "client" and conf(c, "scouting/multicast/enabled") is False
    # no shared memory unless a file asks for it: its pools count in every process's RSS
    assert conf(c, "transport/shared_memory/enabled") is False
    assert conf(router_config(None), "transport/shared_memory/enabled") is False
    shm = {"transport": {"shared_memory": {"enabled": True}}}
    assert conf(client_config(zenoh_file=shm), "transport/shared_memory/enabled") is True


def test_an_endpoint_flag_wins_and_without_it_the_file_wins():
    f = {"connect": {"endpoints": ["tcp/127.0.0.1:9001", "tcp/127.0.0.1:9002"], "timeout_ms": 500}}
    assert conf(client_config(None, zenoh_file=f), "connect/endpoints") == f["connect"]["endpoints"]
    flag = client_config("tcp/127.0.0.1:9100", zenoh_file=f)
    assert conf(flag, "connect/endpoints") == ["tcp/127.0.0.1:9100"]
    assert conf(flag, "connect/timeout_ms") == 500  # the rest of the file's section stays
    assert conf(client_config(None), "connect/endpoints") == [DEFAULT_ENDPOINT]
    assert conf(client_config(None, zenoh_file={"scouting": {"timeout": 10}}), "connect/endpoints") == [DEFAULT_ENDPOINT]
    r = {"listen": {"endpoints": {"router": ["tcp/127.0.0.1:9003"]}}}
    assert conf(router_config(None, zenoh_file=r), "listen/endpoints") == ["tcp/127.0.0.1:9003"]
    # a per-mode list without this process's mode leaves it the default, as the TLS checks assume
    assert conf(client_config(None, zenoh_file={"connect": {"endpoints": {"router": ["tcp/127.0.0.1:9005"]}}}),
                "connect/endpoints") == [DEFAULT_ENDPOINT]
    assert conf(router_config("tcp/127.0.0.1:9004", zenoh_file=r), "listen/endpoints") == ["tcp/127.0.0.1:9004"]


def test_the_endpoints_a_process_checks_are_the_ones_it_uses():
    from protocol.cli import endpoints_in_use

    f = {"connect": {"endpoints": {"client": ["tls/a:1", "tls/b:2"]}}, "listen": {"endpoints": ["tcp/127.0.0.1:3"]}}
    assert endpoints_in_use("tcp/127.0.0.1:9", f, "connect", "client") == ["tcp/127.0.0.1:9"]
    assert endpoints_in_use(None, f, "connect", "client") == ["tls/a:1", "tls/b:2"]
    assert endpoints_in_use(None, f, "listen", "router") == ["tcp/127.0.0.1:3"]
    assert endpoints_in_use(None, {"connect": {"endpoints": {"router": ["tcp/x:1"]}}}, "connect", "client") == \
        [DEFAULT_ENDPOINT]
    assert endpoints_in_use(None, None, "connect", "client") == [DEFAULT_ENDPOINT]


def test_tls_flag_sets_its_certificates_over_the_files_tls_options():
    tls = NodeTls(Path("/d/ca.pem"), Path("/d/central.pem"), Path("/d/central.key"))
    f = {"transport": {"link": {"tls": {"root_ca_certificate": "/elsewhere/ca.pem", "verify_name_on_connect": False}}}}
    got = conf(client_config("tls/world.lab:7447", tls=tls, zenoh_file=f), "transport/link/tls")
    assert got["root_ca_certificate"] == "/d/ca.pem" and got["connect_certificate"] == "/d/central.pem"
    assert got["enable_mtls"] is True and got["verify_name_on_connect"] is False
    # without --tls, the file's TLS settings are used as they are
    alone = conf(client_config(None, zenoh_file=f), "transport/link/tls")
    assert alone["root_ca_certificate"] == "/elsewhere/ca.pem"


def test_the_router_keeps_relaymaps_security_over_any_file(tmp_path):
    own = Credentials("world", "pw")
    acl = access.access_control([1, 2])
    f = {"transport": {"link": {"tx": {"lease": 5000}}}}
    c = router_config(None, RouterSecurity(tmp_path / "users.txt", own, acl), zenoh_file=f)
    assert conf(c, "access_control/enabled") is True and conf(c, "access_control/default_permission") == "deny"
    assert conf(c, "transport/auth/usrpwd/user") == "world"
    assert conf(c, "transport/link/tx/lease") == 5000 and conf(c, "mode") == "router"
    # a file handed to the session functions directly is checked as well
    with pytest.raises(ZenohConfigError, match="access_control"):
        router_config(None, zenoh_file={"access_control": {"enabled": False}})


# --- refusals -----------------------------------------------------------------------------------------

def nested(path: str, value) -> dict:
    for key in reversed(path.split("/")):
        value = {key: value}
    return value


@pytest.mark.parametrize("key", sorted(RELAYMAP_OWNS))
def test_each_key_relaymap_keeps_is_refused_naming_it_and_why(tmp_path, key):
    value = {"enabled": True} if key not in ("mode",) else "peer"
    path = write(tmp_path, json.dumps(nested(key, value)))
    with pytest.raises(ZenohConfigError) as e:
        load(path)
    assert f"sets {key}," in str(e.value) and RELAYMAP_OWNS[key] in str(e.value)


def test_a_key_beside_the_kept_ones_is_allowed(tmp_path):
    path = write(tmp_path, "{scouting: {timeout: 1000}, transport: {link: {tx: {lease: 3000}}}}")
    assert load(path) == {"scouting": {"timeout": 1000}, "transport": {"link": {"tx": {"lease": 3000}}}}


@pytest.mark.parametrize("text, reason", [
    ("{bogus", "not valid JSON5"),
    ("[1, 2]", "must hold a JSON5 object"),
    ('"router"', "must hold a JSON5 object"),
    ("{transport: {link: {tx: {lease: 'soon'}}}}", "zenoh rejects transport/link/tx/lease"),
    ("{transport: {link: {tx: {lease: NaN}}}}", "not finite"),
    ("{connect: {endpoints: ['localhost']}}", "zenoh rejects connect/endpoints"),
    ("{nonsense: 1}", "zenoh rejects nonsense: unknown field"),
    ("{a:" * 3000 + "1" + "}" * 3000, "nested too deeply"),
])
def test_a_bad_file_is_refused_with_its_reason(tmp_path, text, reason):
    with pytest.raises(ZenohConfigError, match=reason):
        load(write(tmp_path, text))


def test_a_missing_binary_or_oversized_file_is_refused_before_parsing(tmp_path):
    with pytest.raises(ZenohConfigError, match="cannot read"):
        load(tmp_path / "nope.json5")
    (tmp_path / "bin.json5").write_bytes(b"{\xff\xfe}")
    with pytest.raises(ZenohConfigError, match="not UTF-8"):
        load(tmp_path / "bin.json5")
    big = write(tmp_path, "{" + " " * MAX_FILE_BYTES + "}")
    t0 = time.monotonic()
    with pytest.raises(ZenohConfigError, match="larger than 256 KiB"):
        load(big)
    assert time.monotonic() - t0 < 1.0  # refused by its size, not after parsing it


# --- the command line ---------------------------------------------------------------------------------

@pytest.mark.parametrize("text, says", [
    ("{transport: {link: {tx: {lease: 'soon'}}}}", "transport/link/tx/lease"),
    ("{mode: 'peer'}", "sets mode"),
    ("{scouting: {multicast: {enabled: true}}}", "sets scouting/multicast"),
])
def test_a_robot_given_a_bad_file_exits_2_naming_the_flag(tmp_path, text, says):
    p = run("--id", "1", "--zenoh-config", str(write(tmp_path, text, "bad.json5")), module="agents")
    assert p.returncode == 2, p.stderr
    assert "argument --zenoh-config" in p.stderr and "bad.json5" in p.stderr and says in p.stderr


@pytest.mark.parametrize("module", ["central", "world"])
def test_central_and_the_world_refuse_a_bad_file_too(tmp_path, module):
    p = run("--zenoh-config", str(write(tmp_path, "{access_control: {enabled: false}}")), module=module)
    assert p.returncode == 2 and "argument --zenoh-config" in p.stderr and "sets access_control" in p.stderr


def test_a_tls_endpoint_from_the_file_still_needs_the_tls_flag(tmp_path):
    p = run("--id", "1", "--zenoh-config", str(write(tmp_path, "{connect: {endpoints: ['tls/world.lab:7447']}}")),
            module="agents")
    assert p.returncode == 2 and "tls/world.lab:7447" in p.stderr and "--tls" in p.stderr


@pytest.mark.parametrize("command, text, key", [
    ("run", "{connect: {endpoints: ['tcp/127.0.0.1:9']}}", "connect/endpoints"),
    ("sweep", "{listen: {endpoints: {router: ['tcp/0.0.0.0:9']}}}", "listen/endpoints"),
    ("run", "{id: 'aaaa'}", "id"),
    ("sweep", "{transport: {auth: {usrpwd: {user: 'x'}}}}", "transport/auth"),
])
def test_relaymap_run_and_sweep_check_the_file_before_starting(tmp_path, command, text, key):
    out = tmp_path / "out"
    p = run(command, "--zenoh-config", str(write(tmp_path, text)), "--out", str(out))
    assert p.returncode == 2 and "argument --zenoh-config" in p.stderr and f"sets {key}" in p.stderr, p.stderr
    assert not out.exists()


def test_relaymap_run_hands_the_file_to_every_process(tmp_path, monkeypatch):
    from relaymap import launcher

    f = write(tmp_path, "{transport: {link: {tx: {lease: 3000}}}}")
    started = []
    monkeypatch.setattr(launcher.subprocess, "Popen", lambda cmd, **kw: started.append(cmd))
    run_ = launcher.Launcher([], 1, tmp_path / "out", zenoh_config=f)
    for name, module in (("world", "world"), ("central", "central"), ("robot1", "agents")):
        run_._spawn(name, module, ["--x"])
    for log in run_._logs:
        log.close()
    assert [cmd[2] for cmd in started] == ["world", "central", "agents"]
    assert all(cmd[-2:] == ["--zenoh-config", str(f)] for cmd in started)


# --- real sessions and processes ----------------------------------------------------------------------

def test_a_router_and_a_client_find_each_other_through_their_files(tmp_path):
    """Neither session is given an endpoint: the router listens where its file says, the client
    connects where its file says, with the file's lease and queue sizes, and a message goes through the
    router's real authentication and access control."""
    port = free_port()
    creds = access.new_credentials([1])
    paths = access.write_run_credentials(tmp_path / "creds", creds)
    router_file = load(write(tmp_path, f"{{listen: {{endpoints: ['tcp/127.0.0.1:{port}']}}, "
                                       f"transport: {{link: {{tx: {{lease: 6000}}}}}}}}", "router.json5"))
    client_file = load(write(tmp_path, f"""{{
        // a deployment's client: where the router is, and its own timeouts
        connect: {{endpoints: ["tcp/127.0.0.1:{port}"], timeout_ms: 5000}},
        transport: {{link: {{tx: {{lease: 3000, queue: {{size: {{data: 8}}}}}}}}}},
    }}""", "client.json5"))
    router = open_router(None, RouterSecurity(paths["dictionary"], creds["world"], access.access_control([1])),
                         zenoh_file=router_file)
    with socket.create_connection(("127.0.0.1", port), timeout=2):
        pass  # the router listens where its file says
    assert conf(router_config(None, zenoh_file=router_file), "listen/endpoints") == [f"tcp/127.0.0.1:{port}"]
    heard = []
    sub = router.declare_subscriber(keys.radio_tx(1), lambda s: heard.append(s.payload.to_bytes()))
    try:
        client = open_client(None, timeout_s=10, credentials=creds["robot1"], zenoh_file=client_file)
        try:
            deadline = time.monotonic() + 5
            while not heard and time.monotonic() < deadline:
                client.put(keys.radio_tx(1), b"over the file's endpoint")
                time.sleep(0.1)
        finally:
            client.close()
    finally:
        sub.undeclare()
        router.close()
    assert heard and heard[0] == b"over the file's endpoint"


def test_a_world_and_a_robot_started_with_files_connect(tmp_path):
    """``python -m world`` listens where its file says and ``python -m agents`` connects where its file
    says (neither is given --listen or --connect): the world sees the robot come up, and only central,
    never started, is missing."""
    port = free_port()
    cred = tmp_path / "creds"
    assert run("credentials", "--robots", "1", "--out", str(cred)).returncode == 0
    world_file = write(tmp_path, f"{{listen: {{endpoints: ['tcp/127.0.0.1:{port}']}}}}", "world.json5")
    robot_file = write(tmp_path, f"{{connect: {{endpoints: ['tcp/127.0.0.1:{port}']}}, "
                                 f"transport: {{link: {{tx: {{lease: 4000}}}}}}}}", "robot.json5")
    world = subprocess.Popen([sys.executable, "-m", "world", "--scenario", "house", "--robots", "1",
                              "--startup-timeout", "25", "--users", str(cred / "users.txt"),
                              "--credentials", str(cred / "world.cred"), "--zenoh-config", str(world_file)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    robot = subprocess.Popen([sys.executable, "-m", "agents", "--id", "1", "--credentials",
                              str(cred / "robot1.cred"), "--zenoh-config", str(robot_file)],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out, _ = world.communicate(timeout=90)
    finally:
        for p in (world, robot):
            if p.poll() is None:
                p.terminate()
                p.wait(10)
    assert f"router on tcp/127.0.0.1:{port}" in out, out
    assert "nodes [0] did not come up" in out, out


def test_the_documented_examples_are_accepted(tmp_path):
    example = load(ROOT / "docs" / "zenoh-client.json5")
    assert conf(client_config(None, zenoh_file=example), "connect/endpoints") == ["tls/world.lab:7447"]
    doc = (ROOT / "docs" / "architecture.md").read_text()
    section = doc[doc.index("## Zenoh configuration"):]
    snippet = section[section.index("```json5\n") + len("```json5\n"):section.index("\n```", section.index("```json5"))]
    for_run = load(write(tmp_path, snippet))
    assert for_run["transport"]["link"]["tx"]["lease"] == 20000
    assert not {"listen", "connect", "id"} & set(for_run)  # what relaymap run refuses
