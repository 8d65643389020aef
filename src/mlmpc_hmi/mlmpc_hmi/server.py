"""The screen's HTTP server: the Starlette app (app.py) on uvicorn, in a thread. No rclpy.

Bound to 127.0.0.1 by default; any other address only with TLS (a cert and key file),
since the page then carries passwords and session cookies over a network.
"""
from __future__ import annotations

import asyncio
import importlib.util
import ipaddress
import socket
import threading
import time
from pathlib import Path

import uvicorn

from .app import make_app


class ServerError(ValueError):
    """A bind address or TLS setting that cannot be served; the message says why."""


def plotly_js() -> Path:
    """plotly.min.js inside the installed plotly package (found without importing it)."""
    spec = importlib.util.find_spec('plotly')
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError('the plotly package is not installed (requirements.lock)')
    path = Path(list(spec.submodule_search_locations)[0]) / 'package_data' / 'plotly.min.js'
    if not path.is_file():
        raise FileNotFoundError(f'{path}: not in the plotly package')
    return path


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == 'localhost'


class HmiServer:
    """`HmiServer(state, logs, port).start()`; `.stop()` ends it. port 0: any free port
    (then `.port` tells which). users_file / commander / audit: the operator's login and
    commands (app.py); without a users file nobody logs in and the page only reads."""

    def __init__(self, state, logs, port: int, host: str = '127.0.0.1', poll_ms: int = 500,
                 users_file=None, commander=None, audit=None, unit: str = '',
                 tls: tuple | None = None):
        if not _loopback(host) and not tls:
            raise ServerError(f'{host}: serving beyond 127.0.0.1 needs TLS (a cert and a key '
                              'file)')
        for f in tls or ():
            if not Path(f).is_file():
                raise ServerError(f'{f}: no such TLS file')
        self.state, self.logs, self.host = state, logs, host
        self.config = dict(state.static, poll_ms=int(poll_ms))
        self.app = make_app(state, logs, self.config, plotly_js(), users_file, commander,
                            audit, unit, secure=bool(tls))
        # the socket is bound here, so a taken port fails the constructor (OSError)
        family = socket.AF_INET6 if ':' in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, int(port)))
        self.port = self.sock.getsockname()[1]
        config = uvicorn.Config(self.app, log_level='warning', access_log=False,
                                lifespan='off', ssl_certfile=tls[0] if tls else None,
                                ssl_keyfile=tls[1] if tls else None)
        self.server = uvicorn.Server(config)
        self.scheme = 'https' if tls else 'http'
        self.thread = threading.Thread(target=self._serve, name='hmi-http', daemon=True)

    def _serve(self) -> None:
        asyncio.run(self.server.serve(sockets=[self.sock]))

    def start(self) -> 'HmiServer':
        self.thread.start()
        deadline = time.monotonic() + 10.0
        while not self.server.started and self.thread.is_alive() \
                and time.monotonic() < deadline:
            time.sleep(0.01)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=5.0)
        self.sock.close()
