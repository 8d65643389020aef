"""The learners' own parameters: the run folder, and the supervisor's timeouts."""
from __future__ import annotations

from pathlib import Path

from mlmpc_core.supervision import Timeouts
from mlmpc_ros.params import check_parameters, declare, read_auth, read_config

TIMEOUT_PARAMS = {  # parameter -> (Timeouts field, description)
    'service_timeout_s': ('graph_s', 'wall seconds to wait for the plant and MPC services'),
    'call_timeout_s': ('call_s', 'a service call without an answer is sent again after this'),
    'plant_wait_s': ('plant_wait_s', 'how long a start or model push that a node defers '
                     '(starting up, batch still running) is retried'),
    'sample_timeout_s': ('sample_s', 'no sample for this long in a running batch: the '
                         'attempt is aborted and the batch runs again'),
    'end_timeout_s': ('end_s', "wall seconds to wait for the plant's END after the last sample"),
    'report_timeout_s': ('report_s', 'wall seconds to wait for what the MPC sent (its report, '
                         'the proposals of applied inputs) after END'),
}
POSITIVE = (lambda v: v > 0, 'must be > 0')


def declare_out_dir(node) -> dict:
    """Declares out_dir; its check, for check_parameters / watch_parameters."""
    declare(node, 'out_dir', '', 'campaign output folder: batch_NNN.mcap, summary.json, '
            'trajectories/', read_only=True)
    return {'out_dir': (bool, 'is required')}


def declare_timeouts(node, only: tuple | None = None) -> dict:
    """Declares the timeouts (those in `only`, default all) and max_attempts; their checks."""
    defaults = Timeouts()
    checks = {}
    for name, (field, description) in TIMEOUT_PARAMS.items():
        if only is None or name in only:
            declare(node, name, float(getattr(defaults, field)), description)
            checks[name] = POSITIVE
    if only is None:
        declare(node, 'max_attempts', defaults.max_attempts,
                'runs of one batch before the campaign gives up')
        checks['max_attempts'] = (lambda v: v >= 1, 'must be >= 1')
    return checks


def read_timeouts(node) -> Timeouts:
    return Timeouts(**{field: float(node.get_parameter(name).value)
                       for name, (field, _) in TIMEOUT_PARAMS.items()},
                    max_attempts=int(node.get_parameter('max_attempts').value))


def read_setup(node) -> tuple:
    """(config, campaign key, run folder) as a learner reads them when it configures: its
    parameters checked first, the folder made."""
    cfg, auth = read_config(node), read_auth(node)
    check_parameters(node, node.checks)
    out_dir = Path(node.get_parameter('out_dir').value)
    out_dir.mkdir(parents=True, exist_ok=True)
    return cfg, auth, out_dir
