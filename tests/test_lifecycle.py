"""Managed (lifecycle) nodes: the launcher's bring-up plan alone, each real node walked
through its transitions (a failed configure on a bad config included), a node that
refuses to configure under the launcher, and a plant deactivated mid-batch."""
from __future__ import annotations

import json
import time

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from rclpy.node import Node

from mlmpc_bringup.lifecycle_plan import LifecyclePlan, Stage, UnitsInTurn
from mlmpc_core.config import load_config
from mlmpc_core.summary import load_campaign
from support.faults import Campaign, Watcher, campaign_id

GRAPH = ('plant', 'mpc', 'learner')


# --- the plan, without ROS -----------------------------------------------------------------

def _calls(requests):
    return [(r.node, r.call) for r in requests]


def test_plan_configures_when_up_and_activates_in_order():
    plan = LifecyclePlan(GRAPH, 0.0)
    up = {'plant': False, 'mpc': True, 'learner': True}
    assert _calls(plan.requests(0.1, up.get)) == [('mpc', 'get_state'), ('learner', 'get_state')]
    assert _calls(plan.state_answer('mpc', 'unconfigured', 0.2)) == [('mpc', 'configure')]
    assert _calls(plan.state_answer('learner', 'unconfigured', 0.2)) == [('learner', 'configure')]
    # configured, but the plant before them is not active yet: held inactive
    assert plan.transition_answer('mpc', 'configure', True, 0.3) == []
    assert plan.transition_answer('learner', 'configure', True, 0.3) == []
    assert plan.stage('mpc') == plan.stage('learner') == Stage.HELD
    up['plant'] = True
    assert _calls(plan.requests(0.4, up.get)) == [('plant', 'get_state')]
    assert _calls(plan.state_answer('plant', 'unconfigured', 0.5)) == [('plant', 'configure')]
    assert _calls(plan.transition_answer('plant', 'configure', True, 0.6)) == [
        ('plant', 'activate')]
    assert plan.transition_answer('plant', 'activate', True, 0.7) == []
    assert _calls(plan.requests(0.8, up.get)) == [('mpc', 'activate')]
    plan.transition_answer('mpc', 'activate', True, 0.9)
    assert _calls(plan.requests(1.0, up.get)) == [('learner', 'activate')]
    plan.transition_answer('learner', 'activate', True, 1.1)
    assert plan.all_active() and not plan.failed()


def test_plan_activates_nothing_before_every_node_is_configured():
    order = ['unit_01/plant', 'unit_02/plant', 'unit_01/mpc', 'unit_02/mpc']
    plan = LifecyclePlan(order, 0.0)
    up = dict.fromkeys(order, True)
    plan.requests(0.1, up.get)
    for name in order:
        plan.state_answer(name, 'unconfigured', 0.2)
    for name in order[:3]:
        assert plan.transition_answer(name, 'configure', True, 0.3) == []
    assert plan.requests(0.4, up.get) == [] and plan.stage('unit_01/plant') == Stage.HELD
    # the last one configured: the first in the order goes on, the others in turn
    assert plan.transition_answer('unit_02/mpc', 'configure', True, 0.5) == []
    assert _calls(plan.requests(0.6, up.get)) == [('unit_01/plant', 'activate')]


def test_a_fleets_units_go_into_operation_one_after_the_other():
    started, now = set(), [0.0]
    gate = UnitsInTurn(['unit_01', 'unit_02', 'unit_03'], started.__contains__,
                       wait_s=10.0, clock=lambda: now[0])
    assert gate('unit_01/learner') and gate('unit_02/plant')
    assert not gate('unit_02/learner') and not gate('unit_03/learner')
    started.add('unit_01')
    assert gate('unit_02/learner') and not gate('unit_03/learner')
    now[0] = 10.5  # unit_02 never started a batch: unit_03 goes on after wait_s
    assert gate('unit_03/learner')


def test_plan_reports_a_refused_transition_and_a_node_that_never_comes_up():
    plan = LifecyclePlan(GRAPH, 0.0, wait_s=5.0)
    plan.requests(0.1, lambda name: name == 'plant')
    plan.state_answer('plant', 'unconfigured', 0.2)
    plan.transition_answer('plant', 'configure', False, 0.3, 'bad key plant.kind')
    [failed] = plan.failed()
    assert failed.name == 'plant' and failed.reason == 'configure failed: bad key plant.kind'
    plan.requests(6.0, lambda name: name == 'plant')
    assert {n.name: n.reason for n in plan.failed()}['mpc'] == \
        'its lifecycle services were not up after 5 s'


def test_plan_asks_again_after_an_unanswered_call_and_brings_a_replacement_up_alone():
    plan = LifecyclePlan(GRAPH, 0.0, call_s=2.0)
    plan.requests(0.1, lambda name: True)
    for name in GRAPH:
        plan.state_answer(name, 'active', 0.2)  # e.g. started with autostart
    assert plan.all_active()
    plan.add('mpc', 10.0)  # respawned: comes up unconfigured
    assert _calls(plan.requests(10.1, lambda name: True)) == [('mpc', 'get_state')]
    assert _calls(plan.state_answer('mpc', 'unconfigured', 10.2)) == [('mpc', 'configure')]
    assert _calls(plan.requests(13.0, lambda name: True)) == [('mpc', 'get_state')]  # lost
    assert _calls(plan.state_answer('mpc', 'inactive', 13.1)) == [('mpc', 'activate')]
    plan.transition_answer('mpc', 'activate', True, 13.2)
    assert plan.all_active()
    plan.transition_answer('mpc', 'configure', True, 13.3)  # the late answer: ignored
    assert plan.all_active()


def test_plan_refuses_a_finalized_node():
    plan = LifecyclePlan(['plant'], 0.0)
    plan.requests(0.1, lambda name: True)
    plan.state_answer('plant', 'finalized', 0.2)
    assert 'cannot be brought to active' in plan.failed()[0].reason


# --- the real nodes ---------------------------------------------------------------------------

class LifecycleClient:
    """A test-side manager of one node's transitions, on its own rclpy context."""

    def __init__(self, node: Node, name: str):
        from lifecycle_msgs.srv import ChangeState, GetState
        self.node, self.name = node, name
        self.get = node.create_client(GetState, f'/{name}/get_state')
        self.change = node.create_client(ChangeState, f'/{name}/change_state')

    def _call(self, client, request, timeout=30.0):
        assert client.wait_for_service(timeout_sec=timeout), f'{self.name}: no service'
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        assert future.done(), f'{self.name}: no answer'
        return future.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        req = ChangeState.Request()
        req.transition.id = getattr(Transition, f'TRANSITION_{label.upper()}')
        return bool(self._call(self.change, req).success)


def _diagnostics_of(node: Node, names, timeout=10.0, pred=lambda s: True) -> dict:
    """{node name: its latest DiagnosticStatus} once each has one for which pred holds."""
    from diagnostic_msgs.msg import DiagnosticArray
    from mlmpc_ros import diagnostics
    seen: dict = {}

    def on(msg):
        for s in msg.status:
            name = s.name.removesuffix(': health')
            if name in names and pred(s):
                seen[name] = s
    sub = node.create_subscription(DiagnosticArray, diagnostics.TOPIC, on, diagnostics.QOS)
    deadline = time.monotonic() + timeout
    while set(seen) != set(names) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(sub)
    assert set(seen) == set(names), f'diagnostics heard from {sorted(seen)} only'
    return seen


def test_each_node_walks_its_lifecycle_and_a_bad_config_fails_configure(tmp_path):
    """Unconfigured until asked; configure on a bad config fails with the reason on
    /diagnostics and builds nothing; the fixed file then configures; activate,
    deactivate, cleanup, configure again, activate; shutdown ends each process (code 0)."""
    from mlmpc_bringup.campaign import node_argv, write_config
    from mlmpc_bringup.processes import Children
    from mlmpc_ros import diagnostics
    config_file = write_config(load_config(None, ['batches=2', 'plant.batch_minutes=8.0']),
                               tmp_path)
    good = config_file.read_text()
    assert '  horizon: 30\n' in good
    config_file.write_text(good.replace('  horizon: 30\n', '  horizon: -3\n'))  # read at configure
    rclpy.init()
    node = Node('lifecycle_test')
    try:
        with Children(tmp_path / 'logs') as children:
            procs = {n: children.start(n, node_argv(n, config_file, tmp_path / 'out', {},
                                                    managed=True)) for n in GRAPH}
            lc = {n: LifecycleClient(node, n) for n in GRAPH}
            assert {n: c.state() for n, c in lc.items()} == dict.fromkeys(GRAPH, 'unconfigured')
            assert not any(lc[n].transition('configure') for n in GRAPH)
            assert {n: c.state() for n, c in lc.items()} == dict.fromkeys(GRAPH, 'unconfigured')
            failed = _diagnostics_of(node, GRAPH, pred=lambda s: 'failed' in s.message)
            for n, status in failed.items():
                assert diagnostics.level_of_status(status) == 2, status  # ERROR
                assert status.message.startswith('configure failed: ')
                assert "'mpc.horizon' must be > 0" in status.message, status.message
            # nothing of the node was built: the plant's start service is not there
            assert '/plant/start_batch' not in dict(node.get_service_names_and_types())

            config_file.write_text(good)
            for n in GRAPH:
                assert lc[n].transition('configure'), n
            assert {n: c.state() for n, c in lc.items()} == dict.fromkeys(GRAPH, 'inactive')
            for step, state in (('activate', 'active'), ('deactivate', 'inactive'),
                                ('cleanup', 'unconfigured'), ('configure', 'inactive'),
                                ('activate', 'active')):
                for n in GRAPH:
                    assert lc[n].transition(step), (n, step)
                    assert lc[n].state() == state, (n, step)
            ok = _diagnostics_of(node, GRAPH, pred=lambda s: s.message == 'OK')
            assert all(diagnostics.status_values(s)['lifecycle'] == 'active'
                       for s in ok.values())
            for n in ('learner', 'mpc', 'plant'):
                assert lc[n].transition('active_shutdown'), n
            for n, proc in procs.items():
                assert proc.wait(15) == 0, children.log(n)
            for n in GRAPH:
                assert 'Traceback' not in children.log(n), children.log(n)
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_a_unit_container_serves_its_nodes_lifecycle_through_one_service(tmp_path):
    """The MPCs of two units in one container: no lifecycle or parameter services of
    their own, the container's change_node_state walks each on its own; an unknown node
    and a transition its state lacks are refused with the reason; once both are
    finalized the container exits 0."""
    from lifecycle_msgs.msg import Transition
    from mlmpc_bringup.campaign import node_ros_args, write_config
    from mlmpc_bringup.nodes import executable
    from mlmpc_bringup.processes import Children
    from mlmpc_interfaces.srv import ChangeNodeState
    config_file = write_config(load_config(None, ['batches=2', 'plant.batch_minutes=8.0']),
                               tmp_path)
    spec = tmp_path / 'mpc_1.spec.json'
    spec.write_text(json.dumps({'process': 'mpc_1', 'nodes': [
        {'role': 'mpc', 'unit': u, 'ros_args': node_ros_args(
            'mpc', config_file, tmp_path / 'out', {}, managed=True)}
        for u in ('unit_01', 'unit_02')]}))
    rclpy.init()
    node = Node('container_test')
    client = node.create_client(ChangeNodeState, '/mpc_1/change_node_state')

    def call(name, transition=ChangeNodeState.Request.GET_STATE):
        assert client.wait_for_service(timeout_sec=30.0), 'no container service'
        future = client.call_async(ChangeNodeState.Request(node=name, transition=transition))
        deadline = time.monotonic() + 30.0
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        res = future.result()
        return res.success, res.state, res.reason

    try:
        with Children(tmp_path / 'logs') as children:
            proc = children.start('mpc_1', [executable('mlmpc_bringup', 'unit_container'),
                                            '--spec', str(spec)])
            assert call('unit_01/mpc') == (True, 'unconfigured', '')
            assert call('unit_01/mpc', Transition.TRANSITION_CONFIGURE) == (True, 'inactive', '')
            assert call('unit_02/mpc') == (True, 'unconfigured', '')
            ok, state, reason = call('unit_02/mpc', Transition.TRANSITION_ACTIVATE)
            assert (ok, state) == (False, 'unconfigured') and reason, reason
            ok, state, reason = call('unit_03/mpc', Transition.TRANSITION_CONFIGURE)
            assert (ok, state) == (False, '') and 'unit_03/mpc' in reason \
                and 'unit_01/mpc, unit_02/mpc' in reason, reason
            # the MPC's own service, built by configure, is seen: so would be anything
            # announced before it
            deadline = time.monotonic() + 15.0
            while '/unit_01/mpc/update_model' not in (
                    services := dict(node.get_service_names_and_types())):
                assert time.monotonic() < deadline, services
                rclpy.spin_once(node, timeout_sec=0.1)
            hosted = [s for s in services if s.startswith('/unit_0')]
            assert not [s for s in hosted if s.rsplit('/', 1)[1] in (
                'change_state', 'get_state', 'get_parameters', 'set_parameters',
                'get_type_description')], hosted
            assert call('unit_01/mpc', Transition.TRANSITION_ACTIVATE) == (True, 'active', '')
            assert call('unit_01/mpc', Transition.TRANSITION_ACTIVE_SHUTDOWN)[:2] == (
                True, 'finalized')
            assert proc.poll() is None  # unit_02's MPC is still hosted
            assert call('unit_02/mpc', Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)[:2] == (
                True, 'finalized')
            assert proc.wait(15) == 0, children.log('mpc_1')
            assert 'Traceback' not in children.log('mpc_1'), children.log('mpc_1')
    finally:
        node.destroy_node()
        rclpy.shutdown()


def test_launcher_reports_a_node_that_refuses_to_configure(tmp_path):
    """A plant parameter that fails its check: the plant's configure fails, the launcher
    names the node and the reason, stops every node and exits 2."""
    run = Campaign(tmp_path / 'run', batches=2, params={'plant': {'input_timeout_s': -1.0}})
    try:
        code = run.wait(90)
        out = run.output
        assert code == 2, out
        assert "node 'plant': configure failed: parameter input_timeout_s: must be > 0" in out, out
        assert not (tmp_path / 'run' / 'batch_001.mcap').exists()
    finally:
        run.end()


def test_plant_deactivated_mid_batch_holds_and_the_batch_runs_again(tmp_path):
    """Deactivate the plant in batch 2: it stops that attempt (ABORTED), the learner sets
    the attempt aside; activated again, the batch runs as attempt 2 and the campaign
    finishes with the fault in batch 2's entry."""
    from mlmpc_interfaces.msg import BatchEvent
    from mlmpc_ros import names, qos
    out = tmp_path / 'run'
    watcher = Watcher('lifecycle_watcher')
    # on the wall clock, 80 ms a sample: a 40-sample lockstep batch lasts ~0.1 s, and on a
    # loaded machine it had ended before the deactivation reached the plant
    run = Campaign(out, '--timing', 'realtime', '--rate-factor', '150', batches=3)
    aborted: list = []
    rclpy.init()
    node = Node('lifecycle_driver')
    node.create_subscription(BatchEvent, names.BATCH_EVENT,
                             lambda ev: aborted.append(json.loads(ev.detail_json))
                             if ev.event == BatchEvent.ABORTED else None, qos.EVENT)
    try:
        cid = campaign_id(out)
        plant = LifecycleClient(node, 'plant')
        assert plant.change.wait_for_service(timeout_sec=60)
        watcher.at(cid, 2, 10, campaign=run)
        assert plant.transition('deactivate')
        deadline = time.monotonic() + 10
        while not aborted and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        assert aborted, f'no ABORTED; last sample heard {watcher.samples[-1]}:\n{run.output}'
        assert aborted[0]['reason'].startswith('the plant was deactivated')
        cfg = load_config(None, [])
        [u_held] = aborted[0]['safe_input']  # 'hold': the input it applied last
        assert cfg.mpc.u_min <= u_held <= cfg.mpc.u_max
        time.sleep(1.0)  # the learner retries its start: refused while inactive
        assert plant.state() == 'inactive'
        assert plant.transition('activate')
        assert run.wait(120) == 0, run.output
        doc = load_campaign(out)
        entries = doc['batches']
        assert [e['batch'] for e in entries] == [1, 2, 3]
        assert entries[1]['attempt'] == 2
        [cut] = [f for f in entries[1]['faults'] if f['kind'] == 'aborted_attempt']
        assert cut['reason'].startswith('the plant was deactivated')
        assert not any(f['kind'] == 'node_restart' for e in entries for f in e['faults'])
        assert entries[0]['attempt'] == entries[2]['attempt'] == 1
        assert (out / 'batch_002.attempt1.incomplete.mcap').is_file()
    finally:
        node.destroy_node()
        rclpy.shutdown()
        watcher.close()
        run.end()
