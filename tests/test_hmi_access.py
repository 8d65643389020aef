"""The operator screen's login and commands without a graph (Starlette's TestClient): the
users file, sessions, CSRF, the login rate limit, the buttons per state, the audit."""
from __future__ import annotations

import json
import os
import stat

import pytest
from starlette.testclient import TestClient

from mlmpc_core.config import load_config
from mlmpc_hmi.access import AuditLog, LoginLimiter
from mlmpc_hmi.app import COOKIE, make_app, offered
from mlmpc_hmi.batch_logs import BatchLogs
from mlmpc_hmi.server import HmiServer, ServerError, plotly_js
from mlmpc_hmi.state import HmiState
from mlmpc_hmi.users import UsersError, add_user, check_password, load_users

PASSWORDS = {'olga': 'operator-pass', 'vic': 'viewer-pass'}


@pytest.fixture
def users_file(tmp_path):
    path = tmp_path / 'users.json'
    add_user(path, 'olga', 'operator', PASSWORDS['olga'])
    add_user(path, 'vic', 'viewer', PASSWORDS['vic'])
    return path


class FakePlant:
    """The plant's answers, by its phase table (mlmpc_core.phase)."""

    def __init__(self):
        from mlmpc_core.phase import PhaseMachine, Refusal, State
        self.m, self.Refusal = PhaseMachine(State.RUNNING), Refusal
        self.sent = []

    def __call__(self, command, user):
        self.sent.append((command, user))
        before = self.m.state.value
        out = self.m.command(command, user, 0, 0.0)
        if isinstance(out, self.Refusal):
            return {'status': 'REFUSED', 'state_before': before, 'state': before,
                    'reason': out.reason}
        self.m.done('plant', 0, 0.0)
        return {'status': 'ACCEPTED', 'state_before': before, 'state': self.m.state.value,
                'reason': ''}


def _client(tmp_path, users_file, plant, limiter=None):
    cfg = load_config(None, ['batches=2'])
    state = HmiState(cfg)
    audit = AuditLog(tmp_path / 'audit.jsonl')
    app = make_app(state, BatchLogs(tmp_path, cfg), dict(state.static, poll_ms=500),
                   plotly_js(), users_file, plant, audit, limiter=limiter)
    return TestClient(app), state, audit


def _login(client, user, password=None):
    return client.post('/api/login', json={'user': user,
                                           'password': password or PASSWORDS[user]})


def test_users_file_is_private_and_salted(users_file):
    assert stat.S_IMODE(os.stat(users_file).st_mode) == 0o600
    users = load_users(users_file)
    assert users['olga']['role'] == 'operator' and PASSWORDS['olga'] not in users_file.read_text()
    assert users['olga']['salt'] != users['vic']['salt']
    assert check_password(users, 'olga', PASSWORDS['olga']) == 'operator'
    assert check_password(users, 'olga', 'wrong-pass') is None
    assert check_password(users, 'nobody', 'whatever1') is None
    with pytest.raises(UsersError):
        add_user(users_file, 'x', 'admin', 'long-enough')
    os.chmod(users_file, 0o644)
    with pytest.raises(UsersError, match='0600'):
        load_users(users_file)


def test_buttons_follow_the_state():
    assert offered('RUNNING', 'operator') == ['HOLD', 'STOP', 'ABORT']
    assert offered('HELD', 'operator') == ['RESTART', 'STOP', 'ABORT']
    assert offered('COMPLETE', 'operator') == [] and offered('IDLE', 'operator') == []
    assert offered('RUNNING', 'viewer') == [] and offered('HELD', 'viewer') == []


def test_commands_are_refused_and_audited(tmp_path, users_file):
    plant = FakePlant()
    client, state, audit = _client(tmp_path, users_file, plant)
    # no session
    assert client.post('/api/command', json={'command': 'HOLD'}).status_code == 401
    # a viewer
    vic = _login(client, 'vic').json()
    assert vic['role'] == 'viewer' and vic['offered'] == []
    r = client.post('/api/command', json={'command': 'HOLD'},
                    headers={'X-CSRF-Token': vic['csrf']})
    assert r.status_code == 403
    client.post('/api/logout', headers={'X-CSRF-Token': vic['csrf']})
    # an operator: the cookie's flags, a POST without the CSRF token, then with it
    r = _login(client, 'olga')
    cookie = r.headers['set-cookie']
    assert f'{COOKIE}=' in cookie and 'HttpOnly' in cookie and 'SameSite=strict' in cookie
    olga = r.json()
    assert client.post('/api/command', json={'command': 'HOLD'}).status_code == 403
    r = client.post('/api/command', json={'command': 'HOLD'},
                    headers={'X-CSRF-Token': olga['csrf']})
    assert r.status_code == 200 and r.json()['phase'] == 'HELD'
    assert r.json()['offered'] == ['RESTART', 'STOP', 'ABORT']
    # a command the state does not allow: the plant refuses it, naming the state
    r = client.post('/api/command', json={'command': 'HOLD'},
                    headers={'X-CSRF-Token': olga['csrf']})
    assert r.status_code == 409 and 'HELD allows: RESTART, STOP, ABORT' in r.json()['audit']['reason']
    assert plant.sent == [('HOLD', 'olga'), ('HOLD', 'olga')]  # the refused ones never left
    # a wrong password
    assert _login(client, 'olga', 'wrong-pass').status_code == 401
    lines = [json.loads(l) for l in (tmp_path / 'audit.jsonl').read_text().splitlines()]
    assert [(e['user'], e['command'], e['status']) for e in lines] == [
        (None, 'HOLD', 'REFUSED'), ('vic', 'LOGIN', 'ACCEPTED'), ('vic', 'HOLD', 'REFUSED'),
        ('olga', 'LOGIN', 'ACCEPTED'), ('olga', 'HOLD', 'REFUSED'), ('olga', 'HOLD', 'ACCEPTED'),
        ('olga', 'HOLD', 'REFUSED'), ('olga', 'LOGIN', 'REFUSED')]
    assert [e['reason'] for e in lines if e['status'] == 'REFUSED'][:3] == [
        'no session: log in first', 'the viewer role sends no commands',
        'missing or wrong CSRF token']
    held = lines[5]
    assert (held['state_before'], held['state_after'], held['unit']) == ('RUNNING', 'HELD', 'plant')
    assert lines == audit.entries
    # the screen shows the trail to a logged-in user
    assert client.get('/api/audit').json()['entries'] == lines


def test_five_failed_logins_lock_the_user_out(tmp_path, users_file):
    client, _, audit = _client(tmp_path, users_file, FakePlant(),
                               LoginLimiter(max_failures=5, window_s=60.0, lock_s=300.0))
    for _ in range(5):
        assert _login(client, 'olga', 'wrong-pass').status_code == 401
    r = _login(client, 'olga')  # the right password, locked out
    assert r.status_code == 429 and 'locked out' in r.json()['error']
    assert _login(client, 'vic').status_code == 200  # another user is not
    assert [e['status'] for e in audit.entries] == ['REFUSED'] * 6 + ['ACCEPTED']


def test_other_address_needs_tls(tmp_path):
    cfg = load_config(None, ['batches=2'])
    with pytest.raises(ServerError, match='needs TLS'):
        HmiServer(HmiState(cfg), BatchLogs(tmp_path, cfg), 0, host='0.0.0.0')


def test_tls_serves_beyond_loopback_with_a_secure_cookie(tmp_path, users_file):
    import ssl
    import subprocess
    import urllib.request
    cert, key = tmp_path / 'cert.pem', tmp_path / 'key.pem'
    subprocess.run(['openssl', 'req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '1',
                    '-subj', '/CN=localhost', '-keyout', str(key), '-out', str(cert)],
                   check=True, capture_output=True)
    cfg = load_config(None, ['batches=2'])
    server = HmiServer(HmiState(cfg), BatchLogs(tmp_path, cfg), 0, host='0.0.0.0',
                       users_file=users_file, tls=(str(cert), str(key))).start()
    try:
        ctx = ssl.create_default_context(cafile=str(cert))
        ctx.check_hostname = False
        base = f'https://127.0.0.1:{server.port}'
        assert urllib.request.urlopen(base + '/healthz', context=ctx).read() == b'ok\n'
        req = urllib.request.Request(base + '/api/login', method='POST', data=json.dumps(
            {'user': 'olga', 'password': PASSWORDS['olga']}).encode(),
            headers={'Content-Type': 'application/json'})
        cookie = urllib.request.urlopen(req, context=ctx).headers['set-cookie']
        assert 'Secure' in cookie and 'HttpOnly' in cookie
    finally:
        server.stop()
