"""Test-session wiring: one ROS domain id per run, localhost discovery. The packages are
the built workspace's (source scripts/env.sh)."""
import os
from pathlib import Path

import pytest


_domain_ctx = None

# runs several test files read, computed once per run (the `shared` fixture)
pytest_plugins = ['support.campaigns']


def pytest_configure(config):
    """Reserve a ROS_DOMAIN_ID for this run before anything creates an rclpy context.

    Every node process a test starts inherits it, and ROS_AUTOMATIC_DISCOVERY_RANGE
    keeps discovery on this host, so parallel runs and other sessions never cross-talk.
    """
    global _domain_ctx
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        from domain_coordinator import domain_id
    except ImportError:  # core-only runs without the ROS venv
        return
    _domain_ctx = domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(_domain_ctx.__enter__())


def pytest_unconfigure(config):
    if _domain_ctx is not None:
        _domain_ctx.__exit__(None, None, None)


# Files whose tests start node graphs and depend on timing: their timing-dependent tests
# are a serial unit of work, so they run one after another on one worker and never two of
# them at once. There are two such units: kills, stalls and cuts ('graph'), and the
# wall-clock batches an operator or a browser acts on ('graph_clock': mostly waiting,
# they take little CPU), which may run beside each other. Every other file is a unit of
# its own (its module fixtures are computed once), spread over the workers (`-n 3` in
# pytest.ini); lockstep graph files (their numbers do not depend on timing) are among them.
SERIAL_GRAPH_FILES = {
    'test_faults.py': 'graph', 'test_launcher_signals.py': 'graph',
    'test_lifecycle.py': 'graph', 'test_deployment.py': 'graph', 'test_fleet.py': 'graph',
    'test_opcua.py': 'graph', 'test_opcua_phase.py': 'graph', 'test_host_agents.py': 'graph',
    'test_opcua_fleet.py': 'graph',
    'test_hmi.py': 'graph_clock', 'test_phase_graph.py': 'graph_clock',
    'test_diagnostics.py': 'graph_clock',
}
# The tests of those files that depend on no timing (plain Python, refusals, lockstep
# numbers; no kill, cut, hold or wall clock): their file's own unit, beside the others.
UNTIMED = {
    'test_opcua.py': {
        'test_stepper_takes_the_current_sample_and_refuses_a_passed_one',
        'test_stepper_holds_the_safe_input_and_rejects_a_malformed_one',
        'test_join_gives_whole_samples_in_order_with_the_events_around_them',
        'test_users_are_hashed_in_a_0600_file_with_a_role_each',
        'test_the_server_refuses_what_a_site_refuses_with_the_status_code',
        'test_a_write_for_a_passed_sample_is_refused_and_counted_and_pv_has_history',
        'test_another_implementation_node_opcua_connects_browses_reads_and_history_reads',
        'test_lockstep_through_opcua_equals_the_ros_plant_and_offline',
        'test_a_server_of_another_layout_through_a_tag_map',
        'test_bad_input_is_one_line_with_the_status_code_exit_2_and_nothing_written',
        'test_a_login_that_passed_is_checked_again_without_a_scrypt_a_wrong_one_never'},
    'test_opcua_fleet.py': {
        'test_a_hosted_plant_is_the_gateway_where_its_units_config_has_opcua',
        'test_two_units_on_one_object_are_refused_naming_them',
        'test_a_fleet_of_two_through_one_server_equals_each_units_offline_run'},
    'test_deployment.py': {
        'test_a_bad_deployment_is_refused_by_name',
        'test_static_discovery_lists_every_host_and_no_multicast',
        'test_a_serving_host_runs_no_node_has_the_first_address_and_no_dds',
        'test_hosts_of_a_killed_launcher_are_removed_by_the_next_run',
        'test_three_hosts_give_the_one_host_numbers',
        'test_a_fleet_on_three_hosts_gives_each_units_own_numbers'},
    'test_fleet.py': {
        'test_a_fleet_gives_each_units_own_numbers',
        'test_a_node_of_a_container_that_refuses_to_configure_is_named_with_its_reason'},
    'test_lifecycle.py': {
        'test_plan_configures_when_up_and_activates_in_order',
        'test_plan_activates_nothing_before_every_node_is_configured',
        'test_a_fleets_units_go_into_operation_one_after_the_other',
        'test_plan_reports_a_refused_transition_and_a_node_that_never_comes_up',
        'test_plan_asks_again_after_an_unanswered_call_and_brings_a_replacement_up_alone',
        'test_plan_refuses_a_finalized_node',
        'test_each_node_walks_its_lifecycle_and_a_bad_config_fails_configure',
        'test_a_unit_container_serves_its_nodes_lifecycle_through_one_service',
        'test_launcher_reports_a_node_that_refuses_to_configure'},
}
# The longest units, handed out first (longest first) so that no long file is left to
# run alone at the end; the rest go in xdist's order (most tests first).
LONG_FIRST = ('graph', 'test_rbd_campaign.py', 'graph_clock', 'test_ros_graph.py',
              'test_learning_beyond.py', 'test_reproduction.py', 'test_log_tools.py',
              'test_case_cott_macchietto.py', 'test_studies_cluster.py', 'test_studies.py',
              'test_opcua.py', 'test_fleet_plan.py')


def _unit(nodeid: str) -> str:
    path, _, test = nodeid.partition('::')
    name = Path(path).name
    if name in SERIAL_GRAPH_FILES and test.split('[')[0] not in UNTIMED.get(name, ()):
        return SERIAL_GRAPH_FILES[name]
    return path


# The tests of the other files (and every process they start) run at this nice value, so
# the node graphs of the files above get the cores first, as on an idle machine, while the
# CPU-bound rest (offline campaigns, studies, lockstep graphs) takes what they leave.
BACKGROUND_NICE = 10


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Each test's priority, set before its fixtures (its module's included) start."""
    if 'PYTEST_XDIST_WORKER' not in os.environ:
        return
    nice = 0 if Path(item.nodeid.split('::')[0]).name in SERIAL_GRAPH_FILES else BACKGROUND_NICE
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError:  # no CAP_SYS_NICE: a worker can lower its priority, not raise it back
        pass


def pytest_xdist_make_scheduler(config, log):
    """xdist's scheduler by scope, with the units above (its own loadgroup marks do not
    reach the scheduler with this pytest: it reads a node id attribute pytest 9 dropped)."""
    from xdist.scheduler import LoadScopeScheduling

    rank = {name: i for i, name in enumerate(LONG_FIRST)}

    class GraphFilesTogether(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            return _unit(nodeid)

        def _assign_work_unit(self, node) -> None:
            # the work queue is xdist's OrderedDict of units; put the long ones in front
            for unit in sorted(self.workqueue, key=lambda u: rank.get(Path(u).name, len(rank)),
                               reverse=True):
                if Path(unit).name in rank:
                    self.workqueue.move_to_end(unit, last=False)
            super()._assign_work_unit(node)

    return GraphFilesTogether(config, log)
