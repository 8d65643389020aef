"""Who may do what on the screen: sessions with a CSRF token each, the rate limit of
failed logins, and the audit trail of commands (<out>/audit.jsonl). No web framework
here: app.py wires these to Starlette."""
from __future__ import annotations

import json
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Session:
    user: str
    role: str
    csrf: str
    expires: float


class Sessions:
    """Server-side sessions: the cookie holds only a random token."""

    def __init__(self, ttl_s: float = 8 * 3600.0):
        self.ttl_s = ttl_s
        self._by_token: dict[str, Session] = {}
        self._lock = threading.Lock()

    def open(self, user: str, role: str, now: float | None = None) -> tuple[str, Session]:
        now = time.time() if now is None else now
        token = secrets.token_urlsafe(32)
        s = Session(user, role, secrets.token_urlsafe(32), now + self.ttl_s)
        with self._lock:
            self._by_token[token] = s
        return token, s

    def get(self, token: str | None, now: float | None = None) -> Session | None:
        now = time.time() if now is None else now
        with self._lock:
            s = self._by_token.get(token or '')
            if s is not None and s.expires < now:
                del self._by_token[token]
                s = None
        return s

    def close(self, token: str | None) -> None:
        with self._lock:
            self._by_token.pop(token or '', None)


@dataclass
class LoginLimiter:
    """`max_failures` failed logins of a user inside `window_s` lock that user out for
    `lock_s` (also with the right password)."""
    max_failures: int = 5
    window_s: float = 60.0
    lock_s: float = 300.0
    _failures: dict = field(default_factory=dict)
    _locked_until: dict = field(default_factory=dict)

    def locked(self, user: str, now: float) -> float:
        """Seconds the user stays locked out (0: not locked)."""
        return max(self._locked_until.get(user, 0.0) - now, 0.0)

    def failed(self, user: str, now: float) -> None:
        q = self._failures.setdefault(user, deque())
        q.append(now)
        while q and q[0] < now - self.window_s:
            q.popleft()
        if len(q) >= self.max_failures:
            self._locked_until[user] = now + self.lock_s
            q.clear()

    def succeeded(self, user: str) -> None:
        self._failures.pop(user, None)


class AuditLog:
    """Every command and login attempt, accepted or refused, one JSON line each."""

    def __init__(self, path):
        self.path = Path(path) if path else None
        self._lock = threading.Lock()
        self.entries: list[dict] = []

    def write(self, **entry) -> dict:
        entry = {'time': time.time(), **entry}
        with self._lock:
            self.entries.append(entry)
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                with open(self.path, 'a') as fh:
                    fh.write(json.dumps(entry) + '\n')
        return entry

    def tail(self, n: int = 50) -> list[dict]:
        with self._lock:
            return self.entries[-n:]
