"""The campaign's batch supervisor: when to push a model, start a batch, close its record,
abort an attempt, give up. Plain Python with explicit states, so it is tested without ROS;
the learner node feeds it what it hears and carries out the actions it returns.

    WAITING_FOR_GRAPH -> PUSHING -> STARTING -> RUNNING -> LEARNING -> PUSHING ... -> DONE
                              ^                    |
                              +---- (abort) -------+          any state -> FAILED

A run is (batch, attempt): an attempt that cannot finish (the plant died, the record has
a gap) is aborted and the batch runs again as the next attempt, from the same model.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

from mlmpc_core.answers import AnswerStatus


class Phase(enum.Enum):
    WAITING_FOR_GRAPH = 'waiting-for-graph'  # services and topics not wired yet
    PUSHING = 'pushing'      # the model for the run is with the MPC; waiting for its answer
    STARTING = 'starting'    # the plant was asked to start the run
    RUNNING = 'running'      # the run's samples come in
    LEARNING = 'learning'    # the node closes the record, summarises, estimates
    ABORTING = 'aborting'    # the node closes the cut record of the run
    DONE = 'done'
    FAILED = 'failed'


@dataclass(frozen=True)
class Action:
    """What the node is to do for run (batch, attempt); the node dispatches on the type."""
    batch: int = 0
    attempt: int = 0
    reason: str = ''


class Push(Action):
    """Open the run's log, publish its model and send it to the MPC."""


class Start(Action):
    """Ask the plant to start the run."""


class Finish(Action):
    """Close the run's record and learn from it (reason: what it lacks, e.g. no END)."""


class Abort(Action):
    """Set the cut run's record aside; the batch runs again."""


class Fail(Action):
    """The campaign gives up, for `reason`."""


class Done(Action):
    """Every batch is learned."""


@dataclass
class Timeouts:
    """Wall seconds. Defaults suit the lockstep graph with the plant's 5 s input timeout."""
    graph_s: float = 30.0        # services and topics wired at start-up
    call_s: float = 5.0          # a service call without an answer is sent again
    retry_s: float = 0.2         # between retries of a start or push that was deferred
    plant_wait_s: float = 120.0  # how long a deferred start or push is retried
    sample_s: float = 15.0       # no sample for this long inside a run: abort the attempt
    end_s: float = 10.0          # after the last sample: wait for the plant's END
    report_s: float = 2.0        # after END: wait for what the MPC sent (report, proposals)
    max_attempts: int = 3


@dataclass
class RunRecord:
    """What the learner holds of one run so far, to tell when its record is complete."""
    n_samples: int
    last_sample: int = -1
    fresh: set = field(default_factory=set)       # samples whose input the plant applied fresh
    proposals: set = field(default_factory=set)   # samples the MPC proposed an input for
    end_at: float | None = None
    report: bool = False       # the MPC's counts of the run
    last_clock: bool = False   # /clock of the last sample (sent after it, on its own topic)
    last_at: float = 0.0

    def all_samples(self) -> bool:
        return self.last_sample >= self.n_samples

    def complete(self, now: float, t: Timeouts) -> bool:
        """Every sample and END are in, and what the MPC sends (the proposals of inputs
        the plant applied, its report) is in too or has had report_s after END: an MPC
        killed after its last input reached the plant takes the rest down with it."""
        if not self.all_samples() or self.end_at is None:
            return False
        if now - self.end_at > t.report_s:
            return True
        return self.report and self.last_clock and self.fresh <= self.proposals


class BatchSupervisor:
    """Decisions of one campaign of `n_batches` batches of `n_samples` samples."""

    def __init__(self, n_batches: int, n_samples: int, timeouts: Timeouts | None = None,
                 batch: int = 1, attempt: int = 1, now: float = 0.0):
        self.B, self.K = int(n_batches), int(n_samples)
        self.t = timeouts or Timeouts()
        self.batch, self.attempt = int(batch), int(attempt)
        self.phase = Phase.WAITING_FOR_GRAPH
        self.since = now             # when the current phase began
        self.sent_at: float | None = None   # an outstanding call
        self.retry_at: float | None = None  # a deferred call
        self.record = RunRecord(self.K, last_at=now)
        self.reason = ''

    @property
    def run(self) -> tuple:
        return self.batch, self.attempt

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase, self.since = phase, now
        self.sent_at = self.retry_at = None

    def _call(self, action: type[Action], phase: Phase, now: float) -> list[Action]:
        if self.phase != phase:
            self._enter(phase, now)
        self.sent_at, self.retry_at = now, None
        if action is Start:  # the run's first samples may come before the plant's answer
            self.record = RunRecord(self.K, last_at=now)
        return [action(self.batch, self.attempt)]

    def _recording(self) -> bool:
        return self.phase in (Phase.STARTING, Phase.RUNNING)

    def _fail(self, reason: str, now: float) -> list[Action]:
        self._enter(Phase.FAILED, now)
        self.reason = reason
        return [Fail(self.batch, self.attempt, reason)]

    def _defer(self, reason: str, now: float) -> list[Action]:
        """A call refused for now: again after retry_s, until plant_wait_s have passed."""
        if now - self.since > self.t.plant_wait_s:
            what = 'model update' if self.phase == Phase.PUSHING else 'batch start'
            return self._fail(f'{what} for batch {self.batch} not taken within '
                              f'{self.t.plant_wait_s:g} s: {reason}', now)
        self.sent_at, self.retry_at = None, now + self.t.retry_s
        return []

    # --- what the node hears -----------------------------------------------------------
    def graph_ready(self, now: float) -> list[Action]:
        if self.phase != Phase.WAITING_FOR_GRAPH:
            return []
        if self.batch > self.B:
            self._enter(Phase.DONE, now)
            return [Done(self.B, 0)]
        return self._call(Push, Phase.PUSHING, now)

    def model_answer(self, status: AnswerStatus, reason: str, now: float) -> list[Action]:
        """The MPC's answer to the push, and its reason ('' = no answer)."""
        if self.phase != Phase.PUSHING or self.sent_at is None:
            return []
        if status == AnswerStatus.RETRY_LATER:
            return self._defer(reason or 'no answer', now)
        # accepted, or rejected for good: the old model is kept, the run goes ahead
        return self._call(Start, Phase.STARTING, now)

    def start_answer(self, status: AnswerStatus, reason: str, now: float) -> list[Action]:
        if self.phase != Phase.STARTING or self.sent_at is None:
            return []
        if status == AnswerStatus.ACCEPTED:
            self._enter(Phase.RUNNING, now)
            self.record.last_at = max(self.record.last_at, now)
            return self._check(now)
        if status == AnswerStatus.RETRY_LATER:
            return self._defer(reason or 'no answer', now)
        return self._fail(f'plant refused batch {self.batch} attempt {self.attempt}: '
                          f'{reason}', now)

    def measurement(self, sample: int, fresh_input: bool, now: float) -> list[Action]:
        """Sample `sample` of the run was recorded; fresh_input: the input of the interval
        before it (sample - 1) was the MPC's, applied in time."""
        if not self._recording():
            return []
        r = self.record
        r.last_sample, r.last_at = int(sample), now
        if fresh_input and sample > 0:
            r.fresh.add(int(sample) - 1)
        return self._check(now)

    def proposal(self, sample: int, now: float) -> list[Action]:
        return self._note(now, lambda record: record.proposals.add(int(sample)))

    def end(self, now: float) -> list[Action]:
        return self._note(now, lambda record: setattr(record, 'end_at', now))

    def report(self, now: float) -> list[Action]:
        return self._note(now, lambda record: setattr(record, 'report', True))

    def clock_of_last_sample(self, now: float) -> list[Action]:
        return self._note(now, lambda record: setattr(record, 'last_clock', True))

    def _note(self, now: float, note) -> list[Action]:
        """note(record) while a run is recorded, then whether the record is complete."""
        if not self._recording():
            return []
        note(self.record)
        return self._check(now)

    def _check(self, now: float) -> list[Action]:
        if self.phase == Phase.RUNNING and self.record.complete(now, self.t):
            self._enter(Phase.LEARNING, now)
            return [Finish(self.batch, self.attempt)]
        return []

    def next_timeout(self) -> float | None:
        """When the running batch's one timeout falls due (no sample for sample_s, no END
        for end_s after the last sample, no report for report_s after END); None in the
        other phases."""
        if self.phase != Phase.RUNNING:
            return None
        r, t = self.record, self.t
        if not r.all_samples():
            return r.last_at + t.sample_s
        if r.end_at is None:
            return r.last_at + t.end_s
        return r.end_at + t.report_s

    def tick(self, now: float) -> list[Action]:
        """Timeouts; the node calls it a few times a second."""
        p = self.phase
        if p == Phase.WAITING_FOR_GRAPH:
            if now - self.since > self.t.graph_s:
                return self._fail(f'plant or MPC services did not appear within '
                                  f'{self.t.graph_s:g} s', now)
            return []
        if p in (Phase.PUSHING, Phase.STARTING):
            action = Push if p == Phase.PUSHING else Start
            if self.retry_at is not None and now >= self.retry_at:
                return self._call(action, p, now)
            if self.sent_at is not None and now - self.sent_at > self.t.call_s:
                return self._defer('no answer', now)
            return []
        if p == Phase.RUNNING:
            r = self.record
            if r.all_samples() and r.end_at is None and now - r.last_at > self.t.end_s:
                # every sample is in but the plant's END never came: learn from the samples
                self._enter(Phase.LEARNING, now)
                return [Finish(self.batch, self.attempt, 'no END from the plant')]
            if r.complete(now, self.t):
                return self._check(now)
            if not r.all_samples() and now - r.last_at > self.t.sample_s:
                self._enter(Phase.ABORTING, now)
                return [Abort(self.batch, self.attempt,
                              f'no sample for {self.t.sample_s:g} s after sample '
                               f'{r.last_sample}')]
        return []

    # --- what the node did -------------------------------------------------------------
    def learned(self, now: float) -> list[Action]:
        """The run's record is closed and learned from: the next batch, or done."""
        if self.phase != Phase.LEARNING:
            return []
        if self.batch >= self.B:
            self._enter(Phase.DONE, now)
            return [Done(self.batch, self.attempt)]
        self.batch, self.attempt = self.batch + 1, 1
        return self._call(Push, Phase.PUSHING, now)

    def aborted(self, now: float) -> list[Action]:
        """The cut record is closed: the batch runs again, as its next attempt."""
        if self.phase != Phase.ABORTING:
            return []
        if self.attempt >= self.t.max_attempts:
            return self._fail(f'batch {self.batch} aborted {self.attempt} times', now)
        self.attempt += 1
        return self._call(Push, Phase.PUSHING, now)

    def abort_now(self, reason: str, now: float) -> list[Action]:
        """The node knows the run cannot finish (e.g. its plant was replaced)."""
        if not self._recording():
            return []
        self._enter(Phase.ABORTING, now)
        return [Abort(self.batch, self.attempt, reason)]

    def fail(self, reason: str, now: float) -> list[Action]:
        if self.phase in (Phase.DONE, Phase.FAILED):
            return []
        return self._fail(reason, now)
