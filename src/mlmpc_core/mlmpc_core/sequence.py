"""Which messages fit a node's place in the campaign: (batch, attempt, sample) checks.

A batch may run more than once (an attempt aborted by a fault runs again), so a run is
the pair (batch, attempt), ordered lexicographically. Every check returns '' when the
message fits, or the reason it is dropped; a dropped message never changes the state.
`Drops` counts the reasons, so the counts can go into the batch's summary entry.
"""
from __future__ import annotations

from collections import Counter

Run = tuple  # (batch, attempt)


class Drops:
    """Dropped messages by kind and reason, since the last `take()`."""

    def __init__(self):
        self._counts: Counter = Counter()

    def add(self, kind: str, reason: str) -> None:
        self._counts[f'{kind}: {_reason_class(reason)}'] += 1

    def total(self) -> int:
        return sum(self._counts.values())

    def take(self) -> dict:
        out, self._counts = dict(self._counts), Counter()
        return out


def _reason_class(reason: str) -> str:
    # counts group by the kind of problem, not by the sample it happened at
    return reason.split(':', 1)[0]


def merge_counts(*counts: dict) -> dict:
    total: Counter = Counter()
    for c in counts:
        total.update(c or {})
    return dict(total)


class MeasurementSequence:
    """The measurements of one run, each sample at most once and in increasing order.

    strict: every sample follows the one before (a recorder: the plant never skips one);
    otherwise samples may be skipped (a controller that was away rejoins further on)."""

    def __init__(self, n_samples: int, ny: int, strict: bool):
        self.K, self.ny, self.strict = int(n_samples), int(ny), strict
        self.run: Run | None = None
        self.last = -1

    def follow(self, run: Run, last: int = -1) -> None:
        """From now on accept the samples of `run` after `last`."""
        self.run, self.last = tuple(run), int(last)

    def rejection(self, batch: int, attempt: int, sample: int, ny: int) -> str:
        if sample > self.K:
            return f'sample out of range: {sample} > {self.K}'
        if ny != self.ny:
            return f'wrong size: {ny} outputs, the plant has {self.ny}'
        if self.run is None:
            return f'no run followed: batch {batch} attempt {attempt}'
        run = (batch, attempt)
        if run != self.run:
            when = 'from the past' if run < self.run else 'from the future'
            return (f'{when}: batch {batch} attempt {attempt}, following batch '
                    f'{self.run[0]} attempt {self.run[1]}')
        if sample <= self.last:
            return f'duplicate or past sample: {sample}, last was {self.last}'
        if self.strict and sample != self.last + 1:
            return f'from the future: sample {sample}, expected {self.last + 1}'
        return ''

    def opens_run(self, batch: int, attempt: int, sample: int) -> bool:
        """Sample 0 of a later run than the one followed: a controller begins it."""
        return sample == 0 and (self.run is None or (batch, attempt) > self.run)

    def accept(self, sample: int) -> None:
        self.last = int(sample)


class ProposalSet:
    """The MPC's proposals of one run, each sample at most once (late ones included:
    they are what the MPC proposed, and the applied input says they were not used)."""

    def __init__(self, n_samples: int, nu: int):
        self.K, self.nu = int(n_samples), int(nu)
        self.run: Run | None = None
        self.seen: set[int] = set()

    def follow(self, run: Run) -> None:
        self.run, self.seen = tuple(run), set()

    def rejection(self, batch: int, attempt: int, sample: int, nu: int) -> str:
        if sample >= self.K:
            return f'sample out of range: {sample} >= {self.K}'
        if nu != self.nu:
            return f'wrong size: {nu} inputs, the plant has {self.nu}'
        if self.run is None or (batch, attempt) != self.run:
            return f'not the running batch: batch {batch} attempt {attempt}'
        if sample in self.seen:
            return f'duplicate sample: {sample}'
        return ''

    def accept(self, sample: int) -> None:
        self.seen.add(int(sample))


def start_rejection(run: Run, last_started: Run | None) -> str:
    """Whether a plant that last started `last_started` (None: a fresh plant) may start
    `run`: the next batch (at any attempt: an earlier one may have been aborted before it
    reached the plant), or a new attempt of the same batch. A fresh plant takes any run:
    it joins a campaign in progress (restart, resume)."""
    batch, attempt = run
    if batch < 1 or attempt < 1:
        return f'batch {batch} attempt {attempt}: both start at 1'
    if last_started is None:
        return ''
    last_batch, last_attempt = last_started
    if batch == last_batch + 1:
        return ''
    if batch == last_batch and attempt > last_attempt:
        return ''
    return (f'out of sequence: batch {batch} attempt {attempt} after batch {last_batch} '
            f'attempt {last_attempt}')


def model_run_rejection(run: Run, current: Run | None, expected_batch: int) -> str:
    """Whether an MPC that runs (or last ran) `current` may take a model for `run`: the
    next batch, or a new attempt of the current one; before its first batch, the batch
    it expects (1, or where the learner says the campaign stands)."""
    batch, attempt = run
    if current is None:
        if batch != expected_batch:
            return f'model is for batch {batch}, expected batch {expected_batch}'
        return ''
    if batch == current[0] + 1 or (batch == current[0] and attempt > current[1]):
        return ''
    return (f'model is for batch {batch} attempt {attempt}, expected batch '
            f'{current[0] + 1} or a new attempt of batch {current[0]}')
