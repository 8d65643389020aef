"""Filling a service answer of the graph: its status (mlmpc_core.answers.AnswerStatus),
its reason for people, and the srv's bool that says the same as status == ACCEPTED."""
from __future__ import annotations

from mlmpc_core.answers import AnswerStatus
from mlmpc_ros import names

ACCEPTED, RETRY_LATER, REFUSED = AnswerStatus
BOOL_FIELDS = ('accepted', 'ok', 'success')  # StartBatch, UpdateModel / GetModel / ChangeNodeState


def answer(response, status: AnswerStatus, reason: str = ''):
    response.status = int(status)
    response.reason = reason
    for flag in BOOL_FIELDS:
        if hasattr(response, flag):
            setattr(response, flag, status == ACCEPTED)
    return response


def loop_unwired(plant, pub_meas) -> str:
    """Why a plant (the node or the OPC UA gateway) must not start a batch yet: its
    measurements' subscribers (parameter min_measurement_subscribers) or a publisher of
    the control input not discovered; '' once the loop is wired."""
    need = plant.get_parameter('min_measurement_subscribers').value
    have = pub_meas.get_subscription_count()
    if have < need:
        return f'waiting for subscribers on {names.MEASUREMENT}: {have} of {need}'
    if plant.count_publishers(names.CONTROL_INPUT) < 1:
        return f'waiting for a publisher on {names.CONTROL_INPUT}'
    return ''
