"""Topic and service names of the graph.

Each name is given canonically, as one unit sees it (`/plant/measurement`); that is also
how it is recorded in the batch logs. A batch unit of a fleet runs its nodes in its own
namespace (`/unit_01`), and `in_unit` puts every graph name there
(`/unit_01/plant/measurement`, `/unit_01/clock`, `/unit_01/diagnostics`): the units
never hear each other. The single campaign's namespace is the root, where the names are
the canonical ones.
"""

MEASUREMENT = '/plant/measurement'  # mlmpc_interfaces/msg/Measurement, every sample
BATCH_EVENT = '/plant/batch_event'  # mlmpc_interfaces/msg/BatchEvent, START / END
CONTROL_INPUT = '/mpc/control_input'  # mlmpc_interfaces/msg/ControlInput, every sample
MODEL = '/learner/model'  # mlmpc_interfaces/msg/ModelUpdate, the model pushed for a batch
LEARNER_EVENT = '/learner/events'  # mlmpc_interfaces/msg/BatchEvent, MODEL_* / CAMPAIGN_DONE
SUPERVISOR_EVENT = '/campaign/events'  # mlmpc_interfaces/msg/BatchEvent, NODE_RESTARTED (launcher)
MPC_EVENT = '/mpc/events'  # mlmpc_interfaces/msg/BatchEvent, REPORT when the MPC closes a batch
CLOCK = '/clock'  # rosgraph_msgs/msg/Clock, published by the plant (sim time)
DIAGNOSTICS = '/diagnostics'  # diagnostic_msgs/msg/DiagnosticArray, every node's health

START_BATCH = '/plant/start_batch'  # mlmpc_interfaces/srv/StartBatch
PLANT_COMMAND = '/plant/command'  # mlmpc_interfaces/srv/PlantCommand, ISA-88 phase commands
UPDATE_MODEL = '/mpc/update_model'  # mlmpc_interfaces/srv/UpdateModel
GET_MODEL = '/learner/get_model'  # mlmpc_interfaces/srv/GetModel, for an MPC that (re)starts

ROLES = ('plant', 'mpc', 'learner')


def status_service(node_name: str) -> str:
    return f'/{node_name}/get_status'  # mlmpc_interfaces/srv/GetStatus


def container_service(process: str) -> str:
    """The lifecycle service of a unit container process ('mpc_2'), for all its nodes."""
    return f'/{process}/change_node_state'  # mlmpc_interfaces/srv/ChangeNodeState


GRAPH = frozenset([MEASUREMENT, BATCH_EVENT, CONTROL_INPUT, MODEL, LEARNER_EVENT,
                   SUPERVISOR_EVENT, MPC_EVENT, CLOCK, DIAGNOSTICS, START_BATCH, PLANT_COMMAND,
                   UPDATE_MODEL, GET_MODEL] + [status_service(r) for r in ROLES])


def unit_namespace(unit: str) -> str:
    """'' or '/' (the single campaign) -> ''; 'unit_01' or '/unit_01' -> '/unit_01'."""
    unit = unit.strip('/')
    return f'/{unit}' if unit else ''


def in_unit(name: str, unit: str) -> str:
    """A graph name as the nodes of `unit` use it; any other name (e.g. /parameter_events,
    /rosout) is left as it is."""
    return unit_namespace(unit) + name if name in GRAPH else name


def node_id(role: str, unit: str = '') -> str:
    """How the launcher and /diagnostics name a node: 'plant', or 'unit_01/plant'."""
    return (unit_namespace(unit) + '/' + role).lstrip('/')
