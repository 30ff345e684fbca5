"""The station's HTTPS certificate (operator_station.tls): made once, kept, checked. No master."""

from __future__ import annotations

import ssl
import stat

import pytest
from conftest import cert_pair
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from operator_station import tls


def test_a_certificate_is_made_once_for_the_served_addresses_and_kept(tmp_path) -> None:
    made = tls.own_certificate(tmp_path, ["10.79.0.1", "robot.local", "127.0.0.1"])
    assert made.made and made.certfile.is_file()
    assert stat.S_IMODE(made.keyfile.stat().st_mode) == 0o600
    cert = x509.load_pem_x509_certificate(made.certfile.read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "robot.local" in san.get_values_for_type(x509.DNSName)
    assert {str(a) for a in san.get_values_for_type(x509.IPAddress)} == {"10.79.0.1", "127.0.0.1"}
    # The fingerprint the operator compares with the browser's: SHA-256 of the DER.
    der = cert.public_bytes(serialization.Encoding.DER)
    digest = hashes.Hash(hashes.SHA256())
    digest.update(der)
    assert made.fingerprint == ":".join(f"{b:02X}" for b in digest.finalize())
    again = tls.own_certificate(tmp_path, ["10.79.0.1", "127.0.0.1"])
    assert not again.made and again.fingerprint == made.fingerprint
    tls.server_context(again)  # loads as a TLS server's chain


def test_a_new_address_or_a_broken_file_makes_a_new_certificate(tmp_path) -> None:
    first = tls.own_certificate(tmp_path, ["10.79.0.1"])
    moved = tls.own_certificate(tmp_path, ["10.80.0.1"])
    assert moved.made and moved.fingerprint != first.fingerprint
    (tmp_path / tls.CERT_NAME).write_text("not a certificate")
    assert tls.own_certificate(tmp_path, ["10.80.0.1"]).made


def test_the_user_s_own_certificate_is_used_as_given(tmp_path) -> None:
    certfile, keyfile = cert_pair(tmp_path, 30)
    served = tls.user_certificate(certfile, keyfile)
    assert not served.made and str(served.certfile) == certfile
    assert isinstance(tls.server_context(served), ssl.SSLContext)


def test_a_bad_user_certificate_is_refused_naming_the_parameter(tmp_path) -> None:
    certfile, keyfile = cert_pair(tmp_path, 30)
    _, other_key = cert_pair(tmp_path, 30, "other")
    expired, expired_key = cert_pair(tmp_path, -1, "old")
    cases = {
        ("", keyfile): "~certfile and ~keyfile go together",
        (str(tmp_path / "missing.crt"), keyfile): "~certfile: cannot read",
        (keyfile, keyfile): "~certfile: ",
        (certfile, certfile): "~keyfile: ",
        (certfile, other_key): "~keyfile is not the key of ~certfile",
        (expired, expired_key): "~certfile: the certificate expired",
    }
    for (c, k), says in cases.items():
        with pytest.raises(tls.TlsError) as err:
            tls.user_certificate(c, k)
        assert says in str(err.value), (c, k, str(err.value))
