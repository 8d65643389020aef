"""The operator screen in a real headless browser (Debian's chromium and chromium-driver,
driven by selenium) during a short campaign started with `run_campaign.py --hmi`.

Realtime at 180 sim seconds per wall second: a 120-sample batch (24 min of 12 s samples)
lasts about 8 s, time enough for the page's 0.5 s polls to show the trend growing, and for
a killed MPC to be replaced and rejoin within the batch."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

from mlmpc_core.summary import load_campaign
from support.faults import free_port, stop_by_pid

ROOT = Path(__file__).resolve().parent.parent
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
CHROMIUM, CHROMEDRIVER = '/usr/bin/chromium', '/usr/bin/chromedriver'
K = 120
# what scripts/test_deps.sh installs; without them this test fails (it must not skip)
CHROME_FLAGS = ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                '--no-first-run', '--disable-background-networking',
                '--disable-component-update', '--disable-sync', '--window-size=1500,1700')


@contextmanager
def chromium(work: Path):
    """Headless chromium through selenium, its profile and chromedriver's log in `work`;
    chromedriver ended by its PID."""
    os.environ['SE_OFFLINE'] = 'true'  # selenium manager: never look anything up online
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    for path in (CHROMIUM, CHROMEDRIVER):
        assert Path(path).is_file(), f'{path} missing: run scripts/test_deps.sh as root'
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in CHROME_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f'--user-data-dir={work / "chromium-profile"}')
    service = Service(CHROMEDRIVER, log_output=str(work / 'chromedriver.log'))
    driver = webdriver.Chrome(service=service, options=opts)
    try:
        yield driver
    finally:
        try:
            driver.quit()
        finally:
            proc = service.process  # chromedriver, by its PID (it ends its chromium)
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(5)


@pytest.fixture
def browser(tmp_path):
    with chromium(tmp_path) as driver:
        yield driver


def wait_until(what, timeout, fn, launcher, log):
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        last = fn()
        if last:
            return last
        assert launcher.poll() is None, f'launcher ended while waiting for {what}:\n' \
                                        + log.read_text()
        time.sleep(0.2)
    raise AssertionError(f'no {what} within {timeout} s (last: {last!r})\n' + log.read_text())


def node_state(browser, role: str):
    """The state the nodes table shows (read in the page: its rows are redrawn per poll)."""
    return browser.execute_script(
        f'const r = document.getElementById("node-{role}"); return r && r.dataset.state;')


def sig_digits(text: str) -> int:
    mantissa = re.sub(r'e[+-]?\d+$', '', text.strip().lower()).replace('-', '')
    return len(mantissa.replace('.', '').lstrip('0'))


def _wait_for_exit_0(launcher, log, timeout_s: float) -> None:
    """The campaign's launcher ends by itself within timeout_s, with exit code 0."""
    deadline = time.monotonic() + timeout_s
    while launcher.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert launcher.returncode == 0, log.read_text()


def test_operator_screen_in_a_browser(tmp_path, browser):
    out, port = tmp_path / 'run', free_port()
    log = tmp_path / 'launcher.txt'
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out), '--set', 'batches=3',
            '--set', f'plant.batch_minutes={K * 0.2}', '--set', 'output.figures=false',
            '--timing', 'realtime', '--rate-factor', '180', '--hmi', '--hmi-port', str(port)]
    with open(log, 'wb') as fh:
        launcher = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                    start_new_session=True)
    url = f'http://127.0.0.1:{port}/'
    try:
        wait_until('HMI line', 30, lambda: f'HMI: {url}' in log.read_text(), launcher, log)

        wait_until('page', 30, lambda: _answers(url), launcher, log)
        browser.get(url)
        trend = ('const d = document.getElementById("trend");'
                 'return [Number(d.dataset.batch), d.data ? d.data[0].x.length : 0];')

        # the live trend: at least 100 samples of batch 2 drawn
        batch, n = wait_until('100 samples of batch 2 in the trend', 90, lambda: (
            lambda b, n: (b, n) if b == 2 and n >= 100 else None)(*browser.execute_script(
                trend)), launcher, log)
        assert n <= K + 1
        assert browser.execute_script('return document.getElementById("progress-text")'
                                      '.textContent;').startswith('batch 2 of 3')

        # error_norm of batch 1, as summary.json has it, to the digits the page prints
        summary = {e['batch']: e for e in load_campaign(out, False)['batches']}
        text = wait_until('error_norm of batch 1', 10, lambda: browser.execute_script(
            'const c = document.querySelector("#en-1 .en-value"); return c && c.textContent;'),
            launcher, log)
        digits = sig_digits(text)
        assert digits >= 6, text
        expected = summary[1]['error_norm']
        assert float(text) == float(f'{expected:.{digits}g}'), (text, expected)

        # a finished batch, selected, shows its tracking figure read from its MCAP
        wait_until('batch 1 in the finished list', 15, lambda: browser.execute_script(
            'const b = document.getElementById("batch-1"); return b && !b.disabled;'),
            launcher, log)
        browser.execute_script('document.getElementById("batch-1").click();')
        fig = wait_until('tracking figure of batch 1', 15, lambda: browser.execute_script(
            'const d = document.getElementById("batchfig");'
            'return d.dataset.batch === "1" && d.data ? d.data.map(t => t.y.length) : null;'),
            launcher, log)
        assert fig[:3] == [K + 1, K + 1, K + 1]  # T, reference, Tj (held to the end)
        # read back from batch_001.mcap: the same error_norm as the summary
        assert browser.execute_script('return document.getElementById("batchfig-text")'
                                      '.textContent;').startswith(f'error_norm {text}')

        # kill the MPC mid-batch (batch 3): an alarm names it; the launcher brings it back,
        # it rejoins the batch in progress, and the page says so
        wait_until('batch 3 under way', 30, lambda: (lambda b, n: b == 3 and n >= 5)(
            *browser.execute_script(trend)), launcher, log)
        mpc_pid = json.loads((out / 'logs' / 'pids.json').read_text())['mpc']
        os.kill(mpc_pid, signal.SIGKILL)
        alarm = wait_until('an alarm about the MPC', 15, lambda: browser.execute_script(
            'const a = [...document.querySelectorAll("#alarms li.alarm")]'
            '.find(li => li.dataset.node === "mpc"); return a && a.textContent;'),
            launcher, log)
        assert 'mpc down' in alarm
        assert node_state(browser, 'mpc') == 'DOWN'
        shot = tmp_path / 'hmi_mpc_down.png'
        browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 20_000
        wait_until('the MPC back up', 30, lambda: node_state(browser, 'mpc') in ('OK', 'WARN'),
                   launcher, log)
        browser.save_screenshot(str(tmp_path / 'hmi.png'))

        _wait_for_exit_0(launcher, log, 90)
    finally:
        stop_by_pid(launcher)

    # on its own, after the campaign (as against a replay): the folder's batches
    port = free_port()
    exe = ROOT / 'ros2_ws' / 'install' / 'mlmpc_hmi' / 'lib' / 'mlmpc_hmi' / 'hmi_node'
    with open(tmp_path / 'hmi_alone.txt', 'wb') as fh:
        alone = subprocess.Popen([str(exe), '--ros-args', '-p', f'out_dir:={out}',
                                  '-p', f'config_file:={out / "config.yaml"}',
                                  '-p', f'port:={port}'], stdout=fh, stderr=subprocess.STDOUT,
                                 start_new_session=True)
    try:
        url = f'http://127.0.0.1:{port}/'
        wait_until('page', 30, lambda: _answers(url), alone, tmp_path / 'hmi_alone.txt')
        browser.get(url)
        summary = load_campaign(out, False)['batches']
        texts = wait_until('three error_norm rows', 15, lambda: (lambda t: t if len(t) == 3
                           else None)(browser.execute_script(
                               'return [...document.querySelectorAll("#errnorm-table .en-value")]'
                               '.map(c => c.textContent);')), alone, tmp_path / 'hmi_alone.txt')
        assert [float(t) for t in texts] == [float(f'{e["error_norm"]:.6g}') for e in summary]
        browser.execute_script('document.getElementById("batch-3").click();')
        wait_until('tracking figure of batch 3', 15, lambda: browser.execute_script(
            'return document.getElementById("batchfig").dataset.batch === "3";'),
            alone, tmp_path / 'hmi_alone.txt')
        # no graph running: every node is shown down after the grace period
        wait_until('all nodes down', 10, lambda: all(
            node_state(browser, n) == 'DOWN' for n in ('plant', 'mpc', 'learner')),
            alone, tmp_path / 'hmi_alone.txt')
    finally:
        stop_by_pid(alone)
    assert alone.returncode == 0


def _answers(url: str) -> bool:
    try:
        return urllib.request.urlopen(url + 'healthz', timeout=1).read() == b'ok\n'
    except OSError:
        return False


def test_screen_is_read_only_and_local(tmp_path):
    """The screen's server alone (no graph): GET only, bound to 127.0.0.1, plotly.js
    from the plotly package."""
    from mlmpc_core.config import load_config
    from mlmpc_hmi.batch_logs import BatchLogs
    from mlmpc_hmi.server import HmiServer, plotly_js
    from mlmpc_hmi.state import HmiState
    cfg = load_config(None, ['batches=2'])
    server = HmiServer(HmiState(cfg), BatchLogs(tmp_path, cfg), 0).start()
    try:
        base = f'http://127.0.0.1:{server.port}'
        assert server.sock.getsockname()[0] == '127.0.0.1'
        page = urllib.request.urlopen(base + '/').read().decode()
        assert '/static/plotly.min.js' in page and 'http' not in page.replace(
            'http-equiv', '')  # nothing from elsewhere
        js = urllib.request.urlopen(base + '/static/plotly.min.js').read()
        assert js == plotly_js().read_bytes() and b'plotly.js v' in js[:200]
        state = json.loads(urllib.request.urlopen(base + '/api/state').read())
        assert state['run'] is None and len(state['nodes']) == 3
        assert json.loads(urllib.request.urlopen(base + '/api/config').read())['K'] == 400
        for method in ('POST', 'PUT', 'DELETE'):
            req = urllib.request.Request(base + '/api/state', data=b'{}', method=method)
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(req)
            assert err.value.code == 405
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + '/api/batch/1')
        assert err.value.code == 404
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(base + '/static/..%2Fstate.py')
        assert err.value.code == 404
    finally:
        server.stop()


def _js(browser, script):
    return browser.execute_script(script)


def _log_in(browser, user, password):
    browser.execute_script(
        'document.getElementById("login-user").value = arguments[0];'
        'document.getElementById("login-password").value = arguments[1];'
        'document.getElementById("login-button").click();', user, password)


def _buttons(browser) -> dict:
    return _js(browser, 'return Object.fromEntries([...document.querySelectorAll('
                        '"#commands button")].map(b => [b.dataset.command, !b.disabled]));')


def _phase(browser) -> str:
    return _js(browser, 'return document.getElementById("phase").dataset.phase;')


def operator_campaign(work: Path, out: Path, port: int, log: Path, batches: int,
                      rate_factor: float) -> subprocess.Popen:
    """A realtime campaign of K-sample batches with the screen and a users file (in
    `work`) of an operator olga and a viewer vic, passwords '<name>-secret-1'."""
    users = work / 'users.json'
    for name, role in (('olga', 'operator'), ('vic', 'viewer')):
        subprocess.run([sys.executable, '-m', 'mlmpc_cli.users', 'add', name, '--role', role,
                        '--file', str(users), '--password-stdin'],
                       input=f'{name}-secret-1\n', text=True, check=True, capture_output=True)
    argv = [sys.executable, RUN_CAMPAIGN, '--out', str(out), '--set', f'batches={batches}',
            '--set', f'plant.batch_minutes={K * 0.2}', '--set', 'output.figures=false',
            '--timing', 'realtime', '--rate-factor', str(rate_factor), '--hmi',
            '--hmi-port', str(port), '--hmi-users', str(users)]
    with open(log, 'wb') as fh:
        return subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)


def log_in_at(browser, url: str, user: str, launcher, log) -> None:
    """Open the screen once it answers and log `user` in (of operator_campaign's users)."""
    wait_until('page', 60, lambda: _answers(url), launcher, log)
    browser.get(url)
    _log_in(browser, user, f'{user}-secret-1')
    wait_until('logged in', 10, lambda: user in _js(
        browser, 'return document.getElementById("session-user").textContent;'),
        launcher, log)


def test_operator_logs_in_holds_and_restarts(tmp_path, browser):
    """An operator logs in, holds the batch, sees HELD, restarts it, and the
    campaign completes with the held samples marked; a viewer's buttons are disabled; a
    POST without the CSRF token is refused; audit.jsonl holds every command, exactly."""
    out, port = tmp_path / 'run', free_port()
    log = tmp_path / 'launcher.txt'
    launcher = operator_campaign(tmp_path, out, port, log, 2, 60)
    url = f'http://127.0.0.1:{port}/'
    try:
        log_in_at(browser, url, 'olga', launcher, log)
        trend = ('const d = document.getElementById("trend");'
                 'return [Number(d.dataset.batch), d.data ? d.data[0].x.length : 0];')
        wait_until('batch 1 under way', 60, lambda: (lambda b, n: b == 1 and n >= 10)(
            *_js(browser, trend)), launcher, log)
        wait_until('HOLD offered', 5, lambda: _buttons(browser) == {
            'HOLD': True, 'RESTART': False, 'STOP': True, 'ABORT': True}, launcher, log)
        # how soon HELD shows is measured by mlmpc-benchmark-hmi, not asserted here
        _js(browser, 'document.getElementById("cmd-HOLD").click();')
        wait_until('HELD', 15, lambda: _phase(browser) == 'HELD', launcher, log)
        assert _buttons(browser) == {'HOLD': False, 'RESTART': True, 'STOP': True,
                                     'ABORT': True}
        # a forged POST: the session cookie goes along, the CSRF token does not
        forged = browser.execute_async_script(
            'const done = arguments[arguments.length - 1];'
            'fetch("/api/command", {method: "POST", body: JSON.stringify({command: "ABORT"}),'
            ' headers: {"Content-Type": "application/json"}}).then(r => done(r.status));')
        assert forged == 403
        time.sleep(2.0)
        assert _phase(browser) == 'HELD'
        _js(browser, 'document.getElementById("cmd-RESTART").click();')
        wait_until('RESTARTING', 15, lambda: _phase(browser) in ('RESTARTING', 'RUNNING'),
                   launcher, log)
        wait_until('RUNNING again', 15, lambda: _phase(browser) == 'RUNNING', launcher, log)
        # the viewer sees the screen, no enabled command
        _js(browser, 'document.getElementById("logout-button").click();')
        wait_until('logged out', 5, lambda: _js(
            browser, 'return !document.getElementById("login").hidden;'), launcher, log)
        _log_in(browser, 'vic', 'vic-secret-1')
        wait_until('viewer in', 5, lambda: 'vic' in _js(
            browser, 'return document.getElementById("session-user").textContent;'),
            launcher, log)
        assert not any(_buttons(browser).values())
        trail = wait_until('the audit trail', 5, lambda: _js(
            browser, 'return [...document.querySelectorAll("#audit tbody tr")].map('
                     'r => r.children[2].textContent + " " + r.children[3].textContent);'),
            launcher, log)
        assert {'HOLD ACCEPTED', 'ABORT REFUSED', 'RESTART ACCEPTED'} <= set(trail)
        _wait_for_exit_0(launcher, log, 120)
    finally:
        stop_by_pid(launcher)
    audit = [json.loads(line) for line in (out / 'audit.jsonl').read_text().splitlines()]
    assert [(e['user'], e['command'], e['status'], e.get('state_before'),
             e.get('state_after')) for e in audit] == [
        ('olga', 'LOGIN', 'ACCEPTED', None, None),
        ('olga', 'HOLD', 'ACCEPTED', 'RUNNING', 'HELD'),
        ('olga', 'ABORT', 'REFUSED', 'HELD', 'HELD'),
        ('olga', 'RESTART', 'ACCEPTED', 'HELD', 'RESTARTING'),
        ('vic', 'LOGIN', 'ACCEPTED', None, None)]
    assert audit[2]['reason'] == 'missing or wrong CSRF token'
    entries = {e['batch']: e for e in load_campaign(out, False)['batches']}
    [hold] = [f for f in entries[1]['faults'] if f['kind'] == 'operator_hold']
    assert hold['count'] >= 2 and entries[1]['fallback_count'] == 0
    commands = [(c['command'], c['who']) for c in entries[1]['phase_changes'] if c['command']]
    assert commands == [('START', 'learner'), ('HOLD', 'olga'), ('RESTART', 'olga')]
