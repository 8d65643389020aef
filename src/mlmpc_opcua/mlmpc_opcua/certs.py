"""A site's certificates in one command: a CA, the plant server's certificate and each
client's, all signed by the CA, and the trust list both sides load (the CA).

    <out>/ca/ca.pem, ca.key.pem             the site CA (keep its key off the hosts)
    <out>/server/server.pem, server.key.pem the plant server (URI urn:mlmpc:plant-server)
    <out>/clients/<name>.pem, <name>.key.pem each client (URI urn:mlmpc:client:<name>)
    <out>/trusted/ca.pem                    the trust list: certificates signed by it pass
    <out>/crl/ca.crl.der                    the CA's revocation list (empty), which
                                            stacks that check revocation ask for
Keys are written mode 0600."""
from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import socket
import sys
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

SERVER_URI = 'urn:mlmpc:plant-server'
VALID_DAYS = 825


def client_uri(name: str) -> str:
    return f'urn:mlmpc:client:{name}'


def _key() -> rsa.RSAPrivateKey:
    return rsa.generate_private_key(public_exponent=65537, key_size=2048)


def _write_key(path: Path, key) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'wb') as fh:
        fh.write(key.private_bytes(serialization.Encoding.PEM,
                                   serialization.PrivateFormat.TraditionalOpenSSL,
                                   serialization.NoEncryption()))


def _write_cert(path: Path, cert: x509.Certificate) -> None:
    path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))


def _builder(subject: str, issuer: x509.Name, public_key) -> x509.CertificateBuilder:
    now = dt.datetime.now(dt.timezone.utc)
    return (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)]))
            .issuer_name(issuer).public_key(public_key)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=VALID_DAYS)))


def make_ca(out: Path, name: str = 'mlmpc site CA'):
    key = _key()
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    cert = (_builder(name, subject, key.public_key())
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(False, False, False, False, False, True, True, False,
                                         False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .sign(key, hashes.SHA256()))
    (out / 'ca').mkdir(parents=True, exist_ok=True)
    (out / 'trusted').mkdir(parents=True, exist_ok=True)
    _write_key(out / 'ca' / 'ca.key.pem', key)
    _write_cert(out / 'ca' / 'ca.pem', cert)
    _write_cert(out / 'trusted' / 'ca.pem', cert)
    write_crl(out, cert, key)
    return cert, key


def write_crl(out: Path, ca_cert: x509.Certificate, ca_key, revoked=()) -> Path:
    """The CA's revocation list (DER): `revoked` serial numbers."""
    now = dt.datetime.now(dt.timezone.utc)
    builder = (x509.CertificateRevocationListBuilder().issuer_name(ca_cert.subject)
               .last_update(now - dt.timedelta(minutes=5))
               .next_update(now + dt.timedelta(days=VALID_DAYS)))
    for serial in revoked:
        builder = builder.add_revoked_certificate(
            x509.RevokedCertificateBuilder().serial_number(serial).revocation_date(now)
            .build())
    (out / 'crl').mkdir(parents=True, exist_ok=True)
    path = out / 'crl' / 'ca.crl.der'
    path.write_bytes(builder.sign(ca_key, hashes.SHA256()).public_bytes(
        serialization.Encoding.DER))
    return path


def make_leaf(path_stem: Path, common_name: str, uri: str, hosts: list[str], server: bool,
              ca_cert: x509.Certificate, ca_key) -> Path:
    """An application instance certificate (OPC UA Part 6: URI in the SAN, the key
    usages the stacks check) signed by the CA; returns the certificate's path."""
    key = _key()
    names: list = [x509.UniformResourceIdentifier(uri)]
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    usage = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH] if server \
        else [ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = (_builder(common_name, ca_cert.subject, key.public_key())
            .add_extension(x509.SubjectAlternativeName(names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(True, True, True, True, False, False, False, False,
                                         False), critical=True)
            .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(
                ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
    path_stem.parent.mkdir(parents=True, exist_ok=True)
    _write_key(path_stem.with_name(path_stem.name + '.key.pem'), key)
    cert_path = path_stem.with_name(path_stem.name + '.pem')
    _write_cert(cert_path, cert)
    return cert_path


def make_site(out: Path, server_hosts: list[str], clients: list[str]) -> None:
    out = Path(out)
    ca_cert, ca_key = make_ca(out)
    make_leaf(out / 'server' / 'server', 'mlmpc plant server', SERVER_URI, server_hosts,
              True, ca_cert, ca_key)
    for name in clients:
        make_leaf(out / 'clients' / name, f'mlmpc client {name}', client_uri(name),
                  ['localhost'], False, ca_cert, ca_key)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='mlmpc-opcua-certs', description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, help='folder of the site certificates')
    ap.add_argument('--server-host', action='append', default=[],
                    help="the server's host name or address (repeat; default localhost, "
                         '127.0.0.1 and this host)')
    ap.add_argument('--client', action='append', default=[],
                    help='a client to make a certificate for (repeat), e.g. gateway')
    args = ap.parse_args(argv)
    make_site(Path(args.out), args.server_host or ['localhost', '127.0.0.1',
                                                   socket.gethostname()],
              args.client or ['gateway'])
    print(f'{args.out}: CA, server and {len(args.client or ["gateway"])} client certificate(s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
