"""The plant's side of the ISA-88 phase state model (mlmpc_core.phase): the plant owns the
unit's state, serves /plant/command and reports every change as a PHASE event.

- HOLD: the plant applies its safe input from the current sample on (input status
  INPUT_OPERATOR_HOLD); the process keeps evolving. In lockstep the plant advances a held
  sample every `held_sample_s` wall seconds by itself; in realtime at its period.
- RESTART: the next sample is still held; from it the MPC's inputs are applied again.
- STOP: the run ends early in a controlled way (the safe input is held); STOPPED.
- ABORT: the run is cut at once; ABORTED, as a fault abort.
- RESET: back to IDLE, where StartBatch (START) is taken. It names the run it prepares
  (the next one); every other command names the run in progress. Either way a captured
  command is void for any other run.
"""
from __future__ import annotations

import json
import time

from mlmpc_core.phase import CUT, OPERATOR_HOLD, Change, Command, CommandSequence, \
    PhaseMachine, Refusal, State, cut_detail, parse_command
from mlmpc_core.sequence import start_rejection
from mlmpc_interfaces.msg import BatchEvent, Measurement
from mlmpc_ros.answer import ACCEPTED, REFUSED, RETRY_LATER, answer


class PhaseCommands:
    """Mixin of PlantNode: the phase machine and the command service."""

    def _init_phase(self) -> None:
        self.phase = PhaseMachine()
        self.command_sequence = CommandSequence()

    @property
    def held_by_operator(self) -> bool:
        return self.phase.state in OPERATOR_HOLD

    def _changed(self, change: Change | None) -> None:
        if change is not None:
            self._event(BatchEvent.PHASE, json.dumps(change.to_json()))

    def _phase_step(self, how) -> None:
        """how: the machine's done or complete, which the plant itself reports."""
        self._changed(how('plant', self.k, time.time()))

    def on_command(self, request, response):
        response.state_before = response.state = self.phase.state.value
        response.batch, response.attempt, response.sample = self.batch, self.attempt, self.k
        if not self.active:
            return answer(response, RETRY_LATER, f'waiting: the plant is {self.lifecycle_state}')
        who = request.who or '?'
        reason = self.auth.rejection(request) or self.command_sequence.rejection(
            who, request.sequence)
        cmd = parse_command(request.command)
        run = (int(request.batch), int(request.attempt))
        if not reason and cmd == Command.RESET:  # it prepares the run that comes next
            reason = start_rejection(run, self.last_started)
        elif not reason and run != (self.batch, self.attempt):
            reason = (f'not the plant\'s run: batch {run[0]} attempt {run[1]}, the plant '
                      f'is at batch {self.batch} attempt {self.attempt}')
        if not reason and cmd == Command.START:
            reason = 'START comes with StartBatch (the batch engine)'
        if reason:
            self.drops.add('command', reason)
            return answer(response, REFUSED, reason)
        self.command_sequence.accept(who, request.sequence)
        out = self.phase.command(cmd or request.command, who, self.k, time.time())
        if isinstance(out, Refusal):
            return answer(response, REFUSED, out.reason)
        self._changed(out)
        self.get_logger().info(f'{out.command.value} by {who} at batch {self.batch} sample '
                               f'{self.k}: {out.before.value} -> {out.after.value}')
        act = {Command.HOLD: self._hold, Command.STOP: self._cut, Command.ABORT: self._cut}
        if cmd in act:
            act[cmd](who)
        response.state = self.phase.state.value
        return answer(response, ACCEPTED)

    def _hold(self, _who: str) -> None:
        """HOLDING -> HELD: from this sample on the plant applies its safe input."""
        self._phase_step(self.phase.done)
        if self.lockstep:  # the plant paces the held samples itself
            self._replace_timer(self.get_parameter('held_sample_s').value, self.on_held_tick)

    def on_held_tick(self) -> None:
        if not self.running or not self.held_by_operator:
            return
        self._advance(self._safe_input(), Measurement.INPUT_OPERATOR_HOLD)

    def _rejoined(self) -> None:
        """RESTARTING -> RUNNING at the sample just reached: the MPC's inputs from it."""
        self._phase_step(self.phase.done)
        if self.lockstep:
            self._replace_timer(self.get_parameter('input_timeout_s').value,
                                self.on_input_timeout)

    def _cut(self, who: str, reason: str = '') -> None:
        """STOPPING / ABORTING: the plant holds its safe input and the run ends here."""
        stopping = self.phase.state == State.STOPPING
        self.u_last = self._safe_input()
        self._stop()
        self._phase_step(self.phase.done)
        detail = cut_detail(self.phase, stopping, who, self.k, reason, self.u_last,
                            self.operator_held)
        self._event(BatchEvent.STOPPED if stopping else BatchEvent.ABORTED, json.dumps(detail))
        self._reset_counts()

    def _start_allowed(self) -> str:
        if self.phase.state != State.IDLE:
            hint = ': RESET first' if self.phase.state in CUT | {State.COMPLETE} else ''
            return f'the plant is {self.phase.state.value}{hint}'
        return ''
