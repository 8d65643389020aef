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
        h = hmac.new(self.key, f'{type(msg).__module__}.{type(msg).__name__}'.encode(),
                     hashlib.sha256)
        for name in msg.get_fields_and_field_types():
            if name != 'mac':
                _encode(h, getattr(msg, name))
        return h.hexdigest()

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


def _encode(h, value) -> None:
    """Feed one field to the HMAC, type-tagged and length-prefixed so no two different
    messages encode alike."""
    if isinstance(value, bool):
        h.update(b'?1' if value else b'?0')
    elif isinstance(value, int):
        h.update(b'i' + str(value).encode() + b';')
    elif isinstance(value, float):
        h.update(b'd' + struct.pack('<d', value))
    elif isinstance(value, str):
        data = value.encode('utf-8')
        h.update(b's' + struct.pack('<Q', len(data)) + data)
    elif isinstance(value, (bytes, bytearray)):
        h.update(b'b' + struct.pack('<Q', len(value)) + bytes(value))
    elif isinstance(value, array.array):
        h.update(b'a' + value.typecode.encode() + struct.pack('<Q', len(value))
                 + value.tobytes())
    elif isinstance(value, np.ndarray):
        h.update(b'n' + value.dtype.str.encode() + struct.pack('<Q', value.size)
                 + np.ascontiguousarray(value).tobytes())
    elif isinstance(value, (list, tuple)):
        h.update(b'l' + struct.pack('<Q', len(value)))
        for item in value:
            _encode(h, item)
    elif hasattr(value, 'get_fields_and_field_types'):  # a nested message
        h.update(b'm')
        for name in value.get_fields_and_field_types():
            _encode(h, getattr(value, name))
    else:
        raise TypeError(f'cannot sign a field of type {type(value).__name__}')
