"""A fleet of batch units: one config, N units, each with a plant scenario of its own.

A unit's config is the fleet's config plus its own overrides, in this order:
- drawn from the fleet seed (the same fleet file gives the same units): the unit's `seed`
  (its sensor noise) and the case study's scenario (CaseStudy.scenario: for the reactor
  its jacket fouling schedule and initial concentration);
- then what the fleet gives that unit by name (`units: {unit_02: {seed: 11}}`).

Each unit then runs as a campaign of its own in `<fleet>/<unit>/`, offline or through the
graph; `fleet_summary` gathers the units' summaries, per unit and across units.

A fleet can start warm from what an earlier fleet learned (`warm_start`): each unit's
`learner.warm_start` is set to a unit of that fleet, and the learner's warm start
(mlmpc_core.warm_start) does the rest. The source is a named unit (its folder), or, given
the fleet's folder, the unit whose last batch ran on the plant closest to the new unit's
batch 1 (`closest_source`: the case study's scenario features, CaseStudy.scenario_features).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .case_study import case_of
from .config import ConfigError, load_config
from .summary import SUMMARY

FLEET_FILE = 'fleet.json'  # the plan: every unit's overrides
FLEET_SUMMARY = 'fleet_summary.json'
FLEET_FIGURE = 'fleet.png'
MAX_UNITS = 999
SEED_RANGE = 2 ** 31


def unit_name(index: int) -> str:
    """1 -> 'unit_01' (also the unit's ROS namespace and folder)."""
    return f'unit_{index:02d}'


@dataclass(frozen=True)
class UnitPlan:
    name: str
    overrides: dict  # dotted key -> value, over the fleet's config
    cfg: object  # its Settings
    warm_source: dict | None = None  # which unit it starts from, and why


def _last_batch(unit_dir: Path) -> int | None:
    try:
        doc = json.loads((unit_dir / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    done = [int(e['batch']) for e in doc.get('batches', [])]
    return max(done) if done else None


def scenario_distance(a: dict, b: dict) -> float:
    """Root mean square of the relative differences of the features both name."""
    keys = sorted(set(a) & set(b))
    if not keys:
        raise ConfigError('the case study names no scenario features to compare plants by')
    rel = [(a[k] - b[k]) / max(abs(a[k]), abs(b[k]), 1e-12) for k in keys]
    return float(np.sqrt(np.mean(np.square(rel))))


def closest_source(source: Path, cfg) -> dict:
    """The warm start of a unit of config `cfg` from `source`: a unit's folder (that
    unit), or a fleet's folder (the unit whose last batch's plant is closest to this
    unit's batch 1 by scenario_distance). {'dir', 'batch', 'unit', 'criterion', ...}."""
    source = Path(source).expanduser().resolve()
    if not (source / FLEET_FILE).is_file():
        last = _last_batch(source)
        if last is None:
            raise ConfigError(f'warm start: {source} holds no finished batch')
        return {'dir': str(source), 'batch': last, 'unit': source.name, 'criterion': 'named'}
    from .warm_start import WarmStartError, source_config
    case = case_of(cfg)
    mine = case.scenario_features(cfg, 1)
    best, unfit = None, []
    for unit_dir in sorted(source.glob('unit_[0-9]*')):
        last = _last_batch(unit_dir)
        if last is None:
            continue
        try:  # only a unit that could start this one is a candidate
            theirs = case.scenario_features(source_config(unit_dir, cfg), last)
        except WarmStartError as exc:
            unfit.append(str(exc))
            continue
        d = scenario_distance(mine, theirs)
        if best is None or d < best['distance']:
            best = {'dir': str(unit_dir), 'batch': last, 'unit': unit_dir.name,
                    'criterion': 'closest scenario: RMS relative difference of '
                                 + ', '.join(sorted(mine)), 'distance': d}
    if best is None:
        raise ConfigError(f'warm start: the fleet {source} has no unit with a finished batch '
                          'that fits this one' + ''.join(f'; {why}' for why in unfit))
    return best


def _override_text(key: str, value) -> str:
    return f'{key}={yaml.safe_dump(value, default_flow_style=True).strip()}'.removesuffix(
        '\n...')


def plan_fleet(config_path, sets, n_units: int, *, seed: int = 0, draw: bool = True,
               per_unit: dict | None = None, warm_start=None) -> list[UnitPlan]:
    """The units of a fleet of `n_units` on the config (config_path + sets). draw: each
    unit's seed and scenario are drawn from `seed`; False: the units differ only where
    per_unit says. per_unit: {unit name: {dotted key: value}}. warm_start: a unit's or a
    fleet's folder every unit starts from (closest_source), except a unit whose per_unit
    sets learner.warm_start. ConfigError if a unit's config is not valid (naming it)."""
    if not isinstance(n_units, int) or not 1 <= n_units <= MAX_UNITS:
        raise ConfigError(f'a fleet has 1 to {MAX_UNITS} units, got {n_units!r}')
    per_unit = dict(per_unit or {})
    unknown = sorted(set(per_unit) - {unit_name(i) for i in range(1, n_units + 1)})
    if unknown:
        raise ConfigError(f"fleet units {', '.join(unknown)} are not among unit_01.."
                          f'{unit_name(n_units)}')
    base = load_config(config_path, list(sets))
    case = case_of(base)
    rng = np.random.default_rng(seed)
    plans = []
    for i in range(1, n_units + 1):
        name = unit_name(i)
        overrides: dict = {}
        if draw:
            overrides['seed'] = int(rng.integers(0, SEED_RANGE))
            overrides.update(case.scenario(base, rng))
        given = per_unit.get(name) or {}
        if not isinstance(given, dict):
            raise ConfigError(f'fleet unit {name}: give a mapping of config keys')
        overrides.update(given)
        try:
            cfg = _unit_config(config_path, sets, overrides)
            source = None
            if warm_start is not None and 'learner.warm_start' not in overrides:
                source = closest_source(warm_start, cfg)
                overrides['learner.warm_start'] = {'dir': source['dir'],
                                                   'batch': source['batch']}
                cfg = _unit_config(config_path, sets, overrides)
        except ConfigError as exc:
            raise ConfigError(f'fleet unit {name}: {exc}') from exc
        plans.append(UnitPlan(name, overrides, cfg, source))
    return plans


def _unit_config(config_path, sets, overrides: dict):
    return load_config(config_path, [*sets, *(_override_text(k, v)
                                              for k, v in overrides.items())])


def _stat(values, fn):
    vals = [v for v in values if v is not None]
    return float(fn(vals)) if vals else None


def fleet_summary(units: dict) -> dict:
    """units: {unit name: its campaign (summary.load_campaign)}. Per unit and batch:
    error_norm, error_norm_true, faults, missed samples and loop latency (graph runs);
    across units, per batch: the median, min and max error_norm, and the totals."""
    per_unit = {}
    for name, doc in units.items():
        rows = []
        for e in doc['batches']:
            lat = e.get('loop_latency_ms') or {}
            rows.append({'batch': e['batch'], 'error_norm': e['error_norm'],
                         'error_norm_true': e.get('error_norm_true'),
                         'faults': len(e.get('faults') or []),
                         'missed_samples': e.get('missed_samples'),
                         'latency_median_ms': lat.get('median'),
                         'latency_p99_ms': lat.get('p99')})
        per_unit[name] = rows
    batches = sorted({r['batch'] for rows in per_unit.values() for r in rows})
    across = []
    for b in batches:
        rows = [r for rs in per_unit.values() for r in rs if r['batch'] == b]
        norms = [r['error_norm'] for r in rows]
        across.append({'batch': b, 'units': len(rows),
                       'error_norm_median': _stat(norms, np.median),
                       'error_norm_min': _stat(norms, min), 'error_norm_max': _stat(norms, max),
                       'error_norm_true_median': _stat([r['error_norm_true'] for r in rows],
                                                       np.median),
                       'faults': sum(r['faults'] for r in rows),
                       'missed_samples': sum(r['missed_samples'] or 0 for r in rows),
                       'latency_p99_ms_max': _stat([r['latency_p99_ms'] for r in rows], max)})
    return {'units': per_unit, 'across_units': across}


def plot_fleet(summary: dict, path):
    """error_norm per batch of every unit, and the median across units (log scale)."""
    from .figures import plt, save
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for name, rows in summary['units'].items():
        ax.semilogy([r['batch'] for r in rows], [r['error_norm'] for r in rows], '-',
                    color='0.6', lw=0.8, alpha=0.8)
    across = summary['across_units']
    ax.semilogy([a['batch'] for a in across], [a['error_norm_median'] for a in across], 'o-',
                color='C0', lw=2, label=f"median of {len(summary['units'])} units")
    ax.fill_between([a['batch'] for a in across], [a['error_norm_min'] for a in across],
                    [a['error_norm_max'] for a in across], color='C0', alpha=0.15,
                    label='min to max')
    ax.plot([], [], '-', color='0.6', lw=0.8, label='each unit')
    ax.set_xlabel('batch')
    ax.set_ylabel('error_norm')
    ax.set_title('fleet: error_norm per batch')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    return save(fig, Path(path))
