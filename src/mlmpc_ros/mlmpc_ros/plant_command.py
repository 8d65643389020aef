"""Send an ISA-88 phase command to a unit's plant (/plant/command), as an operator does:
the plant's run is read from its status first, the request is signed with the campaign
key and carries an increasing sequence. Used by mlmpc-command and the operator screen."""
from __future__ import annotations

import json
import time

from mlmpc_interfaces.srv import GetStatus, PlantCommand
from mlmpc_ros import names


class PlantCommander:
    """Clients of one unit's plant; `send()` blocks until answered (call it off the
    executor's thread, or with a node spun elsewhere)."""

    def __init__(self, node, auth, unit: str = ''):
        self.node, self.auth = node, auth
        self.command = node.create_client(PlantCommand, names.in_unit(names.PLANT_COMMAND, unit))
        self.status = node.create_client(GetStatus,
                                         names.in_unit(names.status_service('plant'), unit))

    def ready(self) -> bool:
        return self.command.service_is_ready() and self.status.service_is_ready()

    def run_of_plant(self, wait) -> tuple[int, int]:
        res = wait(self.status.call_async(GetStatus.Request()))
        attempt = json.loads(res.detail_json or '{}').get('attempt', 0) if res else 0
        return (int(res.batch), int(attempt)) if res else (0, 0)

    def request(self, command: str, who: str, run: tuple[int, int]) -> PlantCommand.Request:
        batch, attempt = run
        if command.strip().upper() == 'RESET':  # it names the run it prepares: the next
            attempt += 1
        return self.auth.sign(PlantCommand.Request(command=command, who=who, batch=batch,
                                                   attempt=attempt, sequence=time.time_ns()))

    def send(self, command: str, who: str, wait):
        """wait(future) -> result or None; returns the answer (None: no answer)."""
        return wait(self.command.call_async(self.request(command, who,
                                                         self.run_of_plant(wait))))
