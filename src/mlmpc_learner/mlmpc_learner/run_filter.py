"""What of what the live learner hears belongs to the record of the run in progress:
signed by the campaign and in sequence (mlmpc_core.sequence). A misfit is dropped and
counted by reason, and changes nothing."""
from __future__ import annotations

import json

from mlmpc_core.sequence import Drops, MeasurementSequence, ProposalSet
from mlmpc_ros import diagnostics, names

UNSIGNED = (names.CLOCK, diagnostics.TOPIC)


class RunFilter:
    def __init__(self, auth, n_samples: int, ny: int, nu: int, recorded_at: float):
        """recorded_at: wall time of the last finished batch's entry (0: none)."""
        self.auth = auth
        self.measurements = MeasurementSequence(n_samples, ny, strict=True)
        self.proposals = ProposalSet(n_samples, nu)
        self.drops = Drops()
        self.restarts_seen: set = set()
        self.recorded_at = recorded_at
        self.follow((0, 0))

    def follow(self, run) -> None:
        """Strictly sample after sample of `run`, each proposal once; (0, 0): no run."""
        self.measurements.follow(run)
        self.proposals.follow(run)

    def fits(self, topic: str, msg, run, recording: bool) -> bool:
        """recording: the run's log is open and the run started or running."""
        if topic in UNSIGNED:
            return True
        reason = self.auth.rejection(msg)
        if not reason:
            if topic in (names.MEASUREMENT, names.CONTROL_INPUT) and not recording:
                # signed samples of a run this learner does not record (one a learner
                # before it started, or the end of one it aborted): the campaign's own
                return False
            if topic == names.MEASUREMENT:
                reason = self.measurements.rejection(msg.batch, msg.attempt, msg.sample,
                                                     len(msg.y))
            elif topic == names.CONTROL_INPUT:
                reason = self.proposals.rejection(msg.batch, msg.attempt, msg.sample,
                                                  len(msg.u))
            elif topic in (names.BATCH_EVENT, names.MPC_EVENT):
                # signed events of other runs are history (transient local), not strays
                return (msg.batch, msg.attempt) == run and recording
            elif topic == names.SUPERVISOR_EVENT:
                return self._new_restart(msg)
        if reason:
            self.drops.add(topic, reason)
            return False
        return True

    def _new_restart(self, msg) -> bool:
        """A restart the record does not hold yet: later than the last finished batch
        (older ones are in its entry already), and heard once."""
        detail = json.loads(msg.detail_json or '{}')
        key = (detail.get('node'), detail.get('pid_new'))
        if key in self.restarts_seen or detail.get('restarted_at_wall', 0) < self.recorded_at:
            return False
        self.restarts_seen.add(key)
        return True
