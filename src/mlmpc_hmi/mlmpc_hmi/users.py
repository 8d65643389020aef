"""The screen's users file: one JSON object {name: {role, salt, hash, n, r, p}}, each
password hashed with salted scrypt (hashlib, a slow memory-hard hash), mode 0600.

Roles: `viewer` (reads the screen) and `operator` (also sends phase commands)."""
from __future__ import annotations

import hashlib
import hmac
import json
import re
import secrets
import stat
from pathlib import Path

from mlmpc_core.atomic import write_json

ROLES = ('viewer', 'operator')
# scrypt cost: 2^14 x 8 x 1 takes 16 MB and ~50 ms a try (RFC 7914's interactive setting)
SCRYPT = {'n': 2 ** 14, 'r': 8, 'p': 1}
_NAME = re.compile(r'^[A-Za-z0-9_.-]{1,64}$')


class UsersError(ValueError):
    """A users file or user that cannot be used; the message says why."""


def _hash(password: str, salt: bytes, n: int, r: int, p: int) -> bytes:
    return hashlib.scrypt(password.encode('utf-8'), salt=salt, n=n, r=r, p=p,
                          maxmem=64 * 1024 * 1024, dklen=32)


def load_users(path) -> dict:
    path = Path(path)
    try:
        mode = path.stat().st_mode
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise UsersError(f'{path}: cannot read the users file ({exc})') from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise UsersError(f'{path}: the users file must be private (mode 0600), is '
                         f'{stat.S_IMODE(mode):04o}')
    if not isinstance(doc, dict):
        raise UsersError(f'{path}: not a JSON object of users')
    return doc


def add_user(path, name: str, role: str, password: str) -> None:
    """Add or replace `name`; the file is written 0600, atomically."""
    if not _NAME.match(name):
        raise UsersError(f'{name!r}: a user name is 1-64 of A-Z a-z 0-9 _ . -')
    if role not in ROLES:
        raise UsersError(f'{role!r}: the role is one of {", ".join(ROLES)}')
    if len(password) < 8:
        raise UsersError('the password needs at least 8 characters')
    path = Path(path)
    users = load_users(path)
    salt = secrets.token_bytes(16)
    users[name] = {'role': role, 'salt': salt.hex(),
                   'hash': _hash(password, salt, **SCRYPT).hex(), **SCRYPT}
    write_json(path, users)  # atomic, and 0600: the temporary file is made so


def check_password(users: dict, name: str, password: str) -> str | None:
    """The user's role if the password is theirs, else None (an unknown user costs the
    same hash, so the answer's time does not tell which names exist)."""
    u = users.get(name)
    if not isinstance(u, dict):
        _hash(password, b'\0' * 16, **SCRYPT)
        return None
    try:
        got = _hash(password, bytes.fromhex(u['salt']), int(u['n']), int(u['r']), int(u['p']))
        ok = hmac.compare_digest(got, bytes.fromhex(u['hash']))
    except (KeyError, ValueError, TypeError):
        return None
    return u.get('role') if ok and u.get('role') in ROLES else None
