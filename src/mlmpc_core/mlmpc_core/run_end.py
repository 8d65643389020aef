"""The END event's detail: what a plant reports at the end of a run, the same whether it
is the ROS plant node or the OPC UA plant server (the learner cannot tell which ran)."""
from __future__ import annotations

import numpy as np

from mlmpc_core.trajectory_stats import median_p99


def end_detail(run, truth: dict) -> dict:
    """run: the plant's run counts (latencies_ms, missed, rejected_inputs, held, late,
    operator_held) with its phase machine and drops, whose history and counts are taken;
    truth: the plant's own terms, for the figures (never read by an estimator; the state
    and input trajectories are in the samples already)."""
    lat = run.latencies_ms
    return {'loop_latency_ms': {**median_p99(lat), 'count': len(lat)},
            'loop_latency_samples_ms': lat,
            'missed_samples': run.missed, 'rejected_inputs': run.rejected_inputs,
            'held_samples': run.held, 'late_inputs': run.late,
            'operator_held': run.operator_held,
            'phase_changes': run.phase.take_history(),
            'dropped': run.drops.take(),
            'truth': {key: np.asarray(value).tolist() for key, value in truth.items()
                      if key not in ('x', 'u')}}
