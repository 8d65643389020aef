"""Source campaigns: a cell with `learner.warm_start: {source: NAME}` starts warm from the
folder of the campaign that the study's `sources.NAME` describes. The source runs as a
cell of its own first; the cell's Dask task waits for it.

    sources:
      unit_a: {batches: 6, reactor.theta_schedule: {1: 0.09}}   # dotted keys, as in set
    axes:
      learner.warm_start: [null, {source: unit_a}]
    zip:
      - {seed: [5, 6], sources.unit_a.seed: [0, 1]}   # a source key that moves with cells

A cell's source config is built in three steps:
  1. the cell's own overrides (the study's set and the cell's axis values), without its
     warm start;
  2. the source's keys;
  3. the cell's `sources.NAME.KEY` values.
The source also keeps its trajectories, which the warm start reads. Cells whose source
configs are equal share one source cell. A cell's config names its source's folder
relative to the study folder (cells/KEY). Its key then holds the source's key, and no
machine's path.
"""
from __future__ import annotations

PREFIX = 'sources.'
WARM_START = 'learner.warm_start'
CELLS = 'cells'   # OUT/cells/KEY/: a cell's campaign folder
ROLE = 'source'   # the source cells' cell_key role, and their store column of names
# the warm start reads the source's trajectories/batch_NNN.npz
SOURCE_SETS = {'output.trajectories': True}


def parse(doc_sources, error) -> dict:
    """{name: {dotted key: value}} of the study file's `sources`; error(message) raises."""
    if doc_sources is None:
        return {}
    if not isinstance(doc_sources, dict):
        raise error('sources must be a mapping {name: {dotted key: value}}')
    out = {}
    for name, sets in doc_sources.items():
        if not isinstance(name, str) or not name or '.' in name:
            raise error(f'sources: a source name is a word without dots, got {name!r}')
        if sets is None:
            sets = {}
        if not isinstance(sets, dict) or not all(isinstance(k, str) and k for k in sets):
            raise error(f'sources.{name} must be a mapping of dotted config keys')
        if WARM_START in sets:
            raise error(f'sources.{name}.{WARM_START}: a source starts cold (no chains)')
        out[name] = dict(sets)
    return out


def split(overrides: dict, names: dict, error) -> tuple[dict, dict]:
    """(the cell's own overrides, {source name: its `sources.NAME.KEY` values})."""
    own, per_source = {}, {}
    for key, value in overrides.items():
        if not key.startswith(PREFIX):
            own[key] = value
            continue
        name, _, dotted = key[len(PREFIX):].partition('.')
        if name not in names or not dotted:
            raise error(f'study key {key!r}: no source {name!r} (the study\'s sources: '
                        f'{", ".join(names) or "none"})')
        per_source.setdefault(name, {})[dotted] = value
    return own, per_source


def wanted(own: dict, names: dict, error) -> str | None:
    """The source the cell's warm start names, or None (a cold cell, or a folder)."""
    value = own.get(WARM_START)
    if not (isinstance(value, dict) and set(value) == {'source'}):
        return None
    name = value['source']
    if name not in names:
        raise error(f'{WARM_START}: no source {name!r} (the study\'s sources: '
                    f'{", ".join(names) or "none"})')
    return name


def source_overrides(own: dict, source_sets: dict, moved: dict) -> dict:
    cold = {k: v for k, v in own.items() if k != WARM_START}
    return {**cold, **source_sets, **moved, **SOURCE_SETS}


def folder_of(source_key: str) -> dict:
    """The warm start of a cell on that source, relative to the study folder."""
    return {'dir': f'{CELLS}/{source_key}'}


__all__ = ['CELLS', 'PREFIX', 'ROLE', 'WARM_START', 'folder_of', 'parse', 'source_overrides',
           'split', 'wanted']
