"""The gateway's side of OPC UA (no ROS): connect as a site's client (certificate and
user), find a unit's tags (by browse path, or a tag map), and say why a connection failed
in one line with the OPC UA status code."""
from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyAes256Sha256RsaPss, \
    SecurityPolicyBasic256Sha256

from mlmpc_opcua.security import validator
from mlmpc_core.answers import AnswerStatus
from mlmpc_opcua.tags import NAMESPACE_URI, PHASE_METHODS, TAGS, browse_path, load_map

POLICY_CLASSES = {'Basic256Sha256': SecurityPolicyBasic256Sha256,
                  'Aes256_Sha256_RsaPss': SecurityPolicyAes256Sha256RsaPss}


@dataclass(frozen=True)
class Credentials:
    certificate: Path | None  # None: security None (the insecure loopback)
    private_key: Path | None
    trusted: Path | None  # the trust list the server's certificate is checked against
    application_uri: str
    user: str = ''
    password_file: Path | None = None
    policy: str = 'Basic256Sha256'


def credentials(o) -> Credentials:
    """The gateway's credentials from the config's opcua section."""
    def path(p):
        return Path(p) if p else None
    secure = o.security == 'SignAndEncrypt'
    return Credentials(path(o.certificate) if secure else None,
                       path(o.private_key) if secure else None,
                       path(o.trusted) if secure else None, o.application_uri, o.user,
                       path(o.password_file), o.policy)


def status_name(exc: BaseException) -> str:
    """The OPC UA status code's name of a failure (the client's own failures by the code
    that names them), else the exception's kind."""
    code = getattr(exc, 'code', None)
    if isinstance(code, int):
        return ua.StatusCode(code).name
    if 'No matching endpoints' in str(exc):  # the server offers no such security
        return 'BadSecurityPolicyRejected'
    if isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        return 'BadTimeout'
    if isinstance(exc, OSError):
        return 'BadCommunicationError'
    return type(exc).__name__


def failure_line(endpoint: str, exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ''
    return f'OPC UA {endpoint}: {status_name(exc)}' + (f' ({text})' if text else '')


async def connect(endpoint: str, cred: Credentials, timeout: float = 4.0) -> Client:
    client = Client(endpoint, timeout=timeout)
    client.application_uri = cred.application_uri
    if cred.certificate is not None:
        await client.set_security(POLICY_CLASSES[cred.policy], str(cred.certificate),
                                  str(cred.private_key))
        if cred.trusted is not None:
            client.certificate_validator = await validator(cred.trusted, 'server')
    if cred.user:
        client.set_user(cred.user)
        client.set_password(Path(cred.password_file).read_text().strip()
                            if cred.password_file else '')
    await client.connect()
    return client


async def resolve(client: Client, unit: int, map_file: Path | None) -> dict:
    """tag -> Node of `unit`; of the phase methods those the unit has."""
    if map_file is not None:
        nodes = {tag: client.get_node(nid) for tag, nid in load_map(map_file, unit).items()}
        ns = nodes['Unit'].nodeid.NamespaceIndex
    else:
        ns = await client.get_namespace_index(NAMESPACE_URI)
        unit_node = await client.nodes.objects.get_child([f'{ns}:{n}'
                                                          for n in browse_path(unit)])
        nodes = {'Unit': unit_node}
        for tag in TAGS:
            nodes[tag] = await unit_node.get_child(f'{ns}:{tag}')
    for name in PHASE_METHODS:
        if name not in nodes:  # by browse name on the unit's object, if it has one
            try:
                nodes[name] = await nodes['Unit'].get_child(f'{ns}:{name}')
            except ua.UaStatusCodeError:
                pass
    return nodes


# the status codes of a refusal that may pass: the server not reached now, a batch still
# in progress there; every other Bad code is a refusal for good
NOT_NOW = frozenset({'BadNotConnected', 'BadTimeout', 'BadCommunicationError',
                     'BadServerNotConnected', 'BadConnectionClosed', 'BadSessionClosed',
                     'BadSessionIdInvalid', 'BadSecureChannelClosed', 'BadServerTooBusy',
                     'BadTransactionPending'})


def refused_because(code: str, reason: str) -> str:
    """An answer's reason for a Bad status code and the server's reason (if it gave one)."""
    return f'{code}: {reason}' if reason else code


def answer_status(code: str) -> AnswerStatus:
    """The graph's answer status of an OPC UA status code's name."""
    if code == 'Good':
        return AnswerStatus.ACCEPTED
    return AnswerStatus.RETRY_LATER if code in NOT_NOW else AnswerStatus.REFUSED


def refusal(o) -> str:
    """Why the plant server of the opcua section cannot be used (one line with the status
    code), or '': checked before a campaign writes anything."""
    async def attempt():
        client = await connect(o.endpoint, credentials(o), o.connect_timeout_s)
        try:
            await resolve(client, o.unit, Path(o.map) if o.map else None)
        finally:
            await client.disconnect()
    try:
        asyncio.run(attempt())
    except Exception as exc:  # noqa: BLE001  (each failure is said by its status code)
        return failure_line(o.endpoint, exc)
    return ''
