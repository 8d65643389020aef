"""Batch logs after the fact: inspection, salvage of damaged files, offline re-estimation.

No rclpy (like mlmpc_learner.bag): the scripts and tests use it without a ROS context.

* Damaged logs are scanned and salvaged by :mod:`mlmpc_learner.bag.salvage`.
* :func:`inspect_log` reports topics, types, counts, duration, error_norm, completeness.
* :func:`estimate_from_log` runs an estimator on a finished log, with the model the batch
  ran on as recorded in it (the /learner/model message of that batch).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from mlmpc_core.atomic import write_atomic, write_json
from mlmpc_core.campaign import batch_data
from mlmpc_core.data import ControlResult, LpvModel
from mlmpc_core.reference import reference_trajectory
from mlmpc_core.summary import batch_entry, control_stats
from mlmpc_interfaces.msg import BatchEvent, Measurement as MeasurementMsg
from mlmpc_learner.bag import BatchLogError, batch_of, read_batch_log, scan_mcap
from mlmpc_ros import names
from mlmpc_ros.convert import control_from_msg, measurement_from_msg, model_from_msg

__all__ = ['PASSIVE_FRAME', 'inspect_log', 'batch_from_log', 'model_from_log', 'log_batch',
           'estimate_from_log', 'write_estimates', 'read_estimates', 'find_config',
           'log_paths', 'figures_from_logs']

# header.frame_id of what a passive learner publishes (its re-estimates and events), so
# that it, and anyone reading a log, can tell them from the live learner's messages.
PASSIVE_FRAME = 'learner/passive'


# ------------------------------------------------------------------- batch data, models

def log_batch(log: dict, path=None) -> int:
    """The batch index of a read log: its custom_data, its file name, its measurements."""
    b = batch_of(Path(path or ''), log['metadata'].get('custom_data') or {})
    if b is not None:
        return b
    meas = log['topics'].get(names.MEASUREMENT, {}).get('messages', [])
    if meas:
        return int(meas[0][2].batch)
    raise BatchLogError(f'{path}: cannot tell which batch the log holds')


_NOT_FRESH = {MeasurementMsg.INPUT_HELD: 'held', MeasurementMsg.INPUT_REJECTED: 'rejected'}
# status of an applied input whose proposal is not in the log
UNRECORDED = 'unrecorded'
# status of an interval an operator held (ISA-88 HELD): the plant's safe input
OPERATOR_HOLD = 'operator_hold'


def batch_from_log(log: dict, cfg, batch: int):
    """BatchData, ControlResults and the plant's END detail of one batch, from its MCAP.

    The inputs are what the plant applied (each measurement's u_applied), never the MPC's
    proposals. The ControlResults are per sample: the proposal the plant applied, or, where
    it applied its safe input instead, a fallback result with that input, status
    'held' / 'rejected' and no solve time; an applied proposal missing from the log gives
    the input applied, status UNRECORDED and no solve time."""
    meas = sorted((msg for _, _, msg in log['topics'][names.MEASUREMENT]['messages']
                   if msg.batch == batch), key=lambda m: m.sample)
    proposals = {int(msg.sample): msg for _, _, msg in
                 log['topics'].get(names.CONTROL_INPUT, {}).get('messages', [])
                 if msg.batch == batch}
    K = cfg.n_samples
    if [m.sample for m in meas] != list(range(K + 1)):
        raise ValueError(f'batch {batch} log is incomplete: {len(meas)} measurements '
                         f'(need {K + 1})')
    applied = [np.array(m.u_applied, dtype=float) for m in meas[1:]]
    if any(u.size == 0 for u in applied):
        raise ValueError(f'batch {batch} log has measurements without the applied input')
    results = []
    for k, (u, m) in enumerate(zip(applied, meas[1:])):
        status = _NOT_FRESH.get(int(m.input_status))
        if int(m.input_status) == MeasurementMsg.INPUT_OPERATOR_HOLD:
            # the MPC paused by design: no solve, and not a fallback
            results.append(ControlResult(u=u, status=OPERATOR_HOLD, solve_us=float('nan'),
                                         fallback=False))
        elif status is not None:
            results.append(ControlResult(u=u, status=status, solve_us=float('nan'),
                                         fallback=True))
        elif k in proposals:
            results.append(control_from_msg(proposals[k]))
        else:  # the MPC's input, applied, but its proposal died in flight with the MPC
            results.append(ControlResult(u=u, status=UNRECORDED, solve_us=float('nan')))
    data = batch_data(batch, cfg.plant.dt, [measurement_from_msg(m) for m in meas],
                      applied, reference_trajectory(cfg))
    ends = [msg for _, _, msg in log['topics'].get(names.BATCH_EVENT, {}).get('messages', [])
            if msg.batch == batch and msg.event == BatchEvent.END]
    end_detail = json.loads(ends[-1].detail_json) if ends else {}
    return data, results, end_detail


def model_from_log(log: dict, batch: int, previous: LpvModel | None = None):
    """The model batch ``batch`` ran on, or None if the log cannot tell.

    The last /learner/model for the batch that a passive learner did not publish; but
    if the log also holds MODEL_KEPT for the batch (the MPC rejected that update, or the
    estimate failed) the batch ran on the previous batch's model: ``previous``.
    """
    events = log['topics'].get(names.LEARNER_EVENT, {}).get('messages', [])
    if any(int(m.batch) == batch and m.event == BatchEvent.MODEL_KEPT
           and m.header.frame_id != PASSIVE_FRAME for _, _, m in events):
        return previous.copy(batch=batch) if previous is not None else None
    found = None
    for _, _, msg in log['topics'].get(names.MODEL, {}).get('messages', []):
        if int(msg.batch) == batch and msg.header.frame_id != PASSIVE_FRAME:
            found = msg
    return model_from_msg(found) if found is not None else None


def estimate_from_log(path, cfg, estimator=None, previous: LpvModel | None = None):
    """(model for batch + 1, batch, model the batch ran on) from one finished log.
    ``previous``: the model the batch before ran on (needed only after a MODEL_KEPT)."""
    from mlmpc_core.methods import make_learner
    path = Path(path)
    log = read_batch_log(path)
    if (log['metadata'].get('custom_data') or {}).get('incomplete') == 'true':
        raise BatchLogError(f'{path}: log is marked incomplete (salvaged): a batch with '
                            'missing samples cannot be estimated from')
    batch = log_batch(log, path)
    try:
        data, _, _ = batch_from_log(log, cfg, batch)
    except ValueError as exc:
        raise BatchLogError(f'{path}: {exc} (does the config match the log? '
                            f'plant.batch_minutes / dt)') from None
    est = estimator or make_learner(cfg)
    model = model_from_log(log, batch, previous)
    if model is None:
        if batch != 1:
            raise BatchLogError(f'{path}: no /learner/model for batch {batch} in the log, '
                                'so the model the batch ran on is unknown')
        model = est.initial_model()
    return est.update(data, model), batch, model


def _estimate_doc(model: LpvModel, method: str, from_batch: int, source: str) -> dict:
    return {'batch': int(model.batch), 'from_batch': int(from_batch), 'method': method,
            'source': source, 'theta_known': bool(model.theta_known),
            'theta_hat': np.asarray(model.theta_hat, float).tolist(),
            'd_hat': np.asarray(model.d_hat, float).tolist(),
            'u_ff': None if model.u_ff is None else np.asarray(model.u_ff, float).tolist(),
            'b_hat': None if model.b_hat is None else np.asarray(model.b_hat, float).tolist()}


def write_estimates(path, estimates: list, method: str) -> Path:
    """estimates: [(model, from_batch, source name)]. ``.npz``: arrays stacked per row;
    anything else: JSON (Python's float repr round-trips float64 exactly)."""
    docs = [_estimate_doc(m, method, b, s) for m, b, s in estimates]
    if Path(path).suffix != '.npz':
        return write_json(path, {'method': method, 'estimates': docs})
    # the optional trajectories (u_ff of ILC, the input gain b_hat of an Eq. 26 model) as
    # rows of NaN where a model has none, so every row keeps its own
    optional = {name: np.array([d[name] if d[name] is not None
                                else np.full(len(d['theta_hat']), np.nan) for d in docs], float)
                for name in ('u_ff', 'b_hat') if any(d[name] is not None for d in docs)}
    return write_atomic(path, lambda fh: np.savez(
        fh, method=np.str_(method), batch=np.array([d['batch'] for d in docs], np.int64),
        from_batch=np.array([d['from_batch'] for d in docs], np.int64),
        theta_hat=np.array([d['theta_hat'] for d in docs], float),
        d_hat=np.array([d['d_hat'] for d in docs], float),
        theta_known=np.array([d['theta_known'] for d in docs], bool), **optional))


def read_estimates(path) -> list[dict]:
    """The rows written by :func:`write_estimates`: theta_hat / d_hat as float arrays, u_ff
    and b_hat as float arrays or None (the model has none)."""
    path = Path(path)
    if path.suffix == '.npz':
        with np.load(path) as z:
            rows = []
            for i in range(len(z['batch'])):
                row = {'batch': int(z['batch'][i]), 'from_batch': int(z['from_batch'][i]),
                       'method': str(z['method']), 'theta_hat': z['theta_hat'][i],
                       'd_hat': z['d_hat'][i], 'theta_known': bool(z['theta_known'][i])}
                for name in ('u_ff', 'b_hat'):
                    arr = z[name][i] if name in z.files else None
                    row[name] = None if arr is None or np.all(np.isnan(arr)) else arr
                rows.append(row)
            return rows
    rows = json.loads(path.read_text())['estimates']
    for row in rows:
        for name in ('theta_hat', 'd_hat', 'u_ff', 'b_hat'):
            value = row.get(name)
            row[name] = None if value is None else np.array(value, float)
    return rows


# ---------------------------------------------------------------------------- inspect

def find_config(path):
    """config.yaml of the campaign folder a log sits in, or None."""
    folder = Path(path)
    folder = folder if folder.is_dir() else folder.parent
    cand = folder / 'config.yaml'
    return cand if cand.is_file() else None


def log_paths(args, finished_only=False) -> list[Path]:
    """Files named on the command line; a folder stands for its batch logs in name order:
    finished, .tmp and salvaged ones, or with ``finished_only`` the batch_NNN.mcap only."""
    out = []
    for a in args:
        p = Path(a)
        if p.is_dir() and finished_only:
            out += sorted(q for q in p.glob('batch_*.mcap')
                          if re.fullmatch(r'batch_\d+\.mcap', q.name))
        elif p.is_dir():
            out += sorted(q for q in p.iterdir()
                          if q.name.endswith('.mcap') or q.name.endswith('.mcap.tmp'))
        else:
            out.append(p)
    return out


def _sim_span(log: dict):
    clocks = log['topics'].get(names.CLOCK, {}).get('messages', [])
    if len(clocks) < 2:
        return None
    ns = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for _, _, m in clocks]
    return (max(ns) - min(ns)) / 1e9


def inspect_log(path, cfg = None) -> dict:
    """What a log holds and whether it is whole. Never raises on a damaged file.

    status: 'complete' | 'salvaged' (readable, marked incomplete) | 'incomplete' (cut:
    writer killed, or a .tmp) | 'corrupt' | 'missing'. ``ok`` is True only for complete.
    """
    path = Path(path)
    rep = {'path': str(path), 'status': 'missing', 'ok': False, 'message': '', 'topics': {},
           'message_count': 0, 'batch': None, 'duration_s': None, 'sim_span_s': None,
           'error_norm': None, 'error_norm_note': '', 'salvageable': None}
    if not path.is_file():
        tmp = path.with_name(path.name + '.tmp')
        rep['message'] = 'no such file' + (f' ({tmp.name} exists: its writer never finished)'
                                           if tmp.exists() else '')
        return rep
    rep['size'] = path.stat().st_size
    try:
        log = read_batch_log(path)
    except BatchLogError as exc:
        return _inspect_damaged(path, rep, str(exc))
    md = log['metadata']
    custom = md.get('custom_data') or {}
    for topic, info in log['topics'].items():
        rep['topics'][topic] = {'type': info['type'], 'count': len(info['messages'])}
    rep['message_count'] = sum(t['count'] for t in rep['topics'].values())
    rep['duration_s'] = (md.get('duration') or {}).get('nanoseconds', 0) / 1e9
    rep['sim_span_s'] = _sim_span(log)
    rep['custom_data'] = custom
    try:
        rep['batch'] = batch = log_batch(log, path)
    except BatchLogError:
        batch = None
    ends = [m for _, _, m in log['topics'].get(names.BATCH_EVENT, {}).get('messages', [])
            if m.event == BatchEvent.END]
    if ends:
        rep['missed_samples'] = int(ends[-1].missed_samples)
    if custom.get('incomplete') == 'true' and 'salvaged_from' not in custom:
        rep['status'] = 'salvaged'   # finished by its writer, but marked incomplete
        rep['message'] = f"incomplete ({custom.get('incomplete_reason', '?')})"
    elif custom.get('incomplete') == 'true':
        rep['status'] = 'salvaged'
        rep['message'] = (f"salvaged from {custom.get('salvaged_from', '?')}: "
                          f"{custom.get('messages_salvaged', '?')} messages; incomplete "
                          f"({custom.get('salvage_reason', 'cut')})")
    else:
        rep['status'], rep['ok'], rep['message'] = 'complete', True, 'complete'
    if cfg is None:
        rep['error_norm_note'] = ('n/a: no config.yaml next to the log (pass --config): '
                                  'the reference is not recorded')
    elif batch is None:
        rep['error_norm_note'] = 'n/a: the batch index is unknown'
    else:
        try:
            data, _, _ = batch_from_log(log, cfg, batch)
            rep['error_norm'] = float(data.error_norm())
        except (ValueError, KeyError) as exc:
            rep['error_norm_note'] = f'n/a: {exc}'
    return rep


def _inspect_damaged(path: Path, rep: dict, error: str) -> dict:
    try:
        scan = scan_mcap(path)
    except OSError as exc:
        rep.update(status='corrupt', message=f'{error}; cannot read it ({exc})')
        return rep
    truncated = not scan.complete and not scan.reason.startswith(('corrupt', 'not an MCAP'))
    rep['status'] = 'incomplete' if truncated else 'corrupt'
    if path.name.endswith('.tmp'):
        error = f'{path.name}: its writer never finished (killed or shut down mid-batch)'
    rep['message'] = f'{error}; scan: {scan.reason or "framing intact"}'
    rep['salvageable'] = len(scan.messages)
    rep['bytes_intact'] = scan.stop_offset
    types = {sid: s[0] for sid, s in scan.schemas.items()}
    for topic, n in scan.counts().items():
        cid = next(c for c, ch in scan.channels.items() if ch[0] == topic)
        rep['topics'][topic] = {'type': types.get(scan.channels[cid][1], '?'), 'count': n}
    rep['message_count'] = len(scan.messages)
    rep['batch'] = batch_of(path)
    rep['error_norm_note'] = 'n/a: the log is not complete'
    return rep


# ---------------------------------------------------------------------------- figures

def figures_from_logs(paths, cfg, out_dir, batches=None) -> list[Path]:
    """The campaign figures of the config's case study (mlmpc_core.case_study.make_figures)
    from complete logs alone: the model each batch ran on, and the plant's truth (theta,
    d, true output) where its END event carries it."""
    from mlmpc_core.case_study import make_figures
    entries, trajs = [], {}
    method = cfg.learner.method
    for path in paths:
        try:
            log = read_batch_log(path)
        except BatchLogError:
            continue
        if (log['metadata'].get('custom_data') or {}).get('incomplete') == 'true':
            continue
        batch = log_batch(log, path)
        try:
            data, results, end = batch_from_log(log, cfg, batch)
        except ValueError:
            continue
        model = model_from_log(log, batch)
        if model is None:
            continue
        method = next((m.method for _, _, m in log['topics'][names.MODEL]['messages']),
                      method)
        truth = end.get('truth') or {}
        entries.append(batch_entry(data, model, control_stats(results), method,
                                   y_true=truth.get('y')))
        tr = {'t': data.t, 'y': data.y, 'x': data.x, 'u': data.u, 'reference': data.reference,
              'theta_hat': model.theta_hat, 'd_hat': model.d_hat}
        if model.b_hat is not None:
            tr['b_hat'] = model.b_hat
        if truth.get('d') is not None:
            tr['d'] = np.asarray(truth['d'], float)
        if truth.get('theta') is not None:
            tr['theta'] = np.broadcast_to(np.asarray(truth['theta'], float),
                                          (data.n_samples,)).copy()
        if truth.get('y') is not None:
            tr['y_true'] = np.asarray(truth['y'], float)
        for name, value in (truth.get('arrays') or {}).items():  # a case study's own terms
            tr[f'true_{name}'] = np.asarray(value, float)
        trajs[batch] = tr
    if not entries:
        raise BatchLogError('no complete batch log to plot')
    entries.sort(key=lambda e: e['batch'])
    doc = {'method': method, 'config': cfg.to_dict(), 'batches': entries, 'trajectories': trajs}
    return make_figures(Path(out_dir), batches, doc=doc)

