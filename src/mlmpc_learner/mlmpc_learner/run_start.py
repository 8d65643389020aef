"""How the batch engine starts a run on the unit's plant: RESET (/plant/command: the
ISA-88 phase model, mlmpc_core.phase), then START (StartBatch). A RESET the plant refuses
because it is IDLE already is harmless; one it cannot take now defers the start."""
from __future__ import annotations

import time

from mlmpc_core.answers import AnswerStatus, status_of
from mlmpc_interfaces.srv import PlantCommand, StartBatch
from mlmpc_learner.service_call import ServiceCall
from mlmpc_ros import names


class RunStarter:
    """answered(run, status, reason, response) once the start of `run` is decided."""

    def __init__(self, node, auth, answered):
        self.auth, self.answered = auth, answered
        self.reset_call = ServiceCall(node, PlantCommand, names.PLANT_COMMAND)
        self.start_call = ServiceCall(node, StartBatch, names.START_BATCH)

    def ready(self) -> bool:
        return self.reset_call.ready() and self.start_call.ready()

    def forget(self) -> None:
        """Calls of a learner before a reactivation are not waited for."""
        self.reset_call.last = self.start_call.last = None

    def start(self, run) -> None:
        if not self.ready():
            self.answered(run, AnswerStatus.RETRY_LATER, 'no answer: the plant service is not '
                          'up', None)
            return
        req = self.auth.sign(PlantCommand.Request(command='RESET', who='learner',
                                                  batch=run[0], attempt=run[1],
                                                  sequence=time.time_ns()))
        self.reset_call.call(req, lambda f: self._reset(run, f.result()))

    def _reset(self, run, res) -> None:
        if status_of(res) == AnswerStatus.RETRY_LATER:
            self.answered(run, AnswerStatus.RETRY_LATER, '' if res is None else res.reason,
                          None)
            return
        req = self.auth.sign(StartBatch.Request(batch=run[0], attempt=run[1],
                                                scenario_json=''))
        self.start_call.call(req, lambda f: self._started(run, f.result()))

    def _started(self, run, res) -> None:
        self.answered(run, status_of(res), '' if res is None else res.reason, res)
