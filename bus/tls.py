"""TLS between a run's routers: a certificate authority made for the run, and the certificates
it issues to each router (mutual TLS: a router accepts another's link only with a certificate of
the same run's authority).

The authority's private key lives in the launcher's memory for the run and is never written:
when the run ends no further certificate of it can be made. Each router's certificate names the
addresses it is reached at (checked by the connecting side: ``verify_name_on_connect``) and is
valid for :data:`VALID_DAYS`. Zenoh reads the PEMs from its config, base64-encoded, so no key
file is left on disk either.

Only the links between routers are TLS: agents reach their own host's router over TCP, as the
run's credentials and ACL already authenticate them (:mod:`bus.access`).
"""

from __future__ import annotations

import base64
import datetime
import ipaddress
from collections.abc import Sequence
from typing import Any

import msgspec

#: Days a run's certificates are valid (a run longer than that needs a new authority).
VALID_DAYS = 7


class Identity(msgspec.Struct, frozen=True):
    """A router's certificate and private key (PEM) and its run's authority's certificate."""

    certificate: str
    private_key: str
    authority: str

    def __repr__(self) -> str:  # an Identity in a traceback or log must not show its key
        return f"Identity(certificate of {len(self.certificate)} chars)"

    __str__ = __repr__


class Authority:
    """The certificate authority of run ``run``: EC P-256, self-signed, in memory only."""

    def __init__(self, run: str) -> None:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import NameOID

        self.run = run
        self._key = ec.generate_private_key(ec.SECP256R1())
        name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"beaconswarm run {run} CA")])
        now = datetime.datetime.now(datetime.timezone.utc)
        self._name = name
        self._certificate = (
            x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(self._key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False, key_cert_sign=True, crl_sign=True,
                                         encipher_only=False, decipher_only=False), critical=True)
            .sign(self._key, hashes.SHA256())
        )

    @property
    def certificate(self) -> str:
        """The authority's certificate (PEM): what every router of the run trusts."""
        from cryptography.hazmat.primitives import serialization

        return self._certificate.public_bytes(serialization.Encoding.PEM).decode()

    def issue(self, name: str, addresses: Sequence[str]) -> Identity:
        """A certificate for router ``name`` reached at ``addresses`` (IP addresses or DNS names),
        for both sides of a link (server and client authentication)."""
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

        if not addresses:
            raise ValueError(f"router {name}: a certificate needs at least one address")
        key = ec.generate_private_key(ec.SECP256R1())
        now = datetime.datetime.now(datetime.timezone.utc)
        certificate = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"{self.run}.{name}")]))
            .issuer_name(self._name).public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.SubjectAlternativeName([_alt_name(a) for a in addresses]), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .sign(self._key, hashes.SHA256())
        )
        private = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
        return Identity(certificate.public_bytes(serialization.Encoding.PEM).decode(), private.decode(), self.certificate)


def _alt_name(address: str) -> Any:
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(address))
    except ValueError:
        return x509.DNSName(address)


def zenoh_settings(identity: Identity) -> dict[str, Any]:
    """The ``transport/link/tls`` settings of a router holding ``identity``: it presents its
    certificate when it listens and when it connects, trusts only its run's authority, and
    requires the same of every TLS link (mutual TLS)."""

    def b64(pem: str) -> str:
        return base64.b64encode(pem.encode()).decode()

    return {
        "root_ca_certificate_base64": b64(identity.authority),
        "listen_certificate_base64": b64(identity.certificate),
        "listen_private_key_base64": b64(identity.private_key),
        "connect_certificate_base64": b64(identity.certificate),
        "connect_private_key_base64": b64(identity.private_key),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }
