"""The ISA-88 phase state on the OPC UA plant server: the unit's rule without a server; a
real server process refusing a viewer's Hold (BadUserAccessDenied) and a command its state
does not allow (BadInvalidState, naming the state); and through the gateway on a 2-batch
campaign an operator's HOLD then RESTART (the batch completes, the held samples marked)
and a STOP (the attempt set aside, the batch run again)."""
from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
from asyncua import ua

from mlmpc_core.answers import AnswerStatus
from mlmpc_core.config import load_config
from mlmpc_core.phase import Command
from mlmpc_interfaces.msg import Measurement
from mlmpc_learner.bag import read_batch_log
from mlmpc_opcua.client import Credentials, connect, failure_line, resolve
from mlmpc_opcua.stepping import INPUT_OPERATOR_HOLD, Refused, UnitStepper
from mlmpc_ros import names
from mlmpc_ros.auth import CampaignAuth
from mlmpc_ros.plant_command import PlantCommander
from support.faults import Campaign, Watcher, campaign_id, summary_entries
from support.opcua_site import PlantServer, build_site, gateway_settings
from test_phase_graph import _send  # a signed command as mlmpc-command sends it

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config' / 'reactor_m1.yaml'
LONG = 'plant.batch_minutes=40.0'  # 200 samples: time for the commands to land mid-batch
K = 200


@pytest.fixture(scope='module')
def site(tmp_path_factory):
    return build_site(tmp_path_factory.mktemp('opcua_phase_site'))


def _cred(site, user: str) -> Credentials:
    certs = site / 'certs'
    return Credentials(certs / 'clients' / 'gateway.pem', certs / 'clients' / 'gateway.key.pem',
                       certs / 'trusted', 'urn:mlmpc:client:gateway', user,
                       site / f'{user}.pw')


def test_the_unit_holds_restarts_and_stops_as_the_plant_node_does():
    st = UnitStepper(load_config(CONFIG, ['plant.batch_minutes=8.0']))
    with pytest.raises(Refused) as idle:
        st.command(Command.HOLD, 'op')
    assert idle.value.code == 'BadInvalidState' and 'IDLE allows: START' in str(idle.value)
    st.start(1, 1, {})
    st.advance()
    assert st.command(Command.HOLD, 'op') is None and st.phase.state.value == 'HELD'
    with pytest.raises(Refused):  # the MPC's input for a held sample
        st.request(1, [20.0])
    held = [st.advance() for _ in range(3)]
    st.command(Command.RESTART, 'op')
    rejoined = st.advance()  # the interval the RESTART came in is still held
    assert [s.input_status for s in held + [rejoined]] == [INPUT_OPERATOR_HOLD] * 4
    assert st.phase.state.value == 'RUNNING' and st.operator_held == [1, 2, 3, 4]
    kind, detail = st.command(Command.STOP, 'op')
    assert (kind, detail['state'], detail['operator_held']) == ('STOPPED', 'STOPPED',
                                                                [1, 2, 3, 4])
    assert detail['reason'] == 'stopped by op at sample 5' and not st.running
    with pytest.raises(Refused) as unreset:
        st.start(2, 1, {})
    assert 'STOPPED: RESET first' in str(unreset.value)


async def _call(site, endpoint, user: str, method: str):
    """(status code name, outputs) of the unit's method, called as `user`."""
    client = await connect(endpoint, _cred(site, user))
    try:
        tags = await resolve(client, 1, None)
        request = ua.CallMethodRequest(ObjectId=tags['Unit'].nodeid,
                                       MethodId=tags[method].nodeid,
                                       InputArguments=[ua.Variant(user, ua.VariantType.String)])
        try:
            [result] = await client.uaclient.call([request])
        except ua.UaStatusCodeError as exc:
            return failure_line(endpoint, exc), []
        return result.StatusCode.name, [v.Value for v in result.OutputArguments]
    finally:
        await client.disconnect()


def test_a_viewer_or_the_controller_holding_is_refused_and_the_state_refusal_names_it(site):
    with PlantServer(site, CONFIG, '--set', 'plant.batch_minutes=8.0') as server:
        for user in ('view', 'ctl'):
            line, _ = asyncio.run(_call(site, server.endpoint, user, 'Hold'))
            assert 'BadUserAccessDenied' in line, (user, line)
        code, (before, after, reason) = asyncio.run(_call(site, server.endpoint, 'op', 'Hold'))
        assert (code, before, after) == ('BadInvalidState', 'IDLE', 'IDLE')
        assert reason == 'HOLD is not allowed in IDLE; IDLE allows: START'


def test_an_operators_hold_restart_and_stop_through_the_gateway_as_on_the_ros_plant(
        site, tmp_path):
    out = tmp_path / 'run'
    watcher = Watcher('opcua_phase_watcher')
    params = {'plant': {'min_measurement_subscribers': 3, 'operator_user': 'op',
                        'operator_password_file': str(site / 'op.pw')}}
    try:
        with PlantServer(site, CONFIG, '--set', LONG) as server:
            run = Campaign(out, batches=2, params=params,
                           sets=(LONG, *gateway_settings(site, server.endpoint)))
            try:
                cid = campaign_id(out)
                commander = PlantCommander(watcher.node, CampaignAuth.from_files(
                    cid, str(out / 'campaign.key')))
                watcher.at(cid, 1, 10, campaign=run)
                answers = [_send(watcher, commander, c) for c in ('RESTART', 'HOLD')]
                watcher.wait_for(lambda s: s.campaign == cid and s.input_status ==
                                 Measurement.INPUT_OPERATOR_HOLD, 60.0, run)
                time.sleep(2.0)  # a few held samples
                answers.append(_send(watcher, commander, 'RESTART'))
                watcher.at(cid, 2, 10, campaign=run)
                answers.append(_send(watcher, commander, 'STOP'))
                code = run.wait(240)
            finally:
                run.end()
    finally:
        watcher.close()
    assert code == 0, run.output
    refused, held, restarted, stopped = answers
    assert (refused.status, refused.state) == (AnswerStatus.REFUSED, 'RUNNING')
    assert refused.reason == ('BadInvalidState: RESTART is not allowed in RUNNING; RUNNING '
                              'allows: HOLD, STOP, ABORT'), refused.reason
    assert {a.status for a in (held, restarted, stopped)} == {AnswerStatus.ACCEPTED}, \
        [a.reason for a in answers]
    assert [(a.state_before, a.state) for a in (held, restarted, stopped)] == [
        ('RUNNING', 'HELD'), ('HELD', 'RESTARTING'), ('RUNNING', 'STOPPED')]
    entries = summary_entries(out)
    # batch 2's stopped attempt is set aside, never learned from; it ran again
    assert [(e['batch'], e['attempt']) for e in entries] == [(1, 1), (2, 2)]
    [cut] = [f for f in entries[1]['faults'] if f['kind'] == 'stopped_attempt']
    assert cut['attempt'] == 1 and cut['reason'].startswith('stopped by tester'), cut
    hit = entries[0]
    [mark] = [f for f in hit['faults'] if f['kind'] == 'operator_hold']
    held_k = mark['samples']
    assert held_k and held_k == list(range(held_k[0], held_k[-1] + 1))
    assert hit['degraded'] is True and hit['missed_samples'] == 0
    # the ROS plant's record of a held run: each state, and who moved it on (the plant
    # itself where no command did)
    changes = hit['phase_changes']
    assert [changes[0]['before']] + [c['after'] for c in changes] == [
        'IDLE', 'RUNNING', 'HOLDING', 'HELD', 'RESTARTING', 'RUNNING', 'COMPLETING', 'COMPLETE']
    assert [c['command'] or c['who'] for c in changes] == [
        'START', 'HOLD', 'plant', 'RESTART', 'plant', 'plant', 'plant']
    assert changes[0]['who'] == 'learner' and \
        {c['who'] for c in changes if c['command'] in ('HOLD', 'RESTART')} == {'tester'}
    assert entries[1]['degraded'] is False
    log = read_batch_log(out / 'batch_001.mcap')
    meas = sorted((m for _, _, m in log['topics'][names.MEASUREMENT]['messages']),
                  key=lambda m: m.sample)
    assert len(meas) == K + 1
    status = [m.input_status for m in meas[1:]]
    assert [k for k, s in enumerate(status) if s == Measurement.INPUT_OPERATOR_HOLD] == held_k
    # the state of the interval from each sample, as the ROS plant gives it: the MPC paused
    assert [meas[k].phase for k in held_k[1:]] == ['HELD'] * (len(held_k) - 1)
    assert meas[held_k[-1] + 1].phase == 'RUNNING'
