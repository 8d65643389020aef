"""The plant behind OPC UA (mlmpc_opcua): the deciding rules without ROS; a real plant
server process (127.0.0.1, a free port, ended by its PID) refusing what a site refuses,
with the status code; and the graph through the gateway giving the ROS plant's numbers,
also with a server of another layout driven only through a tag map; and the server on
a deployment's field host (a network namespace: root), its link cut mid-batch.

One file over 400 lines: the tests of one subject, sharing its helpers and fixtures.
"""
from __future__ import annotations

import asyncio
import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from mlmpc_core.campaign import run_offline
from mlmpc_core.config import load_config
from mlmpc_core.summary import load_campaign
from mlmpc_opcua.client import Credentials, connect, failure_line, resolve
from mlmpc_opcua.join import SampleJoin
from mlmpc_opcua.roles import may_write
from mlmpc_opcua.stepping import INPUT_FRESH, INPUT_HELD, INPUT_REJECTED, Refused, \
    UnitStepper
from mlmpc_opcua import users as users_module
from mlmpc_opcua.users import Logins, add_user, check_password, read_users
from support.opcua_site import PlantServer, build_site, gateway_settings, script

ROOT = Path(__file__).resolve().parent.parent
RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')
OTHER_LAYOUT = ROOT / 'tests' / 'support' / 'other_layout_server.py'
CONFIG = ROOT / 'config' / 'reactor_m1.yaml'
SHORT = ['batches=2', 'plant.batch_minutes=8.0', 'output.figures=false']
SERVER_SHORT = ['--set', 'plant.batch_minutes=8.0']


def short_cfg():
    return load_config(CONFIG, SHORT)


# --- the rules, without ROS or a server ---------------------------------------------------
def test_stepper_takes_the_current_sample_and_refuses_a_passed_one():
    st = UnitStepper(short_cfg())
    first, detail = st.start(1, 1, {})
    assert first.k == 0 and 'theta' in detail
    assert st.request(0, [20.0]) == INPUT_FRESH
    s1 = st.advance()
    assert (s1.k, s1.input_status, list(s1.u_applied)) == (1, INPUT_FRESH, [20.0])
    with pytest.raises(Refused) as passed:
        st.request(0, [21.0])
    assert passed.value.code == 'BadInvalidTimestamp' and st.passed_requests == 1
    with pytest.raises(Refused):
        st.request(5, [21.0])  # from the future
    with pytest.raises(Refused) as running:
        st.start(2, 1, {})
    assert 'still running' in str(running.value)


def test_stepper_holds_the_safe_input_and_rejects_a_malformed_one():
    st = UnitStepper(short_cfg())
    st.start(1, 1, {})
    held = st.advance()  # no input came
    assert held.input_status == INPUT_HELD and st.missed == 1
    assert st.request(1, [float('nan')]) == INPUT_REJECTED
    rejected = st.advance()
    assert rejected.input_status == INPUT_REJECTED and st.rejected_inputs == 1
    assert list(rejected.u_applied) == list(held.u_applied)  # 'hold'
    # a late input for the held sample is refused and counted late, as the plant node does
    with pytest.raises(Refused):
        st.request(0, [20.0])
    assert st.late == [0]


def test_join_gives_whole_samples_in_order_with_the_events_around_them():
    """Notifications of one sample come in any order across tags; sample 0 waits for its
    START, END follows sample K; a value the server began with never blocks a sample."""
    join, out = SampleJoin(), []
    out += join.feed('PV', [0.0], 'boot')  # an initial value with no companions
    for tag, v in (('States', [0.0, 0.0]), ('SampleIndex', 0), ('MV_Applied', []),
                   ('InputStatus', 'none'), ('Batch', 0), ('Attempt', 0), ('PV', [0.0])):
        out += join.feed(tag, v, 'begin')  # the values a unit begins with: batch 0
    start = json.dumps({'event': 'START', 'batch': 1, 'attempt': 1, 'detail': {}})
    end = json.dumps({'event': 'END', 'batch': 1, 'attempt': 1, 'detail': {}})
    values = {'States': [1.0, 2.0], 'MV_Applied': [], 'InputStatus': 'none', 'Batch': 1,
              'Attempt': 1}
    for k, stamp in enumerate(('t0', 't1')):
        feed = [('PV', [float(k)], stamp), ('SampleIndex', k, stamp)] + \
            [(tag, v, stamp) for tag, v in values.items()]
        if k == 1:
            feed.append(('BatchEvent', end, stamp))
        random.Random(k).shuffle(feed)
        if k == 0:
            feed.append(('BatchEvent', start, 't0'))  # the START comes last of all
        for item in feed:
            out += join.feed(*item)
    kinds = [(kind, item.get('event') or item.get('SampleIndex')) for kind, item in out]
    assert kinds == [('event', 'START'), ('sample', 0), ('sample', 1), ('event', 'END')]
    assert join.stamp_of(1, 1, 1) == 't1' and join.stamp_of(1, 2, 1) is None


def test_users_are_hashed_in_a_0600_file_with_a_role_each(tmp_path):
    path = tmp_path / 'users'
    add_user(path, 'ctl', 'controller', 's3cret')
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert 's3cret' not in path.read_text()
    users = read_users(path)
    assert check_password(users, 'ctl', 's3cret') == 'controller'
    assert check_password(users, 'ctl', 'wrong') is None
    assert check_password(users, None, None) is None  # anonymous
    path.chmod(0o644)
    with pytest.raises(PermissionError):
        read_users(path)
    assert may_write('controller', 'MV_Request') and not may_write('viewer', 'MV_Request')
    assert may_write('operator', 'StartBatch') and not may_write('operator', 'MV_Request')


def test_a_login_that_passed_is_checked_again_without_a_scrypt_a_wrong_one_never(
        tmp_path, monkeypatch):
    path = tmp_path / 'users'
    add_user(path, 'ctl', 'controller', 's3cret')
    add_user(path, 'view', 'viewer', 'other')
    hashes = []
    scrypt = users_module._hash
    monkeypatch.setattr(users_module, '_hash', lambda *a: hashes.append(a) or scrypt(*a))
    logins = Logins(read_users(path))
    assert [logins.role('ctl', 's3cret') for _ in range(3)] == ['controller'] * 3
    assert len(hashes) == 1
    assert logins.role('ctl', 'wrong') is None and logins.role('ctl', 'wrong') is None
    assert logins.role('view', 's3cret') is None and logins.role(None, None) is None
    assert len(hashes) == 4  # each wrong password its own scrypt


# --- a real server ----------------------------------------------------------------------
@pytest.fixture(scope='module')
def site(tmp_path_factory):
    folder = build_site(tmp_path_factory.mktemp('opcua_site'))
    other = tmp_path_factory.mktemp('other_ca')
    subprocess.run([sys.executable, '-m', 'mlmpc_opcua.certs', '--out', str(other),
                    '--client', 'gateway'], check=True, capture_output=True)
    return folder, other


def _cred(site, user='ctl', password='ctl.pw', client='gateway', certs=None, secure=True):
    certs = certs or site / 'certs'
    return Credentials(certs / 'clients' / f'{client}.pem' if secure else None,
                       certs / 'clients' / f'{client}.key.pem' if secure else None,
                       site / 'certs' / 'trusted', f'urn:mlmpc:client:{client}', user,
                       site / password)


async def _refusal(endpoint, cred, write=False):
    try:
        client = await connect(endpoint, cred)
    except Exception as exc:  # noqa: BLE001
        return failure_line(endpoint, exc)
    try:
        tags = await resolve(client, 1, None)
        await tags['PV'].read_value()  # reading is every role's
        if write:
            from asyncua import ua
            await tags['MV_Request'].write_value(ua.DataValue(ua.Variant(
                [20.0], ua.VariantType.Double)))
        return 'accepted'
    except Exception as exc:  # noqa: BLE001
        return failure_line(endpoint, exc)
    finally:
        await client.disconnect()


def test_the_server_refuses_what_a_site_refuses_with_the_status_code(site):
    folder, other = site
    with PlantServer(folder, CONFIG, *SERVER_SHORT) as server:
        e = server.endpoint
        cases = {
            'no certificate': (_cred(folder, secure=False), False,
                               'BadSecurityPolicyRejected'),
            'untrusted certificate': (_cred(folder, certs=other), False,
                                      'BadCertificateUntrusted'),
            'anonymous': (_cred(folder, user=''), False, 'BadIdentityTokenRejected'),
            'wrong password': (_cred(folder, password='wrong.pw'), False,
                               'BadUserAccessDenied'),
            'viewer writes MV_Request': (_cred(folder, 'view', 'view.pw', 'viewer'), True,
                                         'BadUserAccessDenied'),
        }
        for name, (cred, write, code) in cases.items():
            line = asyncio.run(_refusal(e, cred, write))
            assert code in line and '\n' not in line, (name, line)
        assert asyncio.run(_refusal(e, _cred(folder, 'view', 'view.pw', 'viewer'))) \
            == 'accepted'  # the viewer may read


async def _step(tags, n: int) -> list:
    """Start batch 1 and answer its first n samples as a controller would; their stamps."""
    from asyncua import ua
    ok = await tags['Unit'].call_method(tags['StartBatch'], ua.Variant(1, ua.VariantType.UInt32),
                                        ua.Variant(1, ua.VariantType.UInt32), '')
    assert ok[0], ok
    stamps = []
    for _ in range(n):
        dv = await tags['PV'].read_data_value()
        stamps.append(dv.SourceTimestamp)
        await tags['MV_Request'].write_value(ua.DataValue(
            ua.Variant([20.0], ua.VariantType.Double), SourceTimestamp=dv.SourceTimestamp))
        deadline = time.monotonic() + 30.0  # until the next sample is out (a busy computer)
        while time.monotonic() < deadline:
            if (await tags['PV'].read_data_value()).SourceTimestamp != dv.SourceTimestamp:
                break
            await asyncio.sleep(0.01)
    return stamps


async def _passed_and_history(endpoint, cred):
    from asyncua import ua
    client = await connect(endpoint, cred)
    try:
        tags = await resolve(client, 1, None)
        stamps = await _step(tags, 3)
        try:
            await tags['MV_Request'].write_value(ua.DataValue(
                ua.Variant([20.0], ua.VariantType.Double), SourceTimestamp=stamps[0]))
            refused = 'accepted'
        except Exception as exc:  # noqa: BLE001
            refused = failure_line(endpoint, exc)
        history = await tags['PV'].read_raw_history()
        units = await tags['PV'].get_child('0:EngineeringUnits')
        return (refused, await tags['RefusedRequests'].read_value(), history,
                await units.read_value(), await tags['InputStatus'].read_value())
    finally:
        await client.disconnect()


def test_a_write_for_a_passed_sample_is_refused_and_counted_and_pv_has_history(site):
    folder, _ = site
    with PlantServer(folder, CONFIG, *SERVER_SHORT) as server:
        refused, count, history, eu, status = asyncio.run(
            _passed_and_history(server.endpoint, _cred(folder)))
    assert 'BadInvalidTimestamp' in refused and count == 1
    assert status == 'fresh'
    stamped = [h for h in history if h.Value.Value]
    assert len(stamped) >= 4  # samples 0..3 of the running batch, by SourceTimestamp
    assert eu.DisplayName.Text == '°C'


NODE_CLIENT = ROOT / 'tests' / 'support' / 'node_client'


async def _three_samples(endpoint, cred) -> list:
    client = await connect(endpoint, cred)
    try:
        tags = await resolve(client, 1, None)
        await _step(tags, 3)
        deadline = time.monotonic() + 30.0  # the history has sample 0 and the three after it
        while True:
            history = await tags['PV'].read_raw_history()
            if len(history) >= 4 or time.monotonic() > deadline:
                return [(dv.SourceTimestamp, dv.Value.Value) for dv in history]
            await asyncio.sleep(0.05)
    finally:
        await client.disconnect()


def test_another_implementation_node_opcua_connects_browses_reads_and_history_reads(
        site, tmp_path):
    """node-opcua (npm, tests/support/node_client, installed by scripts/setup.sh): a
    certificate of the site CA and a user; browses Site, reads PV, history-reads it."""
    folder, _ = site
    assert (NODE_CLIENT / 'node_modules' / 'node-opcua-client').is_dir(), \
        'run scripts/test_deps.sh (it installs node-opcua for this test)'
    certs = folder / 'certs'
    with PlantServer(folder, CONFIG, '--units', '2', *SERVER_SHORT) as server:
        ours = asyncio.run(_three_samples(server.endpoint, _cred(folder)))
        proc = subprocess.run(['node', str(NODE_CLIENT / 'client.js'), server.endpoint,
                               str(certs / 'clients' / 'node.pem'),
                               str(certs / 'clients' / 'node.key.pem'), 'view',
                               str(folder / 'view.pw'), str(tmp_path / 'pki'),
                               str(certs / 'trusted' / 'ca.pem'),
                               str(certs / 'crl' / 'ca.crl.der')],
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    got = json.loads(next(line for line in reversed(proc.stdout.splitlines())
                          if line.startswith('{"')))  # node-opcua logs to stdout too
    assert got['units'] == ['Unit_01', 'Unit_02']
    assert got['history_status'] == 'Good'
    theirs = [h['v'] for h in got['history']]  # oldest first; asyncua's newest first
    # (the server may have held one more sample meanwhile)
    assert theirs[:len(ours)] == [v for _, v in reversed(ours)] and len(ours) >= 4
    assert got['pv'] == theirs[-1]


# --- the graph through the gateway ----------------------------------------------------------
def run_campaign(out: Path, *sets: str, timeout=240) -> subprocess.CompletedProcess:
    argv = [sys.executable, RUN_CAMPAIGN, '--config', str(CONFIG), '--out', str(out)]
    for s in (*SHORT, *sets):
        argv += ['--set', s]
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout)


def error_norms(out: Path) -> list[float]:
    return [b['error_norm'] for b in load_campaign(out, trajectories=False)['batches']]


def test_lockstep_through_opcua_equals_the_ros_plant_and_offline(site, tmp_path):
    folder, _ = site
    ros = run_campaign(tmp_path / 'ros')
    assert ros.returncode == 0, ros.stdout + ros.stderr
    with PlantServer(folder, CONFIG, *SERVER_SHORT) as server:
        ua_run = run_campaign(tmp_path / 'opcua', *gateway_settings(folder, server.endpoint))
    assert ua_run.returncode == 0, ua_run.stdout + ua_run.stderr
    offline = [b['error_norm'] for b in
               run_offline(load_config(tmp_path / 'ros' / 'config.yaml'), tmp_path / 'off')]
    through_ros, through_opcua = error_norms(tmp_path / 'ros'), error_norms(tmp_path / 'opcua')
    assert len(through_opcua) == len(through_ros) == 2
    for a, b, c in zip(through_ros, through_opcua, offline):
        assert math.isclose(a, b, rel_tol=1e-9) and math.isclose(b, c, rel_tol=1e-9), (a, b, c)
    batches = load_campaign(tmp_path / 'opcua', trajectories=False)['batches']
    assert all(b['missed_samples'] == 0 and not b['faults'] for b in batches)


def test_a_server_of_another_layout_through_a_tag_map(site, tmp_path):
    folder, _ = site
    map_file = tmp_path / 'site_map.yaml'
    from support.other_layout_server import tag_map
    map_file.write_text(yaml.safe_dump(tag_map(ns_index=2)))
    with PlantServer(folder, CONFIG, *SERVER_SHORT, program=OTHER_LAYOUT) as server:
        proc = run_campaign(tmp_path / 'mapped', *gateway_settings(folder, server.endpoint),
                            f'opcua.map={map_file}')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    offline = run_offline(load_config(tmp_path / 'mapped' / 'config.yaml'), tmp_path / 'off')
    for a, b in zip(error_norms(tmp_path / 'mapped'), [b['error_norm'] for b in offline]):
        assert math.isclose(a, b, rel_tol=1e-9)


def test_bad_input_is_one_line_with_the_status_code_exit_2_and_nothing_written(site,
                                                                               tmp_path):
    folder, other = site
    with PlantServer(folder, CONFIG, *SERVER_SHORT) as server:
        e = server.endpoint
        cases = {
            'wrong password': (gateway_settings(folder, e, password='wrong.pw'),
                               'BadUserAccessDenied'),
            'untrusted certificate': (gateway_settings(folder, e) + [
                f'opcua.certificate={other}/clients/gateway.pem',
                f'opcua.private_key={other}/clients/gateway.key.pem'],
                'BadCertificateUntrusted'),
            'wrong endpoint': (gateway_settings(folder, e.replace(str(server.port),
                                                                   str(server.port + 1))),
                               'BadCommunicationError'),
        }
        for name, (sets, code) in cases.items():
            out = tmp_path / name.replace(' ', '_')
            proc = run_campaign(out, *sets, timeout=120)
            errors = [line for line in proc.stderr.splitlines() if line.startswith('error:')]
            assert proc.returncode == 2 and len(errors) == 1 and code in errors[0], \
                (name, proc.stdout, proc.stderr)
            assert not out.exists() or not any(out.iterdir()), name


async def _sample_reached(endpoint, cred, batch: int, k: int, timeout=120.0) -> None:
    client = await connect(endpoint, cred)
    try:
        tags = await resolve(client, 1, None)
        deadline = asyncio.get_running_loop().time() + timeout
        while asyncio.get_running_loop().time() < deadline:
            if await tags['Batch'].read_value() == batch and \
                    await tags['SampleIndex'].read_value() >= k:
                return
            await asyncio.sleep(0.02)
        raise TimeoutError(f'batch {batch} sample {k} not reached')
    finally:
        await client.disconnect()


def _long_campaign(out, folder, endpoint: str, *options) -> subprocess.Popen:
    """A 40 min batch campaign through the gateway at `endpoint`, running in the background."""
    argv = [sys.executable, RUN_CAMPAIGN, '--config', str(CONFIG), '--out', str(out), *options]
    for s in (*SHORT, 'plant.batch_minutes=40.0', *gateway_settings(folder, endpoint)):
        argv += ['--set', s]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for_sample_20(folder, endpoint: str) -> None:
    """Until the server's unit 1 is at sample 20 (read as the viewer)."""
    asyncio.run(_sample_reached(endpoint, _cred(folder, 'view', 'view.pw', 'viewer'), 1, 20))


def test_the_server_killed_and_started_again_aborts_the_attempt_which_runs_again(
        site, tmp_path):
    """As a plant death: the running attempt is aborted, the gateway reconnects by
    itself to the new server, the batch runs again and the campaign completes."""
    folder, _ = site
    long_batch = ['--set', 'plant.batch_minutes=40.0']  # 200 samples: time to cut one
    server = PlantServer(folder, CONFIG, *long_batch).start()
    out = tmp_path / 'killed'
    campaign = _long_campaign(out, folder, server.endpoint,
                              '--param', 'learner.sample_timeout_s=3.0')
    try:
        _wait_for_sample_20(folder, server.endpoint)
        server.stop(signal.SIGKILL)
        server = PlantServer(folder, CONFIG, *long_batch, port=server.port).start()
        output, _ = campaign.communicate(timeout=240)
    finally:
        if campaign.poll() is None:
            campaign.send_signal(signal.SIGINT)
            campaign.wait(timeout=30)
        server.stop()
    assert campaign.returncode == 0, output
    batches = load_campaign(out, trajectories=False)['batches']
    assert [b['batch'] for b in batches] == [1, 2]
    assert batches[0]['attempt'] == 2 and batches[0]['faults'], batches[0]


FIELD_DEPLOYMENT = {'hosts': {'field': {'serves': 'opcua'}, 'control': ['plant', 'mpc'],
                              'historian': ['learner']}}
FIELD_ADDRESS = '10.77.0.1'  # a serving host's: the first address of the run's hosts


def _hosts_json(out: Path, campaign: subprocess.Popen, timeout=60.0) -> dict:
    path = out / 'logs' / 'hosts.json'
    deadline = time.monotonic() + timeout
    while not path.is_file():
        if campaign.poll() is not None:  # e.g. not root: no hosts
            raise AssertionError(f'no {path}: {campaign.communicate()[0]}')
        assert time.monotonic() < deadline, f'no {path}'
        time.sleep(0.05)
    return json.loads(path.read_text())  # written whole (renamed into place)


def _remove_hosts(placed: dict) -> dict:
    """The run's hosts (as its hosts.json names them) taken down; what was still there."""
    from mlmpc_bringup.hosts import Host, Hosts, existing
    hosts = Hosts(placed['run_id'], placed['bridge'], {
        name: Host(name, h['netns'], h['veth'], h['address'])
        for name, h in placed['hosts'].items()})
    left = existing(placed['run_id'])
    hosts.remove()
    return left if left['netns'] or left['links'] else {}


def _listening(pid: int) -> list[str]:
    """The TCP addresses the process's network namespace listens on, as ip:port."""
    found = []
    for line in Path(f'/proc/{pid}/net/tcp').read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        if state == '0A':
            ip, port = local.split(':')
            found.append('.'.join(str(int(ip[i:i + 2], 16)) for i in (6, 4, 2, 0))
                         + f':{int(port, 16)}')
    return found


def _on_host(netns: str, job) -> None:
    """`job` run on a thread that entered the host's namespace (its sockets are there)."""
    from mlmpc_bringup.hosts import enter
    failed = []

    def run():
        try:
            enter(netns)
            job()
        except BaseException as exc:  # noqa: BLE001 (given to the caller's thread)
            failed.append(exc)
    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    if failed:
        raise failed[0]


def test_the_field_host_cut_off_for_3_s_mid_batch_is_survived_with_held_samples(
        site, tmp_path):
    """The plant server on the deployment's field host (a namespace of the run), started
    by its own command in it; the graph on the other hosts. The field host's link down
    for 3 s mid-batch: the plant applies its safe input (HELD), the gateway reconnects by
    itself and reads what the server wrote meanwhile from its history, the record is
    what the plant applied, and the campaign completes without running a batch again."""
    folder, _ = site
    deployment = tmp_path / 'field.yaml'
    deployment.write_text(yaml.safe_dump(FIELD_DEPLOYMENT))
    endpoint = f'opc.tcp://{FIELD_ADDRESS}:4840/mlmpc/'
    out = tmp_path / 'cut'
    campaign = _long_campaign(out, folder, endpoint, '--deployment', str(deployment))
    server = placed = None
    try:
        placed = _hosts_json(out, campaign)
        field = placed['hosts']['field']
        assert field['address'] == FIELD_ADDRESS and field['nodes'] == []
        server = subprocess.Popen(
            ['ip', 'netns', 'exec', field['netns'], script('mlmpc-plant-server'),
             '--config', str(CONFIG), '--endpoint', endpoint, '--certs', str(folder / 'certs'),
             '--users', str(folder / 'users'), '--set', 'plant.batch_minutes=40.0',
             '--input-timeout-s', '0.2'], stdout=open(tmp_path / 'server.log', 'ab'),
            stderr=subprocess.STDOUT, start_new_session=True)  # its own process tree
        def sample_20():  # as the viewer, on the field host: nothing else reaches it
            deadline = time.monotonic() + 60.0
            while server.poll() is None and time.monotonic() < deadline:
                try:
                    socket.create_connection((FIELD_ADDRESS, 4840), timeout=0.5).close()
                    break
                except OSError:
                    time.sleep(0.2)
            _wait_for_sample_20(folder, endpoint)
        _on_host(field['netns'], sample_20)
        assert _listening(server.pid) == [f'{FIELD_ADDRESS}:4840']  # never 0.0.0.0
        subprocess.run(['ip', 'link', 'set', field['veth'], 'down'], check=True)
        try:
            time.sleep(3.0)
        finally:
            subprocess.run(['ip', 'link', 'set', field['veth'], 'up'], check=True)
        output, _ = campaign.communicate(timeout=240)
    finally:
        if campaign.poll() is None:
            campaign.send_signal(signal.SIGINT)
            campaign.wait(timeout=30)
        if server is not None and server.poll() is None:
            os.kill(server.pid, signal.SIGTERM)
            server.wait(timeout=10)
        left = _remove_hosts(placed) if placed is not None else {}
    assert campaign.returncode == 0, output
    assert not left, left  # the launcher had taken its hosts down
    batches = load_campaign(out, trajectories=False)['batches']
    assert [(b['batch'], b['attempt']) for b in batches] == [(1, 1), (2, 1)], batches
    assert batches[0]['missed_samples'] >= 5 and batches[0]['degraded'], batches[0]
    assert batches[1]['missed_samples'] == 0
    assert 'reconnected to' in (out / 'logs' / 'plant.log').read_text()  # the gateway's
    held = np.load(out / 'trajectories' / 'batch_001.npz')
    assert len(held['u']) == 200  # every interval in the record, as applied
