"""Tuning a method with Optuna over the space a study file states; trials are cells on the
same Dask cluster, the Optuna storage is OUT/tune/optuna.db (so a run is resumed), and
the result is a config, evaluated on held-out seeds the search never saw.

    tune:
      space:                                   # dotted config keys
        learner.m3.gamma_theta: {low: 0.01, high: 10.0, log: true}
        mpc.horizon: {low: 10, high: 40}       # integers when both bounds are
        learner.m2.penalty: {choices: [fused, l1]}
      objective: {metric: error_norm, batches: [2, 10]}  # mean over those batches, then
      trials: 20                                         # over the study's cells
      seed: 0                                  # the sampler's
      heldout: {seed: {range: [100, 110]}}     # axes replacing the study's for the check

A trial's cells are the study's cells (its training seeds) with the trial's values set.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import yaml
from mlmpc_core.config import ConfigError, read_config_file

from . import query, runner
from .study_file import LABEL, Study, StudyError, load_study, resolve

KEYS = ('space', 'objective', 'trials', 'seed', 'heldout', 'direction')


def _dig(cfg: dict, dotted: str):
    node = cfg
    for part in dotted.split('.'):
        node = node[part]
    return node


def _check(study: Study) -> dict:
    spec = study.tune
    if not spec:
        raise StudyError(f'{study.path}: no tune section')
    unknown = [k for k in spec if k not in KEYS]
    if unknown:
        raise StudyError(f'unknown key tune.{unknown[0]} (known: {", ".join(KEYS)})')
    space = spec.get('space')
    if not isinstance(space, dict) or not space:
        raise StudyError('tune.space must map dotted config keys to {low, high[, log]} or '
                         '{choices: [...]}')
    for key, dim in space.items():
        if key in study.axes or key in study.sets or key == LABEL:
            raise StudyError(f'tune.space.{key}: the key is also set or an axis of the study')
        ok = isinstance(dim, dict) and (set(dim) == {'choices'} and dim['choices'] or
                                        {'low', 'high'} <= set(dim) <= {'low', 'high', 'log'})
        if not ok:
            raise StudyError(f'tune.space.{key} must be {{low, high[, log]}} or '
                             f'{{choices: [...]}}, got {dim!r}')
    objective = spec.get('objective') or {}
    metric = objective.get('metric', 'error_norm')
    if not (isinstance(metric, str) and metric.replace('_', '').isalnum()):
        raise StudyError(f'tune.objective.metric must be a column of the store such as '
                         f'error_norm, got {metric!r}')
    lo, hi = objective.get('batches', [1, study.cells[0].config['batches']])
    if LABEL in study.axes:
        raise StudyError(f'tune: the study has an axis {LABEL!r}; tuning labels its trials')
    trials = spec.get('trials', 20)
    if not isinstance(trials, int) or trials < 1:
        raise StudyError(f'tune.trials must be a positive integer, got {trials!r}')
    direction = spec.get('direction', 'minimize')
    if direction not in ('minimize', 'maximize'):
        raise StudyError(f'tune.direction must be minimize or maximize, got {direction!r}')
    heldout = spec.get('heldout')
    if not isinstance(heldout, dict) or not heldout:
        raise StudyError('tune.heldout must give axes (e.g. {seed: {range: [100, 110]}}) '
                         'for the evaluation the search never sees')
    # every bound of the space must be a value the config takes
    data = _base_data(study)
    base = resolve(data, study.sets)
    for key, dim in space.items():
        for value in dim.get('choices', [dim.get('low'), dim.get('high')]):
            try:
                resolve(data, {**study.sets, key: value})
            except ConfigError as exc:
                raise StudyError(f'tune.space.{key}: {value!r} is refused: {exc}') from None
    return {'space': space, 'metric': metric, 'batches': (int(lo), int(hi)),
            'trials': trials, 'seed': spec.get('seed', 0), 'direction': direction,
            'heldout': heldout, 'default': {k: _dig(base.to_dict(), k) for k in space}}


def _base_data(study: Study):
    return read_config_file(study.base) if study.base is not None else None


def _suggest(trial, space: dict) -> dict:
    params = {}
    for key, dim in space.items():
        if 'choices' in dim:
            params[key] = trial.suggest_categorical(key, dim['choices'])
        elif isinstance(dim['low'], int) and isinstance(dim['high'], int):
            params[key] = trial.suggest_int(key, dim['low'], dim['high'],
                                            log=bool(dim.get('log')))
        else:
            params[key] = trial.suggest_float(key, float(dim['low']), float(dim['high']),
                                              log=bool(dim.get('log')))
    return params


def derived(study: Study, labelled: dict[str, dict], axes: dict | None = None) -> Study:
    """The study with a label axis zipped with the given values per label ({label:
    {key: value}}), and `axes` replacing the study's own of those names."""
    doc = copy.deepcopy(study.doc)
    if axes:
        doc['axes'] = {**(doc.get('axes') or {}), **axes}
    keys = sorted({k for values in labelled.values() for k in values})
    group = {LABEL: list(labelled)}
    group.update({k: [labelled[name][k] for name in labelled] for k in keys})
    doc['zip'] = list(doc.get('zip') or []) + [group]
    doc.pop('tune', None)
    return load_study(study.path, doc)


def objective_of(out, keys: list[str], metric: str, batches: tuple) -> float | None:
    """Mean over the cells of each cell's mean `metric` over batches lo..hi; None when a
    cell is missing (it failed)."""
    quoted = ', '.join(f"'{k}'" for k in keys)
    cols, rows = query.query(out, f'SELECT count(*), avg(m) FROM (SELECT cell, avg("{metric}")'
                             f' AS m FROM batches WHERE cell IN ({quoted}) AND batch BETWEEN '
                             f'{batches[0]} AND {batches[1]} GROUP BY cell)')
    n, value = rows[0]
    return float(value) if n == len(set(keys)) and value is not None else None


def _run_trials(optuna_study, study, spec, out, client, total, progress, say):
    from optuna.trial import TrialState
    for t in optuna_study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        optuna_study.tell(t.number, state=TrialState.FAIL)  # cut by a stopped run
    threads = max(1, sum(client.nthreads().values()))
    while True:
        done = len(optuna_study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        if done >= total:
            return
        asked = [optuna_study.ask() for _ in range(min(total - done, threads))]
        params = {f'trial {t.number}': _suggest(t, spec['space']) for t in asked}
        unique: dict = {}  # the same values twice are one set of cells
        for name, values in params.items():
            unique.setdefault(tuple(sorted(values.items(), key=str)), name)
        trials = derived(study, {name: params[name] for name in unique.values()})
        runner.run_study(trials, out, client=client, progress=progress, say=say)
        for t, (name, values) in zip(asked, params.items()):
            label = unique[tuple(sorted(values.items(), key=str))]
            keys = [c.key for c in trials.cells if c.values[LABEL] == label]
            value = objective_of(out, keys, spec['metric'], spec['batches'])
            if value is None or not math.isfinite(value):
                optuna_study.tell(t, state=TrialState.FAIL)
            else:
                optuna_study.tell(t, value)
            say(f'{name}: {values} -> {value}')


def tune(study: Study, out, scheduler: str | None = None, workers: int | None = None,
         trials: int | None = None, progress: bool = True, say=print) -> dict | None:
    """Search, write the tuned config (OUT/tune/tuned.yaml), evaluate default and tuned
    on the held-out axes (OUT/tune/heldout/, a study folder of its own)."""
    import optuna
    spec = _check(study)
    root = Path(out) / 'tune'
    root.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = f"sqlite:///{(root / 'optuna.db').resolve()}"
    optuna_study = optuna.create_study(study_name='tune', storage=storage,
                                       load_if_exists=True, direction=spec['direction'])
    # a resumed run must not draw the first run's start-up values again
    optuna_study.sampler = optuna.samplers.TPESampler(
        seed=spec['seed'] + len(optuna_study.trials))
    with runner.dask_client(scheduler, workers) as client:
        _run_trials(optuna_study, study, spec, root / 'trials', client,
                    trials or spec['trials'], progress, say)
        try:
            best = optuna_study.best_trial
        except ValueError:
            say('tune: no trial completed')
            return None
        tuned = resolve(_base_data(study), {**study.sets, **best.params}).to_dict()
        (root / 'tuned.yaml').write_text(yaml.safe_dump(tuned, sort_keys=False))
        heldout = derived(study, {'default': spec['default'], 'tuned': best.params},
                          axes=spec['heldout'])
        runner.run_study(heldout, root / 'heldout', client=client, progress=progress,
                         say=say)
    result = {'best_trial': best.number, 'params': best.params, 'train': best.value}
    for name in ('default', 'tuned'):
        keys = [c.key for c in heldout.cells if c.values[LABEL] == name]
        result[f'heldout_{name}'] = objective_of(root / 'heldout', keys, spec['metric'],
                                                 spec['batches'])
    say(f"tune: best trial {best.number} {best.params}: training {best.value:.4g}; "
        f"held-out default {result['heldout_default']}, tuned {result['heldout_tuned']}; "
        f"config {root / 'tuned.yaml'}")
    return result


__all__ = ['tune', 'derived', 'objective_of']
