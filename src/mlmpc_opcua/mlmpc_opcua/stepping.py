"""One unit's plant, stepped as the ROS plant node steps it, without ROS: which input a
sample gets (fresh, held, rejected), which requests are refused, and the END detail.

The rule is the plant node's: an input is taken only for the running run's current
sample; one for a sample the plant has passed is refused (counted late if that sample got
the safe input, else a duplicate); a malformed one gets the safe input (REJECTED); a
sample with no input in time gets the safe input (HELD)."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mlmpc_core.plants import make_plant
from mlmpc_core.safe_input import parse_safe_input, safe_input
from mlmpc_core.sequence import Drops, start_rejection
from mlmpc_core.summary import jsonable
from mlmpc_core.trajectory_stats import median_p99

# InputStatus, as mlmpc_interfaces/Measurement numbers them
INPUT_NONE, INPUT_FRESH, INPUT_HELD, INPUT_REJECTED = 0, 1, 2, 3
INPUT_STATUS_NAMES = {INPUT_NONE: 'none', INPUT_FRESH: 'fresh', INPUT_HELD: 'held',
                      INPUT_REJECTED: 'rejected'}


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
        self.running = False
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

    @property
    def missed(self) -> int:
        return len(self.held) - self.rejected_inputs

    def start(self, batch: int, attempt: int, scenario: dict) -> tuple[Sample, dict]:
        """Sample 0 of the run and the START detail; Refused if the plant does not take it."""
        run = (int(batch), int(attempt))
        if self.running:
            raise Refused('BadInvalidState',
                          f'batch {self.batch} attempt {self.attempt} is still running')
        reason = start_rejection(run, self.last_started)
        if reason:
            self.drops.add('start_batch', reason)
            raise Refused('BadInvalidArgument', reason)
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
        self.running = True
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
            raise Refused('BadInvalidState', 'no batch is running')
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
        HELD) and return sample k+1."""
        u, status = self.u_fresh if self.u_fresh is not None else (self.safe(), INPUT_HELD)
        if status != INPUT_FRESH:
            self.held.append(self.k)
        self.u_last = u
        m = self.plant.step(u)
        self.k = int(m.k)
        self.u_fresh = None
        if self.k >= self.K:
            self.running = False
        return self._sample(m, u, status)

    def end_detail(self) -> dict:
        """The END event's detail, as the plant node gives it; resets the batch counts."""
        truth = self.plant.truth(self.batch)
        lat = self.latencies_ms
        detail = {'loop_latency_ms': {**median_p99(lat), 'count': len(lat)},
                  'loop_latency_samples_ms': lat,
                  'missed_samples': self.missed, 'rejected_inputs': self.rejected_inputs,
                  'held_samples': self.held, 'late_inputs': self.late,
                  'dropped': self.drops.take(),
                  'truth': {key: np.asarray(v).tolist() for key, v in truth.items()
                            if key not in ('x', 'u')}}
        self._reset_counts()
        return jsonable(detail)

    def abort(self, reason: str) -> dict:
        """Stop the run holding the safe input (the learner runs the batch again)."""
        self.u_last = self.safe()
        self.running = False
        self.u_fresh = None
        self._reset_counts()
        return {'reason': reason, 'safe_input': self.u_last.tolist()}
