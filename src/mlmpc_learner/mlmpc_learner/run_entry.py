"""What the live learner adds to a run's summary entry: how the plant ran it and every
fault (mlmpc_core.faults), the keys and order of summary.json."""
from __future__ import annotations

from mlmpc_core.faults import Fault, degraded, run_faults
from mlmpc_core.sequence import merge_counts
from mlmpc_learner.log_tools import UNRECORDED


def run_extra(attempt: int, end: dict, report: dict, learner_drops: dict, results,
              heard: list[Fault], run_started_wall: float, model_update: str,
              log_name: str) -> dict:
    """end: the plant's END detail (truth taken out); report: the MPC's REPORT detail;
    learner_drops: what the learner dropped in the run; results: the ControlResults read
    back from the log; heard: the faults heard while the run ran."""
    dropped = {node: counts for node, counts in (
        ('plant', end.get('dropped')), ('mpc', report.get('dropped')),
        ('learner', learner_drops)) if counts}
    faults = run_faults(heard, end.get('held_samples', []), end.get('late_inputs', []),
                        [k for k, r in enumerate(results) if r.status == UNRECORDED],
                        report.get('joined_at'), dropped, end.get('operator_held', []))
    return {'loop_latency_ms': end.get('loop_latency_ms'),
            'missed_samples': end.get('missed_samples', 0),
            'rejected_inputs': end.get('rejected_inputs', 0),
            # the model this batch ran on: the new one, or the old one kept (and why)
            'model_update': model_update,
            'log': log_name, 'attempt': attempt,
            'faults': [f.to_json() for f in faults],
            'degraded': degraded(faults, run_started_wall),
            'dropped': merge_counts(*dropped.values()),
            # every change of the phase state in the run: time, sample, command, who
            'phase_changes': end.get('phase_changes', [])}
