"""Where the graph's node executables are, in the built workspace (ament index)."""
from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import get_package_prefix

# name -> (package, executable)
GRAPH = {
    'plant': ('mlmpc_plant', 'plant_node'),
    'mpc': ('mlmpc_controller', 'mpc_node'),
    'learner': ('mlmpc_learner', 'learner_node'),
}
# the plant's place when the plant is behind OPC UA (plant.interface: opcua)
GATEWAY = ('mlmpc_opcua', 'gateway_node')


def graph_node(role: str, cfg) -> tuple[str, str]:
    """(package, executable) of `role` for a campaign with settings cfg."""
    if role == 'plant' and cfg.plant.interface == 'opcua':
        return GATEWAY
    return GRAPH[role]


def executable(package: str, name: str) -> str:
    path = Path(get_package_prefix(package)) / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: build the workspace (scripts/setup.sh)')
    return str(path)
