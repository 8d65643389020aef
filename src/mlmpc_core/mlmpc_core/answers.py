"""The status every service answer of the graph carries next to its reason text.

The values are the constants of each .srv answer (mlmpc_interfaces/srv: ACCEPTED,
RETRY_LATER, REFUSED), so a caller decides on the status and the reason stays free
text for people.
"""
from __future__ import annotations

import enum


class AnswerStatus(enum.IntEnum):
    ACCEPTED = 0
    RETRY_LATER = 1  # not now: a node starting up, a batch still ending, no answer yet
    REFUSED = 2      # for good: asking again gets the same answer


def status_of(response) -> AnswerStatus:
    """A service answer's status; no answer at all (None) is one to ask again for."""
    return AnswerStatus.RETRY_LATER if response is None else AnswerStatus(response.status)
