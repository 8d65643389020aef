"""The screen's HTTP server: stdlib `http.server` in a thread, bound to 127.0.0.1, GET only
(the page reads; nothing it can send changes the graph). No rclpy.

    /                     the page (web/index.html)
    /static/plotly.min.js plotly.js as the plotly Python package ships it (no CDN)
    /static/<file>        the page's own script and style (web/)
    /api/config           what does not change: sample times, reference, input bounds
    /api/state            HmiState.snapshot(): trend, progress, error_norm, model,
                          nodes, alarms, log, finished batches
    /api/batch/<N>        the tracking figure of finished batch N, from its MCAP
"""
from __future__ import annotations

import importlib.util
import json
import re
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

WEB = Path(__file__).resolve().parent / 'web'
STATIC_TYPES = {'.js': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8',
                '.html': 'text/html; charset=utf-8'}
_BATCH = re.compile(r'^/api/batch/(\d+)$')


def plotly_js() -> Path:
    """plotly.min.js inside the installed plotly package (found without importing it)."""
    spec = importlib.util.find_spec('plotly')
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError('the plotly package is not installed (requirements.lock)')
    path = Path(list(spec.submodule_search_locations)[0]) / 'package_data' / 'plotly.min.js'
    if not path.is_file():
        raise FileNotFoundError(f'{path}: not in the plotly package')
    return path


class HmiServer:
    """`HmiServer(state, logs, port).start()`; `.stop()` ends it. port 0: any free port
    (then `.port` tells which)."""

    def __init__(self, state, logs, port: int, host: str = '127.0.0.1', poll_ms: int = 500):
        self.state, self.logs = state, logs
        self.config = dict(state.static, poll_ms=int(poll_ms))
        self.plotly = plotly_js()
        handler = self._handler()
        self.httpd = ThreadingHTTPServer((host, int(port)), handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.thread = threading.Thread(target=self.httpd.serve_forever, name='hmi-http',
                                       kwargs={'poll_interval': 0.2}, daemon=True)

    def start(self) -> 'HmiServer':
        self.thread.start()
        return self

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=2.0)

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            server_version = 'mlmpc-hmi/0.1'

            def log_message(self, format, *args):  # noqa: A002  (quiet: no line per poll)
                pass

            def _send(self, code, body: bytes, ctype: str, cache: bool = False):
                self.send_response(code)
                self.send_header('Content-Type', ctype)
                self.send_header('Content-Length', str(len(body)))
                self.send_header('Cache-Control', 'max-age=3600' if cache else 'no-store')
                self.send_header('X-Content-Type-Options', 'nosniff')
                self.end_headers()
                self.wfile.write(body)

            def _json(self, doc, code=HTTPStatus.OK):
                self._send(code, json.dumps(doc, allow_nan=False, default=_jsonable).encode(),
                           'application/json')

            def do_GET(self):  # noqa: N802
                path = self.path.split('?', 1)[0]
                try:
                    if path in ('/', '/index.html'):
                        self._send(HTTPStatus.OK, (WEB / 'index.html').read_bytes(),
                                   STATIC_TYPES['.html'])
                    elif path == '/static/plotly.min.js':
                        self._send(HTTPStatus.OK, server.plotly.read_bytes(),
                                   STATIC_TYPES['.js'], cache=True)
                    elif path.startswith('/static/'):
                        name = path[len('/static/'):]
                        f = WEB / name
                        if '/' in name or f.suffix not in STATIC_TYPES or not f.is_file():
                            self._json({'error': f'no such file: {name}'}, HTTPStatus.NOT_FOUND)
                        else:
                            self._send(HTTPStatus.OK, f.read_bytes(), STATIC_TYPES[f.suffix])
                    elif path == '/api/config':
                        self._json(server.config)
                    elif path == '/api/state':
                        self._json(server.state.snapshot())
                    elif (m := _BATCH.match(path)):
                        try:
                            self._json(server.logs.figure(int(m.group(1))))
                        except KeyError as exc:
                            self._json({'error': str(exc.args[0])}, HTTPStatus.NOT_FOUND)
                        except ValueError as exc:
                            self._json({'error': str(exc)}, HTTPStatus.UNPROCESSABLE_ENTITY)
                    elif path == '/healthz':
                        self._send(HTTPStatus.OK, b'ok\n', 'text/plain')
                    else:
                        self._json({'error': f'no such page: {path}'}, HTTPStatus.NOT_FOUND)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the browser went away mid-answer

            def _read_only(self):
                self._json({'error': 'the operator screen is read-only'},
                           HTTPStatus.METHOD_NOT_ALLOWED)

            do_POST = do_PUT = do_DELETE = do_PATCH = _read_only  # noqa: N815

        return Handler


def _jsonable(v):
    try:
        import numpy as np
        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:
        pass
    if isinstance(v, tuple):
        return list(v)
    raise TypeError(f'not JSON: {type(v).__name__}')
