"""Credentials and the router's access control: file handling as pure functions, and each refusal on a
real Zenoh router configured as a run's world configures it."""
from __future__ import annotations

import stat
import time

import pytest
import zenoh

from protocol import access, keys
from protocol.session import RouterSecurity, open_client, open_router
from relaymap.launcher import free_port

ROBOTS = [1, 2, 3]


def test_credentials_are_fresh_per_run_and_private(tmp_path):
    a, b = access.new_credentials(ROBOTS), access.new_credentials(ROBOTS)
    assert set(a) == {"world", "central", "robot1", "robot2", "robot3", "operator"}
    assert all(a[u].password != b[u].password for u in a)
    paths = access.write_run_credentials(tmp_path / "creds", a)
    for p in paths.values():
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "creds").stat().st_mode) == 0o700
    assert access.read_credentials(paths["robot2"]) == a["robot2"]
    assert len(paths["dictionary"].read_text().splitlines()) == 6


@pytest.mark.parametrize("text, reason", [
    ("", "found 0 lines"),
    ("robot2:pw\nrobot3:pw\n", "found 2 lines"),
    ("robot2\n", "user:password"),
    ("Robot 2:pw\n", "user:password"),
    ("robot2:\n", "user:password"),
])
def test_a_bad_credentials_file_is_refused_with_its_reason(tmp_path, text, reason):
    p = tmp_path / "c.cred"
    p.write_text(text)
    with pytest.raises(access.CredentialsError, match=reason):
        access.read_credentials(p)


def test_a_missing_or_huge_credentials_file_is_refused(tmp_path):
    with pytest.raises(access.CredentialsError, match="cannot read"):
        access.read_credentials(tmp_path / "nope")
    big = tmp_path / "big"
    big.write_text("x" * 10_000)
    with pytest.raises(access.CredentialsError, match="larger than"):
        access.read_credentials(big)


def test_credentials_come_from_the_environment(tmp_path, monkeypatch):
    p = tmp_path / "robot1.cred"
    p.write_text("robot1:secret\n")
    monkeypatch.delenv(access.CREDENTIALS_ENV, raising=False)
    assert access.credentials_from(None) is None
    monkeypatch.setenv(access.CREDENTIALS_ENV, str(p))
    assert access.credentials_from(None) == access.Credentials("robot1", "secret")


def test_acl_denies_by_default_and_names_each_node():
    acl = access.access_control(ROBOTS)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == {"central", "robot1", "robot2", "robot3", "operator"}
    rules = {r["id"]: r for r in acl["rules"]}
    assert set(rules["robot2-put"]["key_exprs"]) == {keys.radio_tx(2), keys.cmd(2), keys.eval_stats(2),
                                                     keys.eval_estimate(2), keys.eval_team(2), keys.working(2)}
    assert keys.CONTROL_END in rules["central-put"]["key_exprs"]
    assert not any(k.startswith(keys.PREFIX + "/eval") for r in acl["rules"] if r["id"].endswith("subscribe")
                   for k in r["key_exprs"])


@pytest.fixture()
def secured_router(tmp_path):
    """A router with a run's authentication and access control; yields (endpoint, credentials, heard)."""
    creds = access.new_credentials(ROBOTS)
    paths = access.write_run_credentials(tmp_path / "creds", creds)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_router(endpoint, RouterSecurity(paths["dictionary"], creds["world"],
                                                  access.access_control(ROBOTS)))
    heard: list[str] = []
    subs = [router.declare_subscriber(keys.PREFIX + "/**", lambda s: heard.append(str(s.key_expr))),
            router.declare_queryable(keys.CONFIG_ALL, lambda q: q.reply(q.key_expr, b"config"))]
    alive: list[str] = []
    subs.append(router.liveliness().declare_subscriber(keys.ALIVE_ALL, lambda s: alive.append(str(s.key_expr)),
                                                       history=True))
    try:
        yield endpoint, creds, heard, alive, router
    finally:
        for s in subs:
            s.undeclare()
        router.close()


def test_no_credentials_or_wrong_password_cannot_open_a_session(secured_router):
    endpoint, creds, _, _, _ = secured_router
    with pytest.raises(ConnectionError):
        open_client(endpoint, timeout_s=1.0)
    with pytest.raises(ConnectionError, match="robot2"):
        open_client(endpoint, timeout_s=1.0, credentials=access.Credentials("robot2", "guess"))


def test_robot2_may_do_only_what_robot2_does(secured_router):
    endpoint, creds, heard, alive, router = secured_router
    s = open_client(endpoint, timeout_s=10.0, credentials=creds["robot2"])
    try:
        got: list[tuple[str, bytes]] = []
        subs = [s.declare_subscriber(k, lambda x: got.append((str(x.key_expr), x.payload.to_bytes())))
                for k in (keys.CLOCK, keys.radio_rx(2), keys.sensors(2), keys.sensors(3), keys.radio_rx(3),
                          keys.PREFIX + "/eval/**")]
        tokens = [s.liveliness().declare_token(keys.alive(2)), s.liveliness().declare_token(keys.alive(3))]
        time.sleep(0.5)
        allowed = [keys.radio_tx(2), keys.cmd(2), keys.eval_estimate(2), keys.eval_stats(2), keys.eval_team(2)]
        denied = [keys.radio_tx(3), keys.cmd(3), keys.radio_rx(3), keys.CLOCK, keys.CONTROL_END, keys.EVAL_MAP,
                  keys.eval_estimate(3), keys.eval_team(3)]
        for k in allowed + denied:
            s.put(k, b"x")
        replies = {n: [r for r in s.get(keys.config(n), timeout=2.0) if r.ok is not None] for n in (2, 3)}
        for k in (keys.CLOCK, keys.radio_rx(2), keys.sensors(2), keys.sensors(3), keys.radio_rx(3), keys.EVAL_TRUTH):
            router.put(k, b"y", allowed_destination=zenoh.Locality.REMOTE)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and len(set(heard)) < len(allowed):
            time.sleep(0.1)
        time.sleep(0.5)
        assert sorted(set(heard)) == sorted(allowed)  # nothing denied reached the router
        assert alive == [keys.alive(2)]
        assert len(replies[2]) == 1 and replies[3] == []
        # what the router sent it (b"y"; its own puts b"x" loop back inside its own session): its own inputs
        assert sorted({k for k, data in got if data == b"y"}) == sorted({keys.CLOCK, keys.radio_rx(2), keys.sensors(2)})
        for sub in subs:
            sub.undeclare()
        for t in tokens:
            t.undeclare()
    finally:
        s.close()


def test_the_operator_may_only_ask_the_console(secured_router):
    """relaymap ctl's user: its question reaches the world's console, and nothing else it tries goes
    through: no put on any key (the clock, the end, a robot's radio, a map), no truth, no radio, no
    configuration query. A robot may not ask the console."""
    endpoint, creds, heard, alive, router = secured_router
    asked: list[str] = []
    console = router.declare_queryable(keys.CONTROL_OPERATOR, lambda q: (asked.append(str(q.key_expr)),
                                                                          q.reply(q.key_expr, b"status")))
    s = open_client(endpoint, timeout_s=10.0, credentials=creds["operator"])
    robot = open_client(endpoint, timeout_s=10.0, credentials=creds["robot2"])
    try:
        got: list[str] = []  # what the router forwarded to it (its own puts loop back inside its session)
        subs = [s.declare_subscriber(k, lambda x: got.append(str(x.key_expr)) if x.payload.to_bytes() == b"y" else None)
                for k in (keys.CLOCK, keys.radio_rx(2), keys.EVAL_TRUTH, keys.PREFIX + "/eval/**")]
        time.sleep(0.5)
        for k in (keys.CLOCK, keys.CONTROL_END, keys.CONTROL_HOME, keys.CONTROL_SHUTDOWN, keys.radio_tx(2),
                  keys.EVAL_MAP, keys.CONTROL_OPERATOR):
            s.put(k, b"x")
        for k in (keys.CLOCK, keys.radio_rx(2), keys.EVAL_TRUTH):
            router.put(k, b"y", allowed_destination=zenoh.Locality.REMOTE)
        answers = [r.ok.payload.to_bytes() for r in s.get(keys.CONTROL_OPERATOR, timeout=3.0) if r.ok is not None]
        config = [r for r in s.get(keys.config(0), timeout=2.0) if r.ok is not None]
        from_robot = [r for r in robot.get(keys.CONTROL_OPERATOR, timeout=2.0) if r.ok is not None]
        time.sleep(0.5)
        assert answers == [b"status"] and asked == [keys.CONTROL_OPERATOR]
        assert heard == [] and got == [] and config == [] and from_robot == []
        for sub in subs:
            sub.undeclare()
    finally:
        s.close()
        robot.close()
        console.undeclare()
