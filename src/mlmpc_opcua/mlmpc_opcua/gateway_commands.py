"""The gateway's /plant/command: what the graph's batch engine sends a plant behind OPC UA.

The batch engine sends RESET before each START (mlmpc_learner.run_start). The plant server
has no phase state model of its own yet, so the gateway takes RESET as it comes (the
server decides on StartBatch whether a batch may start: none may while one runs there)
and refuses every operator command with that reason; signature and sequence are checked as the plant node checks them.
"""
from __future__ import annotations

from mlmpc_core.phase import Command, CommandSequence, parse_command
from mlmpc_interfaces.srv import PlantCommand
from mlmpc_ros import names
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer


class GatewayCommands:
    def __init__(self, node):
        self.node = node
        self.sequence = CommandSequence()
        node.create_service(PlantCommand, names.PLANT_COMMAND, self.on_command)

    def on_command(self, request, response):
        node = self.node
        response.state_before = response.state = 'RUNNING' if node.running else 'IDLE'
        response.batch, response.attempt, response.sample = node.batch, node.attempt, node.k
        if not node.active:
            return answer(response, RETRY_LATER, f'waiting: the plant is {node.lifecycle_state}')
        who = request.who or '?'
        reason = node.auth.rejection(request) or self.sequence.rejection(who, request.sequence)
        if not reason and parse_command(request.command) != Command.RESET:
            reason = (f'{request.command}: a plant behind OPC UA takes only RESET from the '
                      'graph (the plant server has no phase commands)')
        if reason:
            node.drops.add('command', reason)
            return answer(response, REFUSED, reason)
        self.sequence.accept(who, request.sequence)
        return answer(response, ACCEPTED)
