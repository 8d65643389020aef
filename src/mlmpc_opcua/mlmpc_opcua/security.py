"""The server's security as a site sets it: signed and encrypted endpoints only, users by
password with a role each (anonymous refused), the role checked on every write and call,
and MV_Request writes handed to their unit (which refuses a passed sample)."""
from __future__ import annotations

from pathlib import Path

from asyncua import ua
from asyncua.crypto.permission_rules import SimpleRoleRuleset, User, UserRole
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from asyncua.server.address_space import AttributeService
from asyncua.ua.ua_binary import struct_from_binary

from mlmpc_opcua.roles import may_write
from mlmpc_opcua.users import Logins, read_users

POLICIES = [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
            ua.SecurityPolicyType.Aes256Sha256RsaPss_SignAndEncrypt]
WRITE = ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary)
CALL = ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary)


class SiteUsers:
    """asyncua's user manager over the secrets file: a user with the right password gets
    a session; anyone else (a wrong password, anonymous) none."""

    def __init__(self, path: Path):
        self.users = read_users(path)
        self.logins = Logins(self.users)

    def get_user(self, iserver, username=None, password=None, certificate=None):
        role = self.logins.role(username, password)
        return None if role is None else User(role=UserRole.User, name=username)

    def role(self, user) -> str | None:
        name = getattr(user, 'name', None)
        return self.users[name][0] if name in self.users else None


class SiteRuleset(SimpleRoleRuleset):
    """A write or a call is allowed only on the tags the session's role may write
    (roles.WRITES); a node that is no unit's tag is read-only to everyone."""

    def __init__(self, users: SiteUsers, tag_of: dict):
        super().__init__()
        self.users, self.tag_of = users, tag_of  # NodeId -> tag name

    def check_validity(self, user, action_type_id, body) -> bool:
        if not super().check_validity(user, action_type_id, body):
            return False
        role = self.users.role(user)
        # the request is still encoded here: decode a copy of it
        if action_type_id == WRITE:
            params = struct_from_binary(ua.WriteParameters, body.copy())
            targets = [w.NodeId for w in params.NodesToWrite]
        elif action_type_id == CALL:
            params = struct_from_binary(ua.CallParameters, body.copy())
            targets = [c.MethodId for c in params.MethodsToCall]
        else:
            return True
        return all(may_write(role, self.tag_of.get(n, '')) for n in targets)


class RequestService(AttributeService):
    """Writes of an MV_Request go to its unit first: a refusal answers with its code."""

    def __init__(self, aspace, requests: dict):
        super().__init__(aspace)
        self.requests = requests  # NodeId of MV_Request -> UnitRuntime

    async def write(self, params, user=User(role=UserRole.Admin)):
        results = []
        for wv in params.NodesToWrite:
            unit = self.requests.get(wv.NodeId)
            refusal = None
            if unit is not None and wv.AttributeId == ua.AttributeIds.Value:
                refusal = unit.request(wv.Value)
            if refusal is not None:
                results.append(refusal)
                continue
            one = ua.WriteParameters(NodesToWrite=[wv])
            results.extend(await super().write(one, user))
        return results


async def validator(trusted: Path, peer: str) -> CertificateValidator:
    """Trusts a peer certificate ('client' or 'server') signed by a CA in the folder
    `trusted` (the trust list)."""
    store = TrustStore([Path(trusted)], [])
    await store.load()
    role = CertificateValidatorOptions.PEER_CLIENT if peer == 'client' \
        else CertificateValidatorOptions.PEER_SERVER
    return CertificateValidator(CertificateValidatorOptions.TRUSTED_VALIDATION | role, store)
