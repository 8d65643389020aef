"""The screen's web application on Starlette (served by uvicorn, server.py).

Read, as before (no login needed):
    /  /static/...  /api/config  /api/state  /api/batch/<N>  /healthz
Operator control (a session cookie, HttpOnly and SameSite=Strict; a CSRF token in the
X-CSRF-Token header of every POST):
    GET  /api/session   who is logged in, their CSRF token, the unit's phase and the
                        commands the page may offer
    POST /api/login     {"user", "password"}; 5 failures a minute lock the user out
    POST /api/logout
    POST /api/command   {"command"}: to the plant through /plant/command (the
                        `commander`), never around it; accepted or refused, audited
    GET  /api/audit     the audit trail (logged-in users)
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, PlainTextResponse, Response
from starlette.routing import Route

from mlmpc_core.phase import COMMANDS, Command, State

from .access import AuditLog, LoginLimiter, Sessions
from .users import check_password, load_users

WEB = Path(__file__).resolve().parent / 'web'
STATIC_TYPES = {'.js': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8',
                '.html': 'text/html; charset=utf-8'}
COOKIE = 'mlmpc_session'
# what an operator may send from the screen; START and RESET are the batch engine's
OPERATOR_COMMANDS = (Command.HOLD, Command.RESTART, Command.STOP, Command.ABORT)


def offered(phase: str, role: str) -> list[str]:
    """The buttons enabled for `role` in `phase`: HOLD only while RUNNING, and so on."""
    try:
        allowed = COMMANDS[State(phase)]
    except ValueError:
        return []
    return [c.value for c in OPERATOR_COMMANDS if c in allowed] if role == 'operator' else []


def _json(doc, code: int = 200) -> Response:
    return Response(json.dumps(doc, allow_nan=False, default=_jsonable).encode(),
                    status_code=code, media_type='application/json',
                    headers={'Cache-Control': 'no-store', 'X-Content-Type-Options': 'nosniff'})


def make_app(state, logs, config: dict, plotly: Path, users_file=None, commander=None,
             audit: AuditLog | None = None, unit: str = '', secure: bool = False,
             limiter: LoginLimiter | None = None) -> Starlette:
    """commander(command, user) -> dict(status, state_before, state, reason) or None."""
    sessions = Sessions()
    limiter = limiter or LoginLimiter()
    audit = audit or AuditLog(None)

    def current_phase() -> str:  # as the plant last reported it (answers, PHASE events)
        return state.phase

    def session_of(request: Request):
        return sessions.get(request.cookies.get(COOKIE))

    def static(request: Request):
        name = request.path_params['name']
        if name == 'plotly.min.js':
            return FileResponse(plotly, media_type=STATIC_TYPES['.js'],
                                headers={'Cache-Control': 'max-age=3600'})
        f = WEB / name
        if '/' in name or '\\' in name or f.suffix not in STATIC_TYPES or not f.is_file():
            return _json({'error': f'no such file: {name}'}, 404)
        return Response(f.read_bytes(), media_type=STATIC_TYPES[f.suffix],
                        headers={'Cache-Control': 'no-store'})

    def index(request: Request):
        return Response((WEB / 'index.html').read_bytes(), media_type=STATIC_TYPES['.html'],
                        headers={'Cache-Control': 'no-store'})

    def batch(request: Request):
        try:
            return _json(logs.figure(int(request.path_params['n'])))
        except KeyError as exc:
            return _json({'error': str(exc.args[0])}, 404)
        except ValueError as exc:
            return _json({'error': str(exc)}, 422)

    def session_doc(s) -> dict:
        p = current_phase()
        return {'user': s.user if s else None, 'role': s.role if s else None,
                'csrf': s.csrf if s else None, 'unit': unit or 'plant', 'phase': p,
                'offered': offered(p, s.role) if s else []}

    async def login(request: Request):
        try:
            body = await request.json()
            user, password = str(body['user']), str(body['password'])
        except (ValueError, KeyError, TypeError):
            return _json({'error': 'send {"user", "password"}'}, 400)
        now = time.time()
        wait = limiter.locked(user, now)
        role = None if wait else check_password(load_users(users_file) if users_file
                                                 else {}, user, password)
        if role is None:
            reason = (f'locked out for {wait:.0f} s after repeated failures' if wait
                      else 'wrong user or password')
            if not wait:
                limiter.failed(user, now)
            audit.write(user=user, unit=unit or 'plant', command='LOGIN', status='REFUSED',
                        reason=reason)
            return _json({'error': reason}, 429 if wait else 401)
        limiter.succeeded(user)
        token, s = sessions.open(user, role)
        audit.write(user=user, unit=unit or 'plant', command='LOGIN', status='ACCEPTED',
                    reason='')
        res = _json(session_doc(s))
        res.set_cookie(COOKIE, token, httponly=True, samesite='strict', secure=secure,
                       path='/', max_age=int(sessions.ttl_s))
        return res

    def _refuse(user, command, reason, code):
        p = current_phase()
        entry = audit.write(user=user, unit=unit or 'plant', command=command, status='REFUSED',
                            state_before=p, state_after=p, reason=reason)
        return _json({'error': reason, 'audit': entry}, code)

    async def command(request: Request):
        s = session_of(request)
        try:
            body = await request.json()
            cmd = str(body.get('command', '')).upper()
        except (ValueError, AttributeError):
            body, cmd = None, ''
        if s is None:
            return _refuse(None, cmd, 'no session: log in first', 401)
        if request.headers.get('x-csrf-token') != s.csrf:
            return _refuse(s.user, cmd, 'missing or wrong CSRF token', 403)
        if s.role != 'operator':
            return _refuse(s.user, cmd, f'the {s.role} role sends no commands', 403)
        if cmd not in {c.value for c in OPERATOR_COMMANDS}:
            return _refuse(s.user, cmd, f'{cmd!r} is not an operator command', 400)
        if commander is None:
            return _refuse(s.user, cmd, 'no plant to command (the screen runs alone)', 503)
        res = await run_in_threadpool(commander, cmd, s.user)
        if res is None:
            return _refuse(s.user, cmd, 'no answer from the plant', 504)
        if res['state']:
            state.on_phase({'after': res['state']})
        entry = audit.write(user=s.user, unit=unit or 'plant', command=cmd,
                            status=res['status'], state_before=res['state_before'],
                            state_after=res['state'], reason=res['reason'])
        return _json({**session_doc(s), 'audit': entry},
                     200 if res['status'] == 'ACCEPTED' else 409)

    async def logout(request: Request):
        s = session_of(request)
        if s is not None and request.headers.get('x-csrf-token') != s.csrf:
            return _json({'error': 'missing or wrong CSRF token'}, 403)
        sessions.close(request.cookies.get(COOKIE))
        res = _json({'user': None})
        res.delete_cookie(COOKIE, path='/', httponly=True, samesite='strict', secure=secure)
        return res

    def trail(request: Request):
        if session_of(request) is None:
            return _json({'error': 'no session: log in first'}, 401)
        return _json({'entries': audit.tail(100)})

    routes = [
        Route('/', index), Route('/index.html', index),
        Route('/static/{name:path}', static),
        Route('/api/config', lambda r: _json(config)),
        Route('/api/state', lambda r: _json(state.snapshot())),
        Route('/api/batch/{n:int}', batch),
        Route('/api/session', lambda r: _json(session_doc(session_of(r)))),
        Route('/api/login', login, methods=['POST']),
        Route('/api/logout', logout, methods=['POST']),
        Route('/api/command', command, methods=['POST']),
        Route('/api/audit', trail),
        Route('/healthz', lambda r: PlainTextResponse('ok\n')),
    ]
    return Starlette(routes=routes)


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
