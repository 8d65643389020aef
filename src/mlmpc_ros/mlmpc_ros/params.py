"""The campaign config as a ROS parameter: every node reads the same YAML file (plus
`overrides`), so the three processes agree on the plant, horizon, bounds and method."""
from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult

from mlmpc_core.config import ConfigError, load_config


def declare_config(node) -> dict:
    """Declare `config_file` / `overrides` (read-only) and return the loaded config."""
    node.declare_parameter('config_file', '', ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description='campaign config YAML (mlmpc_core.config keys); empty = defaults'))
    node.declare_parameter('overrides', [''], ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING_ARRAY, read_only=True,
        description='key=value overrides applied after config_file'))
    path = node.get_parameter('config_file').value or None
    overrides = [o for o in node.get_parameter('overrides').value if o]
    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        raise SystemExit(f'{node.get_name()}: bad config: {exc}') from exc


def enforce(node, checks: dict) -> None:
    """Parameter checks {name: (predicate, message)}: the declared values must pass now
    (else SystemExit naming the parameter), and a later change that fails its check is
    refused with the message while the parameter keeps its value."""
    for name, (ok, message) in checks.items():
        if not ok(node.get_parameter(name).value):
            raise SystemExit(f'{node.get_name()}: parameter {name}: {message}')

    def callback(params):
        for p in params:
            if p.name in checks:
                ok, message = checks[p.name]
                if not ok(p.value):
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name}={p.value!r}: {message}')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)
