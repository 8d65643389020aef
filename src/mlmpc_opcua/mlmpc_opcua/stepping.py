"""One unit's plant, stepped as the ROS plant node steps it, without ROS: which input a
sample gets (fresh, held, rejected), which requests are refused, and the END detail.

The rule is the plant node's: an input is taken only for the running run's current
sample; one for a sample the plant has passed is refused (counted late if that sample got
the safe input, else a duplicate); a malformed one gets the safe input (REJECTED); a
sample with no input in time gets the safe input (HELD).

The unit's ISA-88 phase state is the plant node's too (mlmpc_core.phase): while an
operator holds the unit (HOLDING, HELD, RESTARTING) every interval gets the safe input
(OPERATOR_HOLD) and the process keeps evolving; RESTART rejoins at the next sample; STOP
and ABORT cut the run (STOPPED, ABORTED); START from IDLE only, so RESET comes first.
Every change is kept for the unit's PHASE events (`take_changes`)."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mlmpc_core.phase import ACTIVE, OPERATOR_HOLD, Change, Command, PhaseMachine, \
    Refusal, State, cut_detail
from mlmpc_core.plants import make_plant
from mlmpc_core.safe_input import parse_safe_input, safe_input
from mlmpc_core.sequence import Drops, start_rejection
from mlmpc_core.summary import jsonable
from mlmpc_core.run_end import end_detail

# InputStatus, as mlmpc_interfaces/Measurement numbers them
INPUT_NONE, INPUT_FRESH, INPUT_HELD, INPUT_REJECTED, INPUT_OPERATOR_HOLD = 0, 1, 2, 3, 4
INPUT_STATUS_NAMES = {INPUT_NONE: 'none', INPUT_FRESH: 'fresh', INPUT_HELD: 'held',
                      INPUT_REJECTED: 'rejected', INPUT_OPERATOR_HOLD: 'operator_hold'}
# a refusal by the phase state; a batch still in progress (it ends by itself: ask again)
BAD_STATE, IN_PROGRESS = 'BadInvalidState', 'BadTransactionPending'


class Refused(Exception):
    """A request the plant does not take; `code` is the OPC UA status code's name."""

    def __init__(self, code: str, reason: str):
        super().__init__(reason)
        self.code = code


@dataclass(frozen=True)
class Sample:
    """What a unit publishes at sample k: the measurement and the interval before it."""
    batch: int
    attempt: int
    k: int
    t: float  # minutes from batch start
    y: np.ndarray
    x: np.ndarray
    u_applied: np.ndarray | None  # None at k = 0
    input_status: int


class UnitStepper:
    def __init__(self, cfg, safe_input_spec: str = 'hold'):
        m = cfg.mpc
        self.u_bounds = (float(m.u_min), float(m.u_max))
        self.du_bounds = (float(m.du_min), float(m.du_max))
        self.u_init = float(m.u_init)
        self.target = parse_safe_input(safe_input_spec, *self.u_bounds)
        self.plant = make_plant(cfg)
        self.K = self.plant.n_samples
        self.dt = float(self.plant.dt)
        self.batch = self.attempt = self.k = 0
        self.last_started = None  # (batch, attempt); None: a fresh plant
        self.phase = PhaseMachine()
        self.changes: list[Change] = []  # not yet reported as PHASE events
        self.u_last = np.array([self.u_init])
        self.u_fresh = None  # (u, status) taken for the current sample
        self.published_at = 0.0
        self.drops = Drops()
        self.passed_requests = 0  # refused: for a sample the plant had passed (all batches)
        self._reset_counts()

    def _reset_counts(self) -> None:
        self.latencies_ms: list[float] = []
        self.held: list[int] = []
        self.late: list[int] = []
        self.rejected_inputs = 0
        self.operator_held: list[int] = []  # intervals an operator held (ISA-88 HELD)

    @property
    def running(self) -> bool:
        return self.phase.state in ACTIVE

    @property
    def held_by_operator(self) -> bool:
        return self.phase.state in OPERATOR_HOLD

    def _go(self, change: Change | None) -> None:
        if change is not None:
            self.changes.append(change)

    def take_changes(self) -> list[Change]:
        out, self.changes = self.changes, []
        return out

    @property
    def missed(self) -> int:
        return len(self.held) - self.rejected_inputs

    def start(self, batch: int, attempt: int, scenario: dict) -> tuple[Sample, dict]:
        """Sample 0 of the run and the START detail; Refused if the plant does not take it."""
        run = (int(batch), int(attempt))
        if self.running:
            raise Refused(IN_PROGRESS,
                          f'batch {self.batch} attempt {self.attempt} is still running')
        reason = start_rejection(run, self.last_started)
        if reason:
            self.drops.add('start_batch', reason)
            raise Refused('BadInvalidArgument', reason)
        if self.phase.state != State.IDLE:
            # not now, as the ROS plant answers it: the batch engine's next try RESETs first
            raise Refused(IN_PROGRESS, f'the plant is {self.phase.state.value}: RESET first')
        if not isinstance(scenario, dict):
            raise Refused('BadInvalidArgument', 'scenario_json must be a JSON object')
        try:
            m0 = self.plant.start_batch(run[0], **scenario)
        except (ValueError, TypeError) as exc:
            raise Refused('BadInvalidArgument', f'cannot start batch: {exc}')
        self.batch, self.attempt = run
        self.last_started = run
        self.k = 0
        self.u_last = np.array([self.u_init])
        self.u_fresh = None
        self._go(self.phase.command(Command.START, 'learner', 0, time.time()))
        theta = float(self.plant.theta)
        detail = {'scenario': scenario, 'theta': theta if np.isfinite(theta) else None}
        return self._sample(m0, None, INPUT_NONE), detail

    def _sample(self, m, u_applied, status) -> Sample:
        self.published_at = time.perf_counter()
        return Sample(self.batch, self.attempt, int(m.k), float(m.t), np.ravel(m.y),
                      np.ravel(m.x), None if u_applied is None else np.ravel(u_applied),
                      status)

    def request(self, k: int, u) -> int:
        """Take the input for sample k: INPUT_FRESH, or INPUT_REJECTED (malformed: the
        safe input is taken instead). Refused when it is not for the current sample."""
        if not self.running:
            raise Refused(BAD_STATE, 'no batch is running')
        if k > self.k:
            self.drops.add('control_input', f'from the future: sample {k}')
            raise Refused('BadInvalidTimestamp',
                          f'from the future: sample {k}, the plant is at {self.k}')
        if k < self.k or self.u_fresh is not None:
            self.passed_requests += 1
            if k in self.held and k not in self.late:
                self.late.append(int(k))
            else:
                self.drops.add('control_input', f'duplicate: sample {k} already had its input')
            raise Refused('BadInvalidTimestamp',
                          f'sample {k} has passed (or has its input); the plant is at {self.k}')
        if self.held_by_operator:  # proposed before the MPC saw the hold
            self.drops.add('control_input', f'held by the operator: sample {k}')
            raise Refused(BAD_STATE, f'held by the operator: sample {k}')
        u = np.asarray(u, dtype=float).ravel()
        status = INPUT_FRESH
        if u.shape != self.u_last.shape or not np.all(np.isfinite(u)):
            self.rejected_inputs += 1
            u, status = self.safe(), INPUT_REJECTED
        self.latencies_ms.append((time.perf_counter() - self.published_at) * 1e3)
        self.u_fresh = (u, status)
        return status

    def safe(self) -> np.ndarray:
        return safe_input(self.target, self.u_last, self.u_bounds, self.du_bounds)

    def advance(self) -> Sample:
        """Integrate over sample k with the input taken for it (else the safe input,
        HELD; while an operator holds the unit, its safe input) and return sample k+1."""
        if self.held_by_operator:
            u, status = self.safe(), INPUT_OPERATOR_HOLD
            self.operator_held.append(self.k)
        else:
            u, status = self.u_fresh if self.u_fresh is not None else (self.safe(),
                                                                       INPUT_HELD)
            if status != INPUT_FRESH:
                self.held.append(self.k)
        self.u_last = u
        m = self.plant.step(u)
        self.k = int(m.k)
        self.u_fresh = None
        if self.k >= self.K:  # the batch's time is up: COMPLETING -> COMPLETE
            self._go(self.phase.complete('plant', self.k, time.time()))
            self._go(self.phase.done('plant', self.k, time.time()))
        elif self.phase.state == State.RESTARTING:  # the MPC's inputs from this sample
            self._go(self.phase.done('plant', self.k, time.time()))
        return self._sample(m, u, status)

    def end_detail(self) -> dict:
        """The END event's detail, as the plant node gives it; resets the batch counts."""
        detail = end_detail(self, self.plant.truth(self.batch))
        self._reset_counts()
        return jsonable(detail)

    def command(self, cmd: Command, who: str) -> tuple[str, dict] | None:
        """An operator's HOLD, RESTART, STOP, ABORT or a RESET; Refused (BAD_STATE, the
        machine's reason naming the state and what it allows) if the state does not
        allow it. Returns the run's cut event (STOPPED / ABORTED, detail) or None."""
        out = self.phase.command(cmd, who, self.k, time.time())
        if isinstance(out, Refusal):
            raise Refused(BAD_STATE, out.reason)
        self._go(out)
        if cmd == Command.HOLD:  # HOLDING -> HELD: the safe input from this sample on
            self._go(self.phase.done('plant', self.k, time.time()))
        if cmd in (Command.STOP, Command.ABORT):
            return self._cut(who)
        return None

    def abort(self, who: str, reason: str) -> tuple[str, dict] | None:
        """ABORT a run in progress (the server is stopping); None if none is."""
        if not self.running:
            return None
        self._go(self.phase.command(Command.ABORT, who, self.k, time.time()))
        return self._cut(who, reason)

    def _cut(self, who: str, reason: str = '') -> tuple[str, dict]:
        """STOPPING / ABORTING: the safe input is held and the run ends here."""
        stopped = self.phase.state == State.STOPPING
        self.u_last = self.safe()
        self.u_fresh = None
        self._go(self.phase.done('plant', self.k, time.time()))
        detail = cut_detail(self.phase, stopped, who, self.k, reason, self.u_last,
                            self.operator_held)
        self._reset_counts()
        return ('STOPPED' if stopped else 'ABORTED'), detail
