"""Topic and service names of the graph (absolute, so a node's namespace cannot split it)."""

MEASUREMENT = '/plant/measurement'  # mlmpc_interfaces/msg/Measurement, every sample
BATCH_EVENT = '/plant/batch_event'  # mlmpc_interfaces/msg/BatchEvent, START / END
CONTROL_INPUT = '/mpc/control_input'  # mlmpc_interfaces/msg/ControlInput, every sample
MODEL = '/learner/model'  # mlmpc_interfaces/msg/ModelUpdate, the model pushed for a batch
LEARNER_EVENT = '/learner/events'  # mlmpc_interfaces/msg/BatchEvent, MODEL_* / CAMPAIGN_DONE
SUPERVISOR_EVENT = '/campaign/events'  # mlmpc_interfaces/msg/BatchEvent, NODE_RESTARTED (launcher)
MPC_EVENT = '/mpc/events'  # mlmpc_interfaces/msg/BatchEvent, REPORT when the MPC closes a batch
CLOCK = '/clock'  # rosgraph_msgs/msg/Clock, published by the plant (sim time)

START_BATCH = '/plant/start_batch'  # mlmpc_interfaces/srv/StartBatch
UPDATE_MODEL = '/mpc/update_model'  # mlmpc_interfaces/srv/UpdateModel
GET_MODEL = '/learner/get_model'  # mlmpc_interfaces/srv/GetModel, for an MPC that (re)starts


def status_service(node_name: str) -> str:
    return f'/{node_name}/get_status'  # mlmpc_interfaces/srv/GetStatus
