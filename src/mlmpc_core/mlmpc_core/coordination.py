"""A campaign whose nodes the hosts' agents start, under a coordinator: the beats they
exchange and two rules, plain Python (no rclpy), for the coordinator and the learner.

Every agent and the coordinator beat every BEAT_S on BEAT_TOPIC, signed with the
campaign's key: the host, the sender's identity (PID and start time) and the PID of each
node process it runs now; the coordinator's beat also carries its host timeout.

- `cut_runs`: a host lost while a run is in progress cuts that run (one of its nodes died
  with the agent); the coordinator announces it and the learner aborts the attempt, so
  the batch runs again once the host's nodes are back, as after a node's death.
- `CoordinatorGate`: a learner under a coordinator begins no new run while no beat of
  the coordinator has been heard for its timeout; the run in progress may finish and be
  learned from. The nodes stay alive and idle until a coordinator (`--resume`) is back.
"""
from __future__ import annotations

import json

BEAT_TOPIC = '/campaign/hosts'
BEAT_S = 0.5
COORDINATOR = 'coordinator'


def beat_detail(host: str, agent: str, nodes: dict[str, int], **more) -> str:
    return json.dumps({'host': host, 'agent': agent, 'nodes': nodes, **more})


def read_beat(detail_json: str) -> dict | None:
    """The beat's content, None if it is not one."""
    try:
        doc = json.loads(detail_json)
        return doc if isinstance(doc.get('host'), str) and isinstance(doc.get('nodes'), dict) \
            else None
    except (ValueError, AttributeError):
        return None


def cut_runs(units_on_host: list[str], started: dict[str, tuple],
             done: set[str]) -> dict[str, tuple]:
    """The runs a lost host cuts: for each unit with a node on it whose campaign is not
    done, the run (batch, attempt) its plant last started; a unit none has started yet
    has no run to cut. The learner aborts only the run it is recording, so a run that
    ended before the loss is left alone."""
    return {u: tuple(started[u]) for u in units_on_host
            if u not in done and started.get(u) and started[u][0] > 0}


class CoordinatorGate:
    """Whether a learner may begin a new run: always without a coordinator (timeout_s
    0), else while a beat of its coordinator was heard within timeout_s."""

    def __init__(self, timeout_s: float, now: float):
        if timeout_s < 0:
            raise ValueError(f'coordinator timeout must be >= 0, got {timeout_s!r}')
        self.timeout_s = float(timeout_s)
        self.last = now  # the coordinator was there when it activated the learner

    def heard(self, now: float) -> None:
        self.last = max(self.last, now)

    def open(self, now: float) -> bool:
        return self.timeout_s == 0 or now - self.last <= self.timeout_s
