"""The estimator's step between batches, shared by the live and the passive learner."""
from __future__ import annotations


def estimate(estimator, data, ran_on):
    """(the model for batch data.batch + 1, '') from the batch and the model it ran on;
    (None, why) if the estimator failed, so the caller decides what the next batch runs on."""
    try:
        return estimator.update(data, ran_on), ''
    except Exception as exc:  # noqa: BLE001  (an estimator's failure must not end the node)
        return None, f'{type(exc).__name__}: {exc}'
