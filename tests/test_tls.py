"""Mutual TLS on loopback: a deployment's certificates (relaymap certificates), a whole run with every
link TLS and every process authenticated twice (its certificate and its credentials), and the clients
the router must refuse."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from protocol import access
from protocol.certificates import NodeTls, make_deployment
from protocol.session import RouterSecurity, open_client, open_router
from relaymap.launcher import free_port
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_certificates_name_each_process_and_keep_keys_private(tmp_path):
    from cryptography import x509
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    made = make_deployment(tmp_path / "tls", 2, hosts=("localhost", "127.0.0.1", "robot-2.lab"))
    assert set(made) == {"world", "central", "robot1", "robot2", "operator"}
    ca = x509.load_pem_x509_certificate((tmp_path / "tls" / "ca.pem").read_bytes())
    for name, tls in made.items():
        assert tls.missing() == []
        assert (tls.private_key.stat().st_mode & 0o777) == 0o600
        cert = x509.load_pem_x509_certificate(tls.certificate.read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        assert cert.issuer == ca.subject
        ca.public_key().verify(cert.signature, cert.tbs_certificate_bytes, ec.ECDSA(cert.signature_hash_algorithm))
        sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert "robot-2.lab" in sans.get_values_for_type(x509.DNSName)


def test_the_router_refuses_a_client_without_the_deployment_s_certificate(tmp_path):
    ours = make_deployment(tmp_path / "ours", 1)
    theirs = make_deployment(tmp_path / "theirs", 1)
    creds = access.new_credentials([1])
    paths = access.write_run_credentials(tmp_path / "creds", creds)
    port = free_port()
    router = open_router(f"tls/localhost:{port}", RouterSecurity(paths["dictionary"], creds["world"],
                                                                 access.access_control([1])), ours["world"])
    try:
        open_client(f"tls/localhost:{port}", timeout_s=10, credentials=creds["robot1"], tls=ours["robot1"]).close()
        for kw in ({"tls": theirs["robot1"]}, {"tls": None}):
            with pytest.raises(ConnectionError):
                open_client(f"tls/localhost:{port}", timeout_s=1.5, credentials=creds["robot1"], **kw)
        with pytest.raises(ConnectionError):  # plain TCP to a TLS port
            open_client(f"tcp/127.0.0.1:{port}", timeout_s=1.5, credentials=creds["robot1"])
    finally:
        router.close()


def test_with_tls_a_user_s_rights_need_its_own_certificate(tmp_path):
    import time

    import zenoh

    from protocol import keys

    certs = make_deployment(tmp_path / "tls", 2)
    creds = access.new_credentials([1, 2])
    paths = access.write_run_credentials(tmp_path / "creds", creds)
    port = free_port()
    router = open_router(f"tls/localhost:{port}", RouterSecurity(
        paths["dictionary"], creds["world"], access.access_control([1, 2], certificates=True)), certs["world"])
    heard: list[str] = []
    sub = router.declare_subscriber(keys.PREFIX + "/**", lambda s: heard.append(str(s.key_expr)))
    try:
        for cert, expect in (("robot2", []), ("robot1", [keys.radio_tx(1)])):  # robot 1's password, whose cert
            s = open_client(f"tls/localhost:{port}", timeout_s=10, credentials=creds["robot1"], tls=certs[cert])
            s.put(keys.radio_tx(1), b"x", congestion_control=zenoh.CongestionControl.BLOCK)
            time.sleep(0.5)
            assert heard == expect, cert
            s.close()
    finally:
        sub.undeclare()
        router.close()


def test_a_whole_run_over_mutual_tls(tmp_path):
    scenario = corridor_scenario(tmp_path)
    subprocess.run([sys.executable, "-m", "relaymap.cli", "certificates", "--robots", "2", "--out",
                    str(tmp_path / "tls")], check=True, cwd=ROOT, capture_output=True)
    subprocess.run([sys.executable, "-m", "relaymap.cli", "credentials", "--robots", "2", "--out",
                    str(tmp_path / "creds")], check=True, cwd=ROOT, capture_output=True)
    ep = f"tls/localhost:{free_port()}"
    tls, creds, out = str(tmp_path / "tls"), tmp_path / "creds", tmp_path / "out"
    logs = open(tmp_path / "nodes.log", "w")
    world = subprocess.Popen([sys.executable, "-m", "world", "--scenario", str(scenario), "--robots", "2", "--range",
                              "3", "--seed", "3", "--max-sim-time", "40", "--listen", ep, "--out", str(out),
                              "--users", str(creds / "users.txt"), "--credentials", str(creds / "world.cred"),
                              "--tls", tls], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    nodes = [subprocess.Popen([sys.executable, "-m", "central", "--connect", ep, "--credentials",
                               str(creds / "central.cred"), "--tls", tls], cwd=ROOT, stdout=logs, stderr=logs)]
    nodes += [subprocess.Popen([sys.executable, "-m", "agents", "--id", str(i), "--connect", ep, "--credentials",
                                str(creds / f"robot{i}.cred"), "--tls", tls], cwd=ROOT, stdout=logs, stderr=logs)
              for i in (1, 2)]
    try:
        text, _ = world.communicate(timeout=300)
        assert world.returncode == 0, text
        for n in nodes:
            assert n.wait(timeout=30) == 0
    finally:
        for p in (world, *nodes):
            if p.poll() is None:
                p.kill()
        logs.close()
    res = json.loads((out / "result.json").read_text())
    assert res["end_reason"] == "sim time cap 40 s" and res["iterations"] >= 1 and res["completion_pct"] > 0
    assert res["radio"]["relayed"] > 0


def test_tls_flags_are_checked(tmp_path):
    make_deployment(tmp_path / "tls", 1)
    p = subprocess.run([sys.executable, "-m", "agents", "--id", "1", "--connect", "tcp/127.0.0.1:7447", "--tls",
                        str(tmp_path / "tls")], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "--tls" in p.stderr and "tls/HOST:PORT" in p.stderr
    p = subprocess.run([sys.executable, "-m", "agents", "--id", "3", "--connect", "tls/localhost:7447", "--tls",
                        str(tmp_path / "tls")], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and "robot3.pem" in p.stderr
    assert NodeTls.in_folder(tmp_path / "tls", "robot1").missing() == []
