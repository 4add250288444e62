"""A deployment's TLS certificates: one certificate authority, and a key and certificate per process.

For runs across hosts, every link can be TLS with mutual certificates (Zenoh's ``transport/link/tls``
with ``enable_mtls``): the router proves it is the deployment's router, each process proves it is the
node it claims, and nothing on the wire is readable. Each process's certificate names it (common name
``world``, ``central``, ``robotK``, as protocol/access.py names users) and the hosts it may be reached
at. Keys are ECDSA P-256, written 0600; the CA's key stays beside its certificate and signs nothing
else. Made with the ``cryptography`` package (docs/security.md, "Across hosts").
"""
from __future__ import annotations

import datetime
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from protocol.access import OPERATOR_USER, WORLD_USER, router_user, user_for

CA_NAME = "relaymap-ca"
VALID_DAYS = 365


@dataclass(frozen=True)
class NodeTls:
    """What one process needs for mutual TLS: the deployment's CA certificate, its own key and certificate."""

    ca_certificate: Path
    certificate: Path
    private_key: Path

    @classmethod
    def in_folder(cls, folder: Path, name: str) -> "NodeTls":
        folder = Path(folder)
        return cls(folder / "ca.pem", folder / f"{name}.pem", folder / f"{name}.key")

    def missing(self) -> list[Path]:
        return [p for p in (self.ca_certificate, self.certificate, self.private_key) if not p.is_file()]


def _write(path: Path, data: bytes, private: bool) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _san(hosts):
    from cryptography import x509

    names = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def make_deployment(folder: Path, robots: int, hosts=("localhost", "127.0.0.1"), routers=()) -> dict[str, NodeTls]:
    """A CA and a certificate for the world, central, robots 1..``robots``, the operator and each host's
    router named in ``routers`` (``router-NAME``) in ``folder``, each valid for ``hosts``; returns
    {name: NodeTls}."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    now = datetime.datetime.now(datetime.timezone.utc)
    until = now + datetime.timedelta(days=VALID_DAYS)

    def key_pem(key) -> bytes:
        return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption())

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, CA_NAME)])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number()).not_valid_before(now).not_valid_after(until)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    _write(folder / "ca.pem", ca.public_bytes(serialization.Encoding.PEM), private=False)
    _write(folder / "ca.key", key_pem(ca_key), private=True)
    out = {}
    for name in (WORLD_USER, user_for(0), *(user_for(r) for r in range(1, robots + 1)), OPERATOR_USER,
                 *(router_user(n) for n in routers)):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
                .issuer_name(ca_name).public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(now).not_valid_after(until)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .add_extension(_san(hosts), critical=False)
                .sign(ca_key, hashes.SHA256()))
        tls = NodeTls.in_folder(folder, name)
        _write(tls.certificate, cert.public_bytes(serialization.Encoding.PEM), private=False)
        _write(tls.private_key, key_pem(key), private=True)
        out[name] = tls
    return out
