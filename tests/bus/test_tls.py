"""Mutual TLS between a run's routers (bus.tls), on real Zenoh routers on loopback."""

from __future__ import annotations

import datetime
import ipaddress
import time

import pytest
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID

from beaconswarm.bus import session, tls


def test_a_routers_certificate_names_its_addresses_and_is_signed_by_the_runs_authority():
    ca = tls.Authority("run7")
    me = ca.issue("router1", ["10.1.2.3", "host1.example"])
    cert = x509.load_pem_x509_certificate(me.certificate.encode())
    root = x509.load_pem_x509_certificate(ca.certificate.encode())
    cert.verify_directly_issued_by(root)  # raises if not
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert names.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("10.1.2.3")]
    assert names.get_values_for_type(x509.DNSName) == ["host1.example"]
    usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert set(usage) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
    lasts = cert.not_valid_after_utc - cert.not_valid_before_utc
    assert datetime.timedelta(days=tls.VALID_DAYS) <= lasts <= datetime.timedelta(days=tls.VALID_DAYS, minutes=6)
    assert root.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    # Another run's authority did not sign it.
    with pytest.raises(Exception):
        cert.verify_directly_issued_by(x509.load_pem_x509_certificate(tls.Authority("run7").certificate.encode()))
    assert "PRIVATE" not in repr(me) and "PRIVATE" not in str(me) and "PRIVATE KEY" in me.private_key
    with pytest.raises(ValueError, match="router r: a certificate needs at least one address"):
        ca.issue("r", [])


def _delivered(main, via: tls.Identity | None, tls_endpoint: str) -> int:
    """Puts from a router linked to ``main`` at ``tls_endpoint`` holding ``via`` that reach ``main``."""
    got: list[bytes] = []
    sub = main.declare_subscriber("x/**", lambda sample: got.append(sample.payload.to_bytes()))
    other = session.open_router([session.endpoint(session.free_port())], tls_endpoint, tls=via)
    try:
        time.sleep(1.0)  # the link (if any) and the subscription's route
        pub = other.declare_publisher("x/y")
        for _ in range(5):
            pub.put(b"over tls")
            time.sleep(0.05)
        time.sleep(0.5)
    finally:
        other.close()
        sub.undeclare()
    return len(got)


def test_routers_link_over_tls_only_with_a_certificate_of_the_same_run():
    ca = tls.Authority("r1")
    port = session.free_port()
    main = session.open_router([session.endpoint(session.free_port()), f"tls/127.0.0.1:{port}"],
                               tls=ca.issue("launcher", ["127.0.0.1"]))
    try:
        where = f"tls/127.0.0.1:{port}"
        assert _delivered(main, ca.issue("router1", ["127.0.0.1"]), where) == 5
        assert _delivered(main, tls.Authority("r1").issue("router1", ["127.0.0.1"]), where) == 0  # another authority
        assert _delivered(main, None, where) == 0  # no certificate at all
        # The name check: a certificate for another address is refused by the connecting side.
        elsewhere = ca.issue("launcher", ["10.9.9.9"])
        port2 = session.free_port()
        wrong = session.open_router([f"tls/127.0.0.1:{port2}"], tls=elsewhere)
        try:
            assert _delivered(wrong, ca.issue("router1", ["127.0.0.1"]), f"tls/127.0.0.1:{port2}") == 0
        finally:
            wrong.close()
    finally:
        main.close()
