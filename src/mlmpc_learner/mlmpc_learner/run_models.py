"""The models the live learner holds between batches, and what the MPC runs on."""
from __future__ import annotations

import numpy as np

from mlmpc_learner.estimate import estimate


class RunModels:
    """candidate: (model, memory) for the next run, as estimated; run: what the MPC has
    for the run in progress; ran_on: the model the last finished batch ran on;
    kept_reason: why the run is on an old model kept ('' : it is not)."""

    def __init__(self, estimator, ran_on, candidate=None):
        self.estimator, self.ran_on = estimator, ran_on
        self.candidate = self.run = candidate
        self.kept_reason = ''

    def estimate(self, data) -> str:
        """The candidate after batch `data`, from the model it ran on (the memory: the
        input the plant applied). The estimator's failure ('' : none) keeps that model."""
        model, self.kept_reason = estimate(self.estimator, data, self.ran_on)
        if model is None:
            model = self.ran_on.copy(batch=data.batch + 1)
        self.candidate = (model, np.asarray(data.u, float)[:, 0].copy())
        return self.kept_reason

    def learned(self, data) -> str:
        """Batch `data` is finished: it ran on the run's model; the candidate after it."""
        self.ran_on = self.run[0]
        return self.estimate(data)

    def accepted(self) -> None:
        self.run = self.candidate

    def refused(self, reason: str, batch: int) -> None:
        """The MPC keeps its old model for `batch`, with the candidate's memory."""
        self.kept_reason = reason
        kept = self.ran_on.copy(batch=batch) if self.ran_on is not None \
            else self.estimator.initial_model()
        self.run = (kept, self.candidate[1])

    @property
    def model_update(self) -> str:
        """The summary entry's model_update: the new model, or the old one kept (and why)."""
        return f'kept: {self.kept_reason}' if self.kept_reason else 'accepted'
