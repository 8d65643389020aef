"""The ISA-88 (IEC 61512) phase state model of one unit: states, commands, refusals.

The unit's controller (the plant) owns a `PhaseMachine`; the batch engine and operators
send it commands. The table is explicit so it can be read, and walked by a test, whole:

- COMMANDS[state][command] -> the state the command leads to;
- DONE[state] -> where a transient state goes once its action is done (the plant says
  so: `done()`), e.g. HOLDING -> HELD once the safe input is applied.

A command the state does not allow is refused, and the refusal names the state and the
commands it allows. Every change, commanded or done, is kept in `history` with the time,
the sample, the command and who sent it; the summary entry of the run records it.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    IDLE = 'IDLE'
    RUNNING = 'RUNNING'
    HOLDING = 'HOLDING'
    HELD = 'HELD'
    RESTARTING = 'RESTARTING'
    COMPLETING = 'COMPLETING'
    COMPLETE = 'COMPLETE'
    STOPPING = 'STOPPING'
    STOPPED = 'STOPPED'
    ABORTING = 'ABORTING'
    ABORTED = 'ABORTED'


class Command(enum.Enum):
    START = 'START'
    HOLD = 'HOLD'
    RESTART = 'RESTART'
    STOP = 'STOP'
    ABORT = 'ABORT'
    RESET = 'RESET'


S, C = State, Command
COMMANDS: dict[State, dict[Command, State]] = {
    S.IDLE: {C.START: S.RUNNING},
    S.RUNNING: {C.HOLD: S.HOLDING, C.STOP: S.STOPPING, C.ABORT: S.ABORTING},
    S.HOLDING: {C.STOP: S.STOPPING, C.ABORT: S.ABORTING},
    S.HELD: {C.RESTART: S.RESTARTING, C.STOP: S.STOPPING, C.ABORT: S.ABORTING},
    S.RESTARTING: {C.STOP: S.STOPPING, C.ABORT: S.ABORTING},
    S.COMPLETING: {C.ABORT: S.ABORTING},
    S.COMPLETE: {C.RESET: S.IDLE},
    S.STOPPING: {C.ABORT: S.ABORTING},
    S.STOPPED: {C.RESET: S.IDLE},
    S.ABORTING: {},
    S.ABORTED: {C.RESET: S.IDLE},
}
# COMPLETING is no command: a batch in progress reached its last sample (`complete()`)
DONE: dict[State, State] = {
    S.HOLDING: S.HELD, S.RESTARTING: S.RUNNING, S.COMPLETING: S.COMPLETE,
    S.STOPPING: S.STOPPED, S.ABORTING: S.ABORTED,
}
# the states of a batch in progress: the plant integrates, the run is recorded
ACTIVE = frozenset({S.RUNNING, S.HOLDING, S.HELD, S.RESTARTING, S.COMPLETING})
# the states in which the plant applies its safe input, not the MPC's
OPERATOR_HOLD = frozenset({S.HOLDING, S.HELD, S.RESTARTING})
# the end states of a run that is never learned from
CUT = frozenset({S.STOPPED, S.ABORTED})


@dataclass(frozen=True)
class Change:
    """One state change: `command` is None for a transient state that completed."""
    before: State
    after: State
    command: Command | None
    who: str
    sample: int
    time: float

    def to_json(self) -> dict:
        return {'time': self.time, 'sample': self.sample,
                'command': self.command.value if self.command else None, 'who': self.who,
                'before': self.before.value, 'after': self.after.value}


@dataclass(frozen=True)
class Refusal:
    state: State
    command: str
    reason: str


def parse_command(text: str) -> Command | None:
    try:
        return Command(str(text).strip().upper())
    except ValueError:
        return None


class PhaseMachine:
    """One unit's phase state; `command()` returns a Change or a Refusal."""

    def __init__(self, state: State = State.IDLE):
        self.state = state
        self.history: list[Change] = []

    def command(self, cmd: Command | str, who: str, sample: int, time: float) \
            -> Change | Refusal:
        parsed = cmd if isinstance(cmd, Command) else parse_command(cmd)
        options = COMMANDS[self.state]
        if parsed is None or parsed not in options:
            names = ', '.join(c.value for c in options) or 'none'
            what = parsed.value if parsed else repr(str(cmd))
            return Refusal(self.state, what, f'{what} is not allowed in {self.state.value}; '
                                             f'{self.state.value} allows: {names}')
        return self._go(options[parsed], parsed, who, sample, time)

    def done(self, who: str, sample: int, time: float) -> Change | None:
        """The transient state's action is done: on to the state it leads to."""
        after = DONE.get(self.state)
        return None if after is None else self._go(after, None, who, sample, time)

    def complete(self, who: str, sample: int, time: float) -> Change | None:
        """The batch reached its last sample: -> COMPLETING (then done()). A batch's time
        is fixed, so a held batch completes too."""
        if self.state not in ACTIVE or self.state == State.COMPLETING:
            return None
        return self._go(State.COMPLETING, None, who, sample, time)

    def _go(self, after: State, cmd, who: str, sample: int, time: float) -> Change:
        change = Change(self.state, after, cmd, str(who), int(sample), float(time))
        self.state = after
        self.history.append(change)
        return change

    def take_history(self) -> list[dict]:
        """The changes since the last take, as the summary entry records them."""
        out, self.history = [c.to_json() for c in self.history], []
        return out


def cut_detail(phase: PhaseMachine, stopped: bool, who: str, sample: int, reason: str,
               safe_input, operator_held) -> dict:
    """The STOPPED / ABORTED event's detail once the machine reached that state: what the
    learner keeps of a cut run, from any plant that owns a machine."""
    verb = 'stopped' if stopped else 'aborted'
    return {'reason': reason or f'{verb} by {who} at sample {sample}',
            'state': phase.state.value, 'safe_input': [float(v) for v in safe_input],
            'operator_held': list(operator_held), 'phase_changes': phase.take_history()}


class CommandSequence:
    """Each sender's commands in increasing `sequence`: a copy played back is refused."""

    def __init__(self):
        self.last: dict[str, int] = {}

    def rejection(self, who: str, sequence: int) -> str:
        last = self.last.get(who)
        if last is not None and int(sequence) <= last:
            return f'out of sequence: {sequence} from {who!r}, last was {last}'
        return ''

    def accept(self, who: str, sequence: int) -> None:
        self.last[who] = int(sequence)
