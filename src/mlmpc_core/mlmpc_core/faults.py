"""What went wrong in a run, as the summary entry records it (`faults`, `degraded`).

A fault is a kind and its detail; `to_json()` is the entry's dict, {'kind': ..., detail}
in the detail's order. The node collects them as it hears them; `run_faults` adds what
the record of the run shows, and `degraded` is the rule of which faults hit the run
that is learned from.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field


class FaultKind(enum.Enum):
    ABORTED_ATTEMPT = 'aborted_attempt'      # an earlier attempt of the batch was cut
    STOPPED_ATTEMPT = 'stopped_attempt'      # an operator STOPped an earlier attempt
    NODE_RESTART = 'node_restart'            # the launcher replaced a node
    MISSING_END = 'missing_end'              # learned without the plant's END
    HELD_SAMPLES = 'held_samples'            # intervals that got the plant's safe input
    OPERATOR_HOLD = 'operator_hold'          # intervals an operator HELD (ISA-88 HELD)
    LATE_INPUTS = 'late_inputs'              # inputs that came after the plant moved on
    UNRECORDED_PROPOSALS = 'unrecorded_proposals'  # applied inputs whose proposal is lost
    MPC_JOINED = 'mpc_joined'                # a (re)started MPC joined mid-batch
    DROPPED_MESSAGES = 'dropped_messages'    # messages dropped by the nodes, by node


# the kinds that mean the run itself ran degraded (NODE_RESTART: only one during the run).
# A batch an operator held is learned from, marked degraded: its samples are the plant's
# true response to the inputs it applied (docs/LEARNING.md); a STOPPED or ABORTED attempt
# is never learned from, and the batch runs again.
DEGRADING = frozenset({FaultKind.HELD_SAMPLES, FaultKind.LATE_INPUTS, FaultKind.MPC_JOINED,
                       FaultKind.MISSING_END, FaultKind.OPERATOR_HOLD})
SET_ASIDE = 'set aside when the campaign was picked up'


@dataclass(frozen=True)
class Fault:
    kind: FaultKind
    detail: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {'kind': self.kind.value, **self.detail}

    @classmethod
    def aborted_attempt(cls, attempt: int, reason: str, log: str, dropped: dict,
                        stopped: bool = False) -> Fault:
        """A cut attempt: aborted (a fault, or ABORT), or stopped by an operator."""
        kind = FaultKind.STOPPED_ATTEMPT if stopped else FaultKind.ABORTED_ATTEMPT
        return cls(kind, {'attempt': attempt, 'reason': reason,
                                               'log': log, 'dropped': dropped})

    @classmethod
    def set_aside(cls, attempt: int, log: str) -> Fault:
        """An attempt a learner before this one left behind (found in the run folder)."""
        return cls(FaultKind.ABORTED_ATTEMPT, {'attempt': attempt, 'log': log,
                                               'reason': SET_ASIDE})

    @classmethod
    def node_restart(cls, detail: dict) -> Fault:
        """detail: the launcher's NODE_RESTARTED event (node, exit code, PIDs, wall time)."""
        return cls(FaultKind.NODE_RESTART, dict(detail))

    @classmethod
    def missing_end(cls, reason: str) -> Fault:
        return cls(FaultKind.MISSING_END, {'reason': reason})

    @classmethod
    def samples(cls, kind: FaultKind, samples: list) -> Fault:
        """HELD_SAMPLES, OPERATOR_HOLD, LATE_INPUTS or UNRECORDED_PROPOSALS at these
        samples."""
        return cls(kind, {'count': len(samples), 'samples': samples})

    @classmethod
    def mpc_joined(cls, sample: int) -> Fault:
        return cls(FaultKind.MPC_JOINED, {'sample': sample})

    @classmethod
    def dropped_messages(cls, by_node: dict) -> Fault:
        """by_node: {node: {reason: count}}, the nodes that dropped any."""
        total = sum(sum(counts.values()) for counts in by_node.values())
        return cls(FaultKind.DROPPED_MESSAGES, {'total': total, 'by_node': by_node})


def run_faults(heard: list[Fault], held: list, late: list, unrecorded: list,
               joined: int | None, dropped: dict, operator_held: list = ()) -> list[Fault]:
    """Every fault of a run: those heard while it ran (in order), then what its record
    shows. An unrecorded proposal does not degrade the run: the MPC ran the sample, only
    its copy was lost."""
    faults = list(heard)
    if held:
        faults.append(Fault.samples(FaultKind.HELD_SAMPLES, held))
    if operator_held:
        faults.append(Fault.samples(FaultKind.OPERATOR_HOLD, list(operator_held)))
    if late:
        faults.append(Fault.samples(FaultKind.LATE_INPUTS, late))
    if unrecorded:
        faults.append(Fault.samples(FaultKind.UNRECORDED_PROPOSALS, unrecorded))
    if joined is not None:
        faults.append(Fault.mpc_joined(joined))
    if dropped:
        faults.append(Fault.dropped_messages(dropped))
    return faults


def degraded(faults: list[Fault], run_started_wall: float) -> bool:
    """The run learned from was itself hit: held or late inputs, an operator hold, an MPC
    that joined, no END, or a node restarted while it ran. A restart before it began (which aborted an
    earlier attempt or came between batches) is in the faults only."""
    return any(f.kind in DEGRADING or (
        f.kind == FaultKind.NODE_RESTART
        and f.detail.get('restarted_at_wall', 0) >= run_started_wall) for f in faults)
