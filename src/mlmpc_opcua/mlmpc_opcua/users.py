"""The plant server's users: hashed passwords (scrypt, a salt each) and roles, in a
secrets file of mode 0600 that is never part of a config. One line per user:
`name:role:salt_hex:hash_hex`."""
from __future__ import annotations

import argparse
import getpass
import hashlib
import hmac
import os
import stat
import sys
from pathlib import Path

from mlmpc_opcua.roles import ROLES

SCRYPT = {'n': 2 ** 14, 'r': 8, 'p': 1}


def _hash(password: str, salt: bytes) -> bytes:
    return hashlib.scrypt(password.encode(), salt=salt, dklen=32, **SCRYPT)


def read_users(path: Path) -> dict[str, tuple[str, bytes, bytes]]:
    """name -> (role, salt, hash). Refuses a file others can read."""
    path = Path(path)
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise PermissionError(f'{path}: mode {mode:o}; a secrets file must be 0600')
    users = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.startswith('#'):
            continue
        try:
            name, role, salt, digest = line.split(':')
        except ValueError:
            raise ValueError(f'{path}:{n}: expected name:role:salt:hash') from None
        if role not in ROLES:
            raise ValueError(f'{path}:{n}: role {role!r} is not one of {", ".join(ROLES)}')
        users[name] = (role, bytes.fromhex(salt), bytes.fromhex(digest))
    return users


def add_user(path: Path, name: str, role: str, password: str) -> None:
    """Add or replace `name` in the secrets file (created 0600)."""
    if role not in ROLES or ':' in name or not name:
        raise ValueError(f'bad user {name!r} or role {role!r} (roles: {", ".join(ROLES)})')
    path = Path(path)
    users = read_users(path) if path.exists() else {}
    salt = os.urandom(16)
    users[name] = (role, salt, _hash(password, salt))
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.fchmod(fd, 0o600)
    with os.fdopen(fd, 'w') as fh:
        for user, (r, s, h) in users.items():
            fh.write(f'{user}:{r}:{s.hex()}:{h.hex()}\n')


def check_password(users: dict, name: str | None, password: str | None) -> str | None:
    """The user's role, or None (unknown user, wrong password, anonymous)."""
    if not name or password is None or name not in users:
        return None
    role, salt, digest = users[name]
    return role if hmac.compare_digest(_hash(password, salt), digest) else None


class Logins:
    """check_password with its successes remembered, so a user's next login with the same
    password costs one HMAC instead of a scrypt: the server checks logins on its one
    loop, and a scrypt (deliberately slow, against guessing) there stalls every unit's
    sampling; a fleet's gateways share a login. A wrong password is never remembered,
    so each guess still costs a scrypt. What is kept is an HMAC under a key of this
    process only, never the password."""

    def __init__(self, users: dict):
        self.users = users
        self._key = os.urandom(32)
        self._passed: dict[str, bytes] = {}  # name -> HMAC of the password that passed

    def role(self, name: str | None, password: str | None) -> str | None:
        if not name or password is None or name not in self.users:
            return None
        mac = hmac.new(self._key, password.encode(), 'sha256').digest()
        if hmac.compare_digest(self._passed.get(name, b''), mac):
            return self.users[name][0]
        role = check_password(self.users, name, password)
        if role is not None:
            self._passed[name] = mac
        return role


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='mlmpc-opcua-users',
                                 description="add a user to the plant server's secrets file")
    ap.add_argument('--file', required=True, help='the secrets file (created mode 0600)')
    ap.add_argument('--user', required=True)
    ap.add_argument('--role', required=True, choices=ROLES)
    ap.add_argument('--password-file', help='read the password from this file (else prompt)')
    args = ap.parse_args(argv)
    password = (Path(args.password_file).read_text().strip() if args.password_file
                else getpass.getpass(f'password for {args.user}: '))
    add_user(Path(args.file), args.user, args.role, password)
    print(f'{args.file}: {args.user} ({args.role})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
