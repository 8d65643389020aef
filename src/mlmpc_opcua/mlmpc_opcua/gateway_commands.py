"""The gateway's /plant/command: the graph's ISA-88 phase commands relayed to the unit's
phase methods on the plant server, which owns the state (mlmpc_core.phase).

Signature, sequence and run are checked as the plant node checks them. The batch
engine's RESET (before each START, mlmpc_learner.run_start) goes on the gateway's own
session (role controller); an operator's HOLD, RESTART, STOP or ABORT on a session of the
operator login (parameters operator_user, operator_password_file), as the server lets
only the operator role call those. The answer's status is the OPC UA status code's
(client.answer_status); its states and reason are the method's outputs.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from asyncua import ua

from mlmpc_core.phase import Command, CommandSequence, parse_command
from mlmpc_core.sequence import start_rejection
from mlmpc_interfaces.srv import PlantCommand
from mlmpc_opcua.client import answer_status, refused_because
from mlmpc_opcua.tags import METHOD_OF
from mlmpc_ros import names
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer

CALL_TIMEOUT_S = 10.0  # an operator's call connects a session of its own first


class GatewayCommands:
    def __init__(self, node):
        self.node = node
        self.sequence = CommandSequence()
        node.create_service(PlantCommand, names.PLANT_COMMAND, self.on_command)

    def _operator_login(self):
        user = self.node.get_parameter('operator_user').value
        if not user:
            return None
        password = self.node.get_parameter('operator_password_file').value
        return dataclasses.replace(self.node.link.cred, user=user,
                                   password_file=Path(password) if password else None)

    def _refusal(self, request, cmd: Command | None) -> str:
        node = self.node
        who = request.who or '?'
        reason = node.auth.rejection(request) or self.sequence.rejection(who, request.sequence)
        run = (int(request.batch), int(request.attempt))
        if reason:
            return reason
        if cmd is None:
            return (f'{request.command!r} is no phase command: '
                    f'{", ".join(c.value for c in Command)}')
        if cmd == Command.START:
            return 'START comes with StartBatch (the batch engine)'
        if cmd == Command.RESET:  # it prepares the run that comes next
            return start_rejection(run, node.last_started)
        if run != (node.batch, node.attempt):
            return (f"not the plant's run: batch {run[0]} attempt {run[1]}, the plant is at "
                    f'batch {node.batch} attempt {node.attempt}')
        if self._operator_login() is None:
            return (f'{cmd.value}: the gateway has no operator login for the plant server '
                    '(parameter operator_user)')
        return ''

    def on_command(self, request, response):
        node = self.node
        response.state_before = response.state = node.phase_state
        response.batch, response.attempt, response.sample = node.batch, node.attempt, node.k
        if not node.active:
            return answer(response, RETRY_LATER, f'waiting: the plant is {node.lifecycle_state}')
        cmd = parse_command(request.command)
        reason = self._refusal(request, cmd)
        if reason:
            node.drops.add('command', reason)
            return answer(response, REFUSED, reason)
        who = request.who or '?'
        self.sequence.accept(who, request.sequence)
        login = None if cmd == Command.RESET else self._operator_login()
        try:
            code, outputs = node.link.call(
                METHOD_OF[cmd], [ua.Variant(who, ua.VariantType.String)], CALL_TIMEOUT_S, login)
        except Exception as exc:  # noqa: BLE001  (the server went away meanwhile)
            code, outputs = 'BadTimeout', []
            reason = f'the plant server did not answer ({exc!r})'
        if len(outputs) == 3:
            response.state_before, response.state, reason = outputs
        status = answer_status(code)
        if status == ACCEPTED:
            node.get_logger().info(f'{cmd.value} by {who} at batch {node.batch}: '
                                   f'{response.state_before} -> {response.state}')
            return answer(response, ACCEPTED)
        return answer(response, status, refused_because(code, reason))
