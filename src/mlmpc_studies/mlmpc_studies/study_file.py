"""A study file: a base config, keys set in every cell, and axes over dotted config keys,
expanded into cells (one campaign each) and checked before anything runs.

    base: config/reactor_default.yaml
    set: {batches: 10, output.figures: false}
    axes:                                  # the product of all axes
      learner.method: [m1, m2]
      seed: {range: [0, 25]}
    zip:                                   # axes that move together
      - {reactor.theta_schedule: [{1: 0.09}, {1: 0.07}], label: [nominal, fouled]}
    sources:                               # campaigns that cells start warm from
      unit_a: {batches: 6}                 # (learner.warm_start: {source: unit_a})

Every cell is resolved into its checked config here, so a key or value the config refuses
is refused for the whole study, naming the key; what fails only when the campaign runs is
a failed cell. `label` is the one axis that is not a config key (a column only).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from mlmpc_core.config import ConfigError, merged_dict, read_config_file, read_yaml
from mlmpc_core.config.model import Settings

from . import sources as src

KEYS = ('base', 'set', 'axes', 'zip', 'sources', 'mode', 'trajectories', 'tune')
MODES = ('offline', 'graph')
LABEL = 'label'
SOURCE_CELL = 'source_cell'   # a cell's column: the key of the source it started from


class StudyError(ValueError):
    """A study file that cannot be expanded; the message names the key."""


@dataclass(frozen=True)
class Cell:
    key: str            # sha256 of the resolved config, the mode and the project version
    values: dict        # axis (dotted key) -> this cell's value, in the file's order
    config: dict        # the resolved config (Settings.to_dict())
    needs: str | None = None   # the key of the source cell it starts warm from
    role: str | None = None    # 'source' for a source cell (part of its key)


@dataclass(frozen=True)
class Study:
    path: Path
    base: Path | None
    sets: dict
    factors: list       # each a {axis: values} moving together: a plain axis or a zip group
    mode: str = 'offline'
    trajectories: bool = False
    tune: dict | None = None
    cells: list = field(default_factory=list)
    sources: list = field(default_factory=list)  # source cells (values: {'source': name})
    doc: dict = field(default_factory=dict)  # the file's mapping, for studies derived from it

    @property
    def axes(self) -> list[str]:
        return [name for factor in self.factors for name in factor]

    def column_types(self) -> dict:
        """Each axis's store column type, one for all its values (a Parquet dataset needs
        one type per column across cells)."""
        types = {name: _column_type(values) for factor in self.factors
                 for name, values in factor.items()}
        if self.sources:
            types.update({src.ROLE: 'str', SOURCE_CELL: 'str'})
        return types


def project_version() -> str:
    """The numerical core's version: part of every cell key, so a new version runs
    everything again."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version('mlmpc_core')
    except PackageNotFoundError:
        import mlmpc_core
        xml = Path(mlmpc_core.__file__).resolve().parents[1] / 'package.xml'
        text = xml.read_text()
        return text.split('<version>', 1)[1].split('</version>', 1)[0].strip()


def cell_key(config: dict, mode: str, version: str | None = None,
             role: str | None = None) -> str:
    """role: 'source' for a source cell, so that a source never shares a key (and a
    folder) with a study cell of the same config."""
    doc = {'config': config, 'mode': mode, 'version': version or project_version()}
    if role:
        doc['role'] = role
    text = json.dumps(doc, sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _column_type(values: list) -> str:
    kinds = {type(v) for v in values}
    if kinds == {bool}:
        return 'bool'
    if kinds == {int}:
        return 'int'
    if kinds <= {int, float}:
        return 'float'
    if kinds == {str}:
        return 'str'
    return 'json'  # mappings, lists, mixed: their JSON text


def _nested(dotted: str, value) -> dict:
    node = value
    for part in reversed(dotted.split('.')):
        node = {part: node}
    return node


def _axis_values(where: str, spec) -> list:
    if isinstance(spec, dict) and set(spec) == {'range'}:
        bounds = spec['range']
        if not (isinstance(bounds, list) and 2 <= len(bounds) <= 3
                and all(isinstance(b, int) and not isinstance(b, bool) for b in bounds)):
            raise StudyError(f'{where}: range must be [start, stop] or [start, stop, step] '
                             f'of integers, got {bounds!r}')
        values = list(range(*bounds))
    elif isinstance(spec, list):
        values = list(spec)
    else:
        raise StudyError(f'{where}: an axis is a list of values or {{range: [start, stop]}}, '
                         f'got {spec!r}')
    if not values:
        raise StudyError(f'{where}: the axis is empty')
    return values


def _mapping(where: str, value) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(k, str) and k for k in value):
        raise StudyError(f'{where} must be a mapping of dotted config keys')
    return value


def _factors(doc: dict, sets: dict) -> list:
    factors, seen = [], {name: 'set' for name in sets}

    def claim(name, where):
        if name in seen:
            raise StudyError(f'study key {name!r} is given twice: in {seen[name]} and in '
                             f'{where}')
        seen[name] = where

    for name, spec in _mapping('axes', doc.get('axes')).items():
        claim(name, 'axes')
        factors.append({name: _axis_values(f'axes.{name}', spec)})
    groups = doc.get('zip') or []
    if not isinstance(groups, list):
        raise StudyError('zip must be a list of mappings {axis: values}')
    for i, group in enumerate(groups):
        group = _mapping(f'zip[{i}]', group)
        if not group:
            raise StudyError(f'zip[{i}] is empty')
        factor = {}
        for name, spec in group.items():
            claim(name, f'zip[{i}]')
            factor[name] = _axis_values(f'zip[{i}].{name}', spec)
        lengths = {name: len(v) for name, v in factor.items()}
        if len(set(lengths.values())) > 1:
            raise StudyError(f'zip[{i}]: its axes must have one length, got {lengths}')
        factors.append(factor)
    if LABEL in sets:
        raise StudyError(f'set.{LABEL}: {LABEL!r} is an axis of labels, not a config key')
    return factors


def _find_base(path: Path, base) -> Path | None:
    if base is None:
        return None
    if not isinstance(base, str) or not base:
        raise StudyError(f'base must be a config file path, got {base!r}')
    given = Path(base)
    if given.is_absolute():
        return given
    # as the file names it: next to the study, from here, or from the project's root
    roots = [path.parent, path.parent.parent, Path.cwd()]
    if os.environ.get('MLMPC_ROOT'):
        roots.append(Path(os.environ['MLMPC_ROOT']))
    for root in roots:
        if (root / given).is_file():
            return (root / given).resolve()
    raise StudyError(f'base: config file {base!r} not found next to the study, in its '
                     'parent folder or here')


def resolve(base_data: dict | None, overrides: dict) -> Settings:
    """The settings of the base config with {dotted key: value} set in order, each as
    `--set` sets it (load_config(base, overrides))."""
    layers = ([base_data] if base_data else []) + [
        _nested(k, v) for k, v in overrides.items()
        if k != LABEL and not k.startswith(src.PREFIX)]
    return Settings.from_dict(merged_dict(layers))


def _source_cell(base_data, own: dict, source_sets: dict, moved: dict, name: str,
                 mode: str, version: str) -> Cell:
    config = resolve(base_data, src.source_overrides(own, source_sets, moved)).to_dict()
    return Cell(key=cell_key(config, mode, version, role=src.ROLE), values={src.ROLE: name},
                config=config, role=src.ROLE)


def expand(path: Path, base: Path | None, sets: dict, factors: list, mode: str,
           source_sets: dict | None = None) -> tuple[list, list]:
    """(the study's cells, the source cells they start warm from)."""
    base_data = read_config_file(base) if base is not None else None
    version = project_version()
    source_sets = source_sets or {}
    cells, keys, source_cells = [], {}, {}
    per_factor = [[dict(zip(f, vals)) for vals in zip(*f.values())] for f in factors]
    for combo in itertools.product(*per_factor):
        values = {k: v for part in combo for k, v in part.items()}
        where = ', '.join(f'{k}={v!r}' for k, v in values.items()) or 'every cell'
        own, moved = src.split({**sets, **values}, source_sets, StudyError)
        name = src.wanted(own, source_sets, StudyError)
        needs = None
        if name is not None:
            try:
                source = _source_cell(base_data, own, source_sets[name],
                                      moved.get(name, {}), name, mode, version)
            except ConfigError as exc:
                raise StudyError(f'{path}: the source {name!r} of the cell {where} is '
                                 f'refused: {exc}') from None
            needs = source_cells.setdefault(source.key, source).key
            own[src.WARM_START] = src.folder_of(needs)
        try:
            cfg = resolve(base_data, own)
        except ConfigError as exc:
            raise StudyError(f'{path}: the cell {where} is refused: {exc}') from None
        resolved = cfg.to_dict()
        key = cell_key(resolved, mode, version)
        if key in keys:
            raise StudyError(f'{path}: cells {keys[key]} and {values} resolve to the same '
                             'config (an axis that changes nothing)')
        keys[key] = values
        cells.append(Cell(key=key, values=values, config=resolved, needs=needs))
    return cells, list(source_cells.values())


def load_study(path, doc: dict | None = None) -> Study:
    """The checked, expanded study of a study file (doc: its mapping, already read)."""
    path = Path(path).resolve()
    if doc is None:
        if not path.is_file():
            raise StudyError(f'study file {str(path)!r} does not exist')
        try:
            doc = read_yaml(path.read_text())
        except Exception as exc:  # a YAML error: the parser's own message
            raise StudyError(f'study file {str(path)!r} is not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise StudyError(f'study file {str(path)!r} must hold a mapping')
    unknown = [k for k in doc if k not in KEYS]
    if unknown:
        raise StudyError(f'unknown study key {unknown[0]!r} (known: {", ".join(KEYS)})')
    mode = doc.get('mode', 'offline')
    if mode not in MODES:
        raise StudyError(f"study key 'mode' must be one of {', '.join(MODES)}, got {mode!r}")
    trajectories = doc.get('trajectories', False)
    if not isinstance(trajectories, bool):
        raise StudyError(f"study key 'trajectories' must be true or false, got "
                         f'{trajectories!r}')
    tune = doc.get('tune')
    if tune is not None and not isinstance(tune, dict):
        raise StudyError("study key 'tune' must be a mapping")
    base = _find_base(path, doc.get('base'))
    sets = dict(_mapping('set', doc.get('set')))
    factors = _factors(doc, sets)
    source_sets = src.parse(doc.get('sources'), StudyError)
    cells, sources = expand(path, base, sets, factors, mode, source_sets)
    return Study(path=path, base=base, sets=sets, factors=factors, mode=mode,
                 trajectories=trajectories, tune=tune, cells=cells, sources=sources,
                 doc=doc)


__all__ = ['Cell', 'Study', 'StudyError', 'cell_key', 'load_study', 'project_version',
           'resolve', 'LABEL', 'SOURCE_CELL']
