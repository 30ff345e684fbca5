"""The station's HTTPS: its own key and certificate, or the user's (ROS-free).

A page served beyond loopback must be a secure origin: browsers give the microphone only
to https (or localhost), and the token must never cross a network in the clear. On first
start the station makes an EC P-256 key and a self-signed certificate for the addresses it
serves and keeps them in a directory of its own (under $ROS_HOME); the operator compares
the SHA-256 fingerprint it prints with the one the browser shows, and accepts it once.
A certificate that no longer covers the addresses, or is near its end, is made afresh.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import socket
import ssl
from dataclasses import dataclass
from pathlib import Path

import psutil
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

CERT_NAME = "operator_station.crt"
KEY_NAME = "operator_station.key"
VALID_DAYS = 365
RENEW_BEFORE = datetime.timedelta(days=7)


class TlsError(ValueError):
    """A certificate or key cannot be used; the message names which and why."""


@dataclass(frozen=True)
class Served:
    """The certificate the station serves with, and what to show the operator."""

    certfile: Path
    keyfile: Path
    fingerprint: str  # SHA-256, colon-separated hex, as browsers show it
    made: bool  # True when made at this start


def served_addresses(host: str) -> list[str]:
    """The names a certificate for ``host`` must cover: the address itself, or for a
    wildcard (0.0.0.0, ::) every address of this machine's interfaces and its host name."""
    if host not in ("0.0.0.0", "::", ""):
        return [host]
    out = []
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family in (socket.AF_INET, socket.AF_INET6) and "%" not in a.address:
                out.append(a.address)
    return [*dict.fromkeys(out), socket.gethostname(), "localhost"]


def url_host(host: str) -> str:
    """``host`` as it goes in a URL (an IPv6 address in brackets)."""
    return f"[{host}]" if ":" in host else host


def fingerprint(cert: x509.Certificate) -> str:
    return ":".join(f"{b:02X}" for b in cert.fingerprint(hashes.SHA256()))


def _now() -> datetime.datetime:
    return datetime.datetime.now(datetime.UTC)


def _names(hosts: list[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for host in dict.fromkeys(hosts):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            out.append(x509.DNSName(host))
    return out


def _covers(cert: x509.Certificate, hosts: list[str]) -> bool:
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return False
    return all(name in san for name in _names(hosts))


def _read_cert(path: Path, what: str) -> x509.Certificate:
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except OSError as exc:
        raise TlsError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    except ValueError:
        raise TlsError(f"{what}: {path} is not a PEM certificate") from None


def _read_key(path: Path, what: str) -> ec.EllipticCurvePrivateKey:
    try:
        key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    except OSError as exc:
        raise TlsError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    except (ValueError, TypeError):
        raise TlsError(f"{what}: {path} is not an unencrypted PEM private key") from None
    return key  # type: ignore[return-value]


def _check_pair(cert: x509.Certificate, key, cert_what: str, key_what: str) -> None:  # noqa: ANN001
    now = _now()
    if cert.not_valid_after_utc <= now:
        raise TlsError(f"{cert_what}: the certificate expired on {cert.not_valid_after_utc:%F}")
    if cert.not_valid_before_utc > now:
        raise TlsError(f"{cert_what}: the certificate is valid from {cert.not_valid_before_utc:%F}")
    pub = serialization.PublicFormat.SubjectPublicKeyInfo
    enc = serialization.Encoding.DER
    if cert.public_key().public_bytes(enc, pub) != key.public_key().public_bytes(enc, pub):
        raise TlsError(f"{key_what} is not the key of {cert_what}")


def user_certificate(certfile: str, keyfile: str) -> Served:
    """The user's own certificate and key (~certfile, ~keyfile), checked."""
    if not certfile or not keyfile:
        raise TlsError("~certfile and ~keyfile go together: give both, or neither")
    cert_path, key_path = Path(certfile), Path(keyfile)
    cert = _read_cert(cert_path, "~certfile")
    key = _read_key(key_path, "~keyfile")
    _check_pair(cert, key, "~certfile", "~keyfile")
    return Served(cert_path, key_path, fingerprint(cert), made=False)


def own_certificate(directory: Path, hosts: list[str]) -> Served:
    """The station's own certificate for ``hosts`` in ``directory``: the one kept there if it
    covers them and is valid for a while yet, else a new key and certificate."""
    cert_path, key_path = directory / CERT_NAME, directory / KEY_NAME
    if cert_path.is_file() and key_path.is_file():
        try:
            cert = _read_cert(cert_path, str(cert_path))
            key = _read_key(key_path, str(key_path))
            _check_pair(cert, key, str(cert_path), str(key_path))
            if _covers(cert, hosts) and cert.not_valid_after_utc - _now() > RENEW_BEFORE:
                return Served(cert_path, key_path, fingerprint(cert), made=False)
        except TlsError:
            pass  # a broken or foreign pair there: made afresh below
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TlsError(f"cannot make {directory}: {exc.strerror or exc}") from None
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "operator_station")])
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
        .add_extension(x509.SubjectAlternativeName(_names(hosts)), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]), critical=False
        )
        .sign(key, hashes.SHA256())
    )
    key_bytes = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    try:
        # The key is readable by its owner only, from its first byte.
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as out:
            out.write(key_bytes)
        cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    except OSError as exc:
        why = exc.strerror or exc
        raise TlsError(f"cannot write the certificate into {directory}: {why}") from None
    return Served(cert_path, key_path, fingerprint(cert), made=True)


def server_context(served: Served) -> ssl.SSLContext:
    """The TLS context tornado serves with (TLS 1.2 or newer)."""
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(str(served.certfile), str(served.keyfile))
    except (OSError, ssl.SSLError) as exc:
        raise TlsError(f"cannot serve with {served.certfile}: {exc}") from None
    return ctx
