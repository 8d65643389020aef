"""The campaign config as a ROS parameter: every node reads the same YAML file (plus
`overrides`), so the three processes agree on the plant, horizon, bounds and method."""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult

from mlmpc_core.config import ConfigError, load_config


_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
          list: ParameterType.PARAMETER_STRING_ARRAY}


def declare(node, name: str, default, description: str, *, read_only: bool = False,
            constraints: str = ''):
    """Declare a parameter with a descriptor whose type follows the default's."""
    return node.declare_parameter(name, default, ParameterDescriptor(
        type=_TYPES[type(default)], read_only=read_only, description=description,
        additional_constraints=constraints))


def declare_config_params(node) -> None:
    """Declare `config_file` / `overrides` (read-only)."""
    declare(node, 'config_file', '', 'campaign config YAML (mlmpc_core.config keys); '
            'empty = defaults', read_only=True)
    declare(node, 'overrides', [''], 'key=value overrides applied after config_file',
            read_only=True)


def read_config(node):
    """The config the parameters name, loaded now (a managed node: when it configures).
    ConfigError names the bad key."""
    path = node.get_parameter('config_file').value or None
    overrides = [o for o in node.get_parameter('overrides').value if o]
    return load_config(path, overrides)


def declare_config(node):
    """Declare the config parameters and return the loaded config (SystemExit if bad)."""
    declare_config_params(node)
    try:
        return read_config(node)
    except ConfigError as exc:
        raise SystemExit(f'{node.get_name()}: bad config: {exc}') from exc


def declare_auth_params(node) -> None:
    """Declare `campaign_id` / `auth_key_file` (read-only)."""
    declare(node, 'campaign_id', '', 'campaign this node belongs to; messages of any other '
            'are dropped (empty: any)', read_only=True)
    declare(node, 'auth_key_file', '', 'campaign key (mode 0600) that signs and checks '
            'commands and samples; empty: no checks (a passive learner on a replay)',
            read_only=True)


def read_auth(node):
    """The node's CampaignAuth from its parameters; AuthError if the key is unusable."""
    from .auth import CampaignAuth
    return CampaignAuth.from_files(node.get_parameter('campaign_id').value,
                                   node.get_parameter('auth_key_file').value)


class ParameterRejected(ValueError):
    """A declared parameter value fails its check."""


def check_parameters(node, checks: dict) -> None:
    """The declared values must pass their checks {name: (predicate, message)} now;
    ParameterRejected names the first that does not."""
    for name, (ok, message) in checks.items():
        if not ok(node.get_parameter(name).value):
            raise ParameterRejected(f'parameter {name}: {message}')


def watch_parameters(node, checks: dict) -> None:
    """A later change that fails its check is refused with the message, and the
    parameter keeps its value."""
    def callback(params):
        for p in params:
            if p.name in checks:
                ok, message = checks[p.name]
                if not ok(p.value):
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name}={p.value!r}: {message}')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)


def enforce(node, checks: dict) -> None:
    """check_parameters now (SystemExit naming the parameter), then watch_parameters."""
    try:
        check_parameters(node, checks)
    except ParameterRejected as exc:
        raise SystemExit(f'{node.get_name()}: {exc}') from exc
    watch_parameters(node, checks)
