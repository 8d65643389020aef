"""Filling a service answer of the graph: its status (mlmpc_core.answers.AnswerStatus),
its reason for people, and the srv's bool that says the same as status == ACCEPTED."""
from __future__ import annotations

from mlmpc_core.answers import AnswerStatus

ACCEPTED, RETRY_LATER, REFUSED = AnswerStatus
BOOL_FIELDS = ('accepted', 'ok', 'success')  # StartBatch, UpdateModel / GetModel / ChangeNodeState


def answer(response, status: AnswerStatus, reason: str = ''):
    response.status = int(status)
    response.reason = reason
    for flag in BOOL_FIELDS:
        if hasattr(response, flag):
            setattr(response, flag, status == ACCEPTED)
    return response
