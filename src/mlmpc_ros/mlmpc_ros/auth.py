"""Application-level authentication of the graph's commands and samples.

The Fast DDS of the PyPI wheels has no security plugins, so SROS2 (DDS authentication,
access control, encryption) is not available. Instead every message or request that can
change a node's state carries `campaign` and `mac`: HMAC-SHA256, keyed with the campaign's
secret, over the type name and a canonical encoding of every other field. (Not the CDR
bytes: rosidl leaves alignment padding uninitialised, so the same message serialises to
different bytes.) The fields hold the campaign id, batch, attempt and sample, so a captured message is only valid for
the exact (campaign, batch, attempt, sample) it was made for, and the sequence checks of
each node (mlmpc_core.sequence) drop a copy of it played back later.

The key is a file of mode 0600 (the launcher makes one per campaign in the run folder);
a node without a key (a passive learner fed by a replay) checks nothing. docs/RELIABILITY.md
says how SROS2 replaces this where the middleware has it.
"""
from __future__ import annotations

import array
import hashlib
import hmac
import os
import secrets
import stat
import struct
from pathlib import Path

import numpy as np

KEY_FILE = 'campaign.key'


class AuthError(ValueError):
    """A key file that cannot be used; the message names the file and the problem."""


def create_key_file(path) -> Path:
    """A new random 256-bit key, written hex-encoded to `path` with mode 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'w') as fh:
        fh.write(secrets.token_hex(32) + '\n')
    os.chmod(path, 0o600)
    return path


def load_key(path) -> bytes:
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_text().strip()
    except OSError as exc:
        raise AuthError(f'{path}: cannot read the campaign key ({exc})') from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise AuthError(f'{path}: the campaign key must be private (mode 0600), '
                        f'is {stat.S_IMODE(mode):04o}')
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise AuthError(f'{path}: not a hex-encoded key') from None
    if len(key) < 16:
        raise AuthError(f'{path}: key too short ({len(key)} bytes, need >= 16)')
    return key


class CampaignAuth:
    """Signs what a node sends and checks what it receives, for one campaign.

    key None: nothing is checked and nothing signed beyond the campaign id (passive use)."""

    def __init__(self, campaign: str, key: bytes | None):
        self.campaign = campaign
        self.key = key

    @classmethod
    def from_files(cls, campaign: str, key_file: str) -> 'CampaignAuth':
        return cls(campaign, load_key(key_file) if key_file else None)

    @property
    def enabled(self) -> bool:
        return self.key is not None

    def _digest(self, msg) -> str:
        # One HMAC over the type name and the fields' encodings, joined: the same bytes,
        # so the same digest, as feeding them one by one.
        cls = type(msg)
        layout = _LAYOUTS.get(cls)
        if layout is None:
            layout = _LAYOUTS[cls] = (
                f'{cls.__module__}.{cls.__name__}'.encode(),
                tuple(n for n in cls.get_fields_and_field_types() if n != 'mac'))
        parts = [layout[0]]
        for name in layout[1]:
            _encode(parts, getattr(msg, name))
        return hmac.digest(self.key, b''.join(parts), hashlib.sha256).hex()

    def sign(self, msg):
        """Set msg.campaign and msg.mac; returns msg."""
        msg.campaign = self.campaign
        if self.key is not None:
            msg.mac = self._digest(msg)
        return msg

    def rejection(self, msg) -> str:
        """Why msg is not from this campaign's nodes, or '' if it is."""
        if self.campaign and msg.campaign != self.campaign:
            return f'campaign {msg.campaign!r}, not {self.campaign!r}'
        if self.key is None:
            return ''
        if not msg.mac:
            return 'unsigned'
        if not hmac.compare_digest(msg.mac, self._digest(msg)):
            return 'bad signature'
        return ''


# message class -> (type name as signed, its fields but mac, in order)
_LAYOUTS: dict = {}
# nested message class -> its fields, in order
_FIELDS: dict = {}
_PACK_Q = struct.Struct('<Q').pack
_PACK_D = struct.Struct('<d').pack


def _encode(parts: list, value) -> None:
    """Append one field's encoding to `parts`, type-tagged and length-prefixed so no two
    different messages encode alike."""
    t = type(value)  # the exact types first (what rosidl's fields hold), in one lookup
    if t is float:
        parts.append(b'd' + _PACK_D(value))
    elif t is int:
        parts.append(b'i' + str(value).encode() + b';')
    elif t is str:
        data = value.encode('utf-8')
        parts.append(b's' + _PACK_Q(len(data)) + data)
    elif t is array.array:
        parts.append(b'a' + value.typecode.encode() + _PACK_Q(len(value)) + value.tobytes())
    elif t is bool:
        parts.append(b'?1' if value else b'?0')
    else:
        _encode_other(parts, value)


def _encode_other(parts: list, value) -> None:
    if isinstance(value, bool):
        parts.append(b'?1' if value else b'?0')
    elif isinstance(value, int):
        parts.append(b'i' + str(value).encode() + b';')
    elif isinstance(value, float):
        parts.append(b'd' + _PACK_D(value))
    elif isinstance(value, str):
        data = value.encode('utf-8')
        parts.append(b's' + _PACK_Q(len(data)) + data)
    elif isinstance(value, (bytes, bytearray)):
        parts.append(b'b' + _PACK_Q(len(value)) + bytes(value))
    elif isinstance(value, array.array):
        parts.append(b'a' + value.typecode.encode() + _PACK_Q(len(value)) + value.tobytes())
    elif isinstance(value, np.ndarray):
        parts.append(b'n' + value.dtype.str.encode() + _PACK_Q(value.size)
                     + np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (list, tuple)):
        parts.append(b'l' + _PACK_Q(len(value)))
        for item in value:
            _encode(parts, item)
    elif hasattr(value, 'get_fields_and_field_types'):  # a nested message
        cls = type(value)
        fields = _FIELDS.get(cls)
        if fields is None:
            fields = _FIELDS[cls] = tuple(cls.get_fields_and_field_types())
        parts.append(b'm')
        for name in fields:
            _encode(parts, getattr(value, name))
    else:
        raise TypeError(f'cannot sign a field of type {type(value).__name__}')
