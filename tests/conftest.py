"""Test-session wiring: one ROS domain id per run, localhost discovery. The packages are
the built workspace's (source scripts/env.sh)."""
import os
from pathlib import Path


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


# Files whose tests start node graphs and depend on timing (kills, stalls, cuts, the
# wall clock, a browser): one unit of work, so they run one after another on one worker
# and never two of them at once. Every other file is a unit of its own (its module
# fixtures are computed once), spread over the other workers (`-n 2` in pytest.ini);
# lockstep graph files (their numbers do not depend on timing) are among them.
SERIAL_GRAPH_FILES = {
    'test_faults.py', 'test_launcher_signals.py', 'test_lifecycle.py', 'test_diagnostics.py',
    'test_hmi.py', 'test_deployment.py', 'test_fleet.py', 'test_opcua.py',
    'test_opcua_phase.py', 'test_host_agents.py', 'test_phase_graph.py', 'test_opcua_fleet.py',
}
# The longest units, handed out first (longest first) so that no long file is left to
# run alone at the end; the rest go in xdist's order (most tests first).
LONG_FIRST = ('graph', 'test_rbd_campaign.py', 'test_ros_graph.py', 'test_learning_beyond.py',
              'test_reproduction.py', 'test_log_tools.py', 'test_case_cott_macchietto.py',
              'test_studies_cluster.py', 'test_studies.py', 'test_fleet_plan.py')


def _unit(nodeid: str) -> str:
    path = nodeid.split('::', 1)[0]
    return 'graph' if Path(path).name in SERIAL_GRAPH_FILES else path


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
