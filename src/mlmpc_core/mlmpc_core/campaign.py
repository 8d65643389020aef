"""The offline batch loop of Algorithm 2 and the per-batch pieces the ROS nodes reuse.

    model = learner.initial_model()
    for batch in 1..B:
        ctrl.start_batch(model); m = plant.start_batch(batch)
        for k in 0..K-1: res = control(ctrl, m); m = plant.step(res.u)
        ctrl.end_batch()
        data = BatchData(...)                 # measured data only
        entry = batch_entry(data, model, control_stats(results), method)
        model = learner.update(data, model)   # model for batch + 1

The ROS campaign runs the same sequence across processes and builds its summary with the
same `batch_entry` / `write_summary` / `write_trajectory`, so both give the same files.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .controllers import control
from .data import BatchData, ControlResult, LpvModel, Measurement
from .methods import make_controller, make_learner
from .plants import make_plant
from .reference import reference_trajectory
from .summary import batch_entry, control_stats, write_summary, write_trajectory

__all__ = ['run_offline', 'run_batch', 'batch_data', 'batch_entry', 'control_stats',
           'CampaignRecorder']


def batch_data(batch: int, dt: float, measurements: list[Measurement], inputs,
               reference) -> BatchData:
    """BatchData of one finished batch from its K+1 measurements and K applied inputs."""
    ref = np.asarray(reference, dtype=float).reshape(len(measurements), -1)
    return BatchData(batch=int(batch), dt=float(dt),
                     t=np.array([m.t for m in measurements], dtype=float),
                     y=np.array([np.asarray(m.y, float).reshape(-1) for m in measurements]),
                     x=np.array([np.asarray(m.x, float).reshape(-1) for m in measurements]),
                     u=np.array([np.asarray(u, float).reshape(-1) for u in inputs]),
                     reference=ref)


def run_batch(plant, ctrl, model: LpvModel, batch: int, reference) -> tuple[BatchData,
                                                                           list[ControlResult]]:
    """One batch of Algorithm 2 step 6: the controller with `model` on the plant."""
    ctrl.start_batch(model)
    m = plant.start_batch(batch)
    meas, results = [m], []
    for _ in range(plant.n_samples):
        res = control(ctrl, m)
        results.append(res)
        m = plant.step(res.u)
        meas.append(m)
    ctrl.end_batch()
    return batch_data(batch, plant.dt, meas, [r.u for r in results], reference), results


class CampaignRecorder:
    """Writes summary.json after every batch (atomically) and the batch's .npz."""

    def __init__(self, cfg, out_dir, entries: list[dict] | None = None):
        """entries: those of the batches already done (a campaign picked up again)."""
        self.cfg = cfg
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.method = cfg.learner.method
        self.entries: list[dict] = list(entries or [])
        self.warm_start: dict | None = None  # where batch 1's model and memory came from

    def record(self, data: BatchData, model: LpvModel, results: list[ControlResult],
               truth: dict | None = None, ctrl_extra: dict | None = None,
               extra: dict | None = None) -> dict:
        """truth: the plant's (plant.truth): its theta and true output y give theta_true
        and error_norm_true, for the summary only. extra: further top-level fields of the
        entry (the ROS loop latency, misses)."""
        fields = dict(extra or {})
        if self.warm_start is not None and data.batch == 1:
            fields['warm_start'] = self.warm_start
        if ctrl_extra:
            fields['controller'] = ctrl_extra
        y_true = None if truth is None else truth.get('y')
        entry = batch_entry(data, model, control_stats(results), self.method, fields, y_true)
        if truth is not None and 'theta' in truth:
            entry['theta_true'] = float(truth['theta'])
        self.entries.append(entry)
        if self.cfg.output.trajectories:
            write_trajectory(self.out_dir, data, model, results, truth)
        write_summary(self.out_dir, self.cfg, self.method, self.entries)
        return entry

    def finish(self) -> None:
        if self.cfg.output.figures:
            from .case_study import make_figures
            make_figures(self.out_dir, self.cfg.output.tracking_batches)


def run_offline(cfg, out_dir, progress=None, plant=None) -> list[dict]:
    """Run cfg.batches batches of Algorithm 2; returns the summary entries.

    progress(batch, n_batches, entry) is called after every batch; plant, if given, is
    used instead of make_plant(cfg) (an experiment's wrapped plant)."""
    plant = make_plant(cfg) if plant is None else plant
    ctrl = make_controller(cfg)
    learner = make_learner(cfg)
    reference = reference_trajectory(cfg)
    assert plant.n_samples == cfg.n_samples
    model, origin = learner.initial_model(), None
    if cfg.learner.warm_start is not None:  # refused (WarmStartError) before any file
        from .warm_start import load_offline
        ws = load_offline(cfg)
        model, origin = ws.model, ws.source
        ctrl.set_memory(ws.u_prev)
    rec = CampaignRecorder(cfg, out_dir)
    rec.warm_start = origin
    B = int(cfg.batches)
    for batch in range(1, B + 1):
        data, results = run_batch(plant, ctrl, model, batch, reference)
        stats = ctrl.stats()
        ctrl_extra = {k: v for k, v in stats.items() if k not in ('qp_solve_us', 'fallback_count')}
        entry = rec.record(data, model, results, plant.truth(batch), ctrl_extra)
        if progress is not None:
            progress(batch, B, entry)
        model = learner.update(data, model)  # Algorithm 2 step 9, also after the last batch
    rec.finish()
    return rec.entries
