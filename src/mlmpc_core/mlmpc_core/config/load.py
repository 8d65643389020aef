"""Reading a campaign's config: the defaults of its case study, a YAML/JSON file and
`key=value` overrides merged as dicts, then built into checked Settings.

Every key has a default, or is REQUIRED and given by the case study: the generic ones
(config.sections), the case study's values for them (`CaseStudy.generic_defaults`),
and the case's own section. A file or an override may only set keys that exist, so a
typo is refused with a message that names it instead of being ignored.
"""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import yaml

from ..case_study import CaseStudyError, UnknownCaseStudy, available, get_case
from ..section import ConfigError
from .model import GENERIC_SECTIONS, Settings, generic_defaults

DEFAULT_KIND = 'reactor'


def _case(kind):
    """The registered case study of plant.kind `kind` (ConfigError naming the key)."""
    if not isinstance(kind, str) or not kind:
        raise ConfigError(f"config key 'plant.kind' must be the name of a case study, got {kind!r}")
    try:
        return get_case(kind)
    except UnknownCaseStudy:
        raise ConfigError(f"config key 'plant.kind' must be one of {', '.join(available())} "
                          f'(the registered case studies), got {kind!r}') from None
    except CaseStudyError as exc:
        raise ConfigError(f"config key 'plant.kind' {kind!r}: {exc}") from None


class _Loader(yaml.SafeLoader):
    """YAML 1.1 with YAML 1.2's floats: PyYAML reads 1.0e6 and 1e6 (no sign in the
    exponent, or no dot) as strings, where every reader of a config means the number."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def read_yaml(text: str):
    """A config (file, override value, a run folder's config.yaml) from YAML text."""
    return yaml.load(text, Loader=_Loader)


def _set_generic(base: dict, new: dict, kind: str, prefix: str) -> None:
    for key, value in new.items():
        name = f'{prefix}{key}'
        if key not in base or name == 'plant.kind':
            raise ConfigError(f'case study {kind!r} gives a default for {name!r}, which is '
                              'not a generic config key')
        if isinstance(base[key], dict) and isinstance(value, dict):
            _set_generic(base[key], value, kind, name + '.')
        else:
            base[key] = copy.deepcopy(value)


def _generic_defaults(kind: str) -> dict:
    """The generic defaults as case study `kind` gives them (without its own section)."""
    case = _case(kind)
    cfg = generic_defaults()
    if case.config_section in cfg:
        raise ConfigError(f'case study {kind!r} names the generic section '
                          f'{case.config_section!r} as its own')
    _set_generic(cfg, case.generic_defaults, kind, '')
    cfg['plant']['kind'] = kind
    return cfg


def _follow(cfg, old: dict, new: dict) -> None:
    """Generic keys still at the old case's default take the new case's."""
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            _follow(cfg[key], old[key], value)
        elif cfg.get(key) == old[key] and old[key] != value:
            cfg[key] = copy.deepcopy(value)


def _swap_case(cfg, kind) -> None:
    """Make `kind` the case study of cfg: its section replaces the old case's, and generic
    keys nobody set (still at the old case's default) take the new case's default."""
    old_kind = cfg['plant']['kind']
    _follow(cfg, _generic_defaults(old_kind), _generic_defaults(kind))
    cfg.pop(_case(old_kind).config_section, None)
    cfg['plant']['kind'] = kind
    case = _case(kind)
    cfg[case.config_section] = case.section_defaults()


def default_dict(kind: str | None = None) -> dict:
    """The defaults of case study `kind` (None: the default plant.kind), as a dict."""
    kind = kind or DEFAULT_KIND
    cfg = _generic_defaults(kind)
    case = _case(kind)
    cfg[case.config_section] = case.section_defaults()
    return cfg


def default_config(kind: str | None = None) -> Settings:
    """The settings of case study `kind` with every default."""
    return Settings.from_dict(default_dict(kind))


def _free_mappings(cfg) -> set:
    case = _case(cfg['plant']['kind'])
    return {f'{case.config_section}.{key}' for key in case.free_mappings}


def _new_kind(new: dict):
    plant = new.get('plant') if isinstance(new, dict) else None
    if isinstance(plant, dict) and 'kind' in plant:
        return plant['kind']
    return None


def merge(base: dict, new: dict, prefix: str = '', free: set | None = None) -> None:
    """Set the keys of `new` in `base` (refusing unknown keys). At the top level a new
    plant.kind first swaps the case study's defaults."""
    if not prefix:
        kind = _new_kind(new)
        if kind is not None and kind != base['plant']['kind']:
            _swap_case(base, kind)
        free = _free_mappings(base)
    if prefix == 'plant.':
        _refuse_moved_keys(base['kind'], new)
    for key, value in new.items():
        name = f'{prefix}{key}'
        if key not in base:
            raise ConfigError(f'unknown config key {name!r}')
        if isinstance(base[key], dict) and name not in free:
            if not isinstance(value, dict):
                raise ConfigError(f'config key {name!r} must be a mapping')
            merge(base[key], value, name + '.', free)
        else:
            base[key] = value


def _refuse_moved_keys(kind: str, plant: dict) -> None:
    """A case study's keys in the generic plant section (as config files and run folders
    written before each case had its own section spell them): refused, naming the new key."""
    case = _case(kind)
    generic = GENERIC_SECTIONS['plant'].defaults()
    moved = [key for key in plant if key not in generic and key in case.defaults]
    if moved:
        section = case.config_section
        keys, verb = ('keys', 'are') if len(moved) > 1 else ('key', 'is')
        raise ConfigError(
            f"config {keys} {', '.join(f'plant.{k}' for k in moved)} of case study {kind!r} "
            f"{verb} now {', '.join(f'{section}.{k}' for k in moved)}: its keys live in its "
            f'own section {section!r}, the plant section keeps only {", ".join(generic)}')


def parse_override(text: str) -> dict:
    """'a.b.c=value' -> {'a': {'b': {'c': value}}}, the value parsed as YAML."""
    if '=' not in text:
        raise ConfigError(f'override {text!r} is not key=value')
    key, raw = text.split('=', 1)
    key = key.strip()
    if not key:
        raise ConfigError(f'override {text!r} has an empty key')
    try:
        value = read_yaml(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f'override {key!r}: cannot parse value {raw!r}: {exc}') from exc
    node: dict = {}
    cursor = node
    parts = key.split('.')
    for part in parts[:-1]:
        cursor[part] = {}
        cursor = cursor[part]
    cursor[parts[-1]] = value
    return node


def read_config_file(path) -> dict | None:
    """A config file's mapping (YAML, or JSON by its suffix); None for an empty file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f'config file {str(path)!r} does not exist')
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == '.json' else read_yaml(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise ConfigError(f'config file {str(path)!r} is not valid: {exc}') from exc
    if data is not None and not isinstance(data, dict):
        raise ConfigError(f'config file {str(path)!r} must hold a mapping')
    return data


def merged_dict(layers: list[dict]) -> dict:
    """The defaults with `layers` (mappings, each as a file holds it) set in order."""
    # the case study (plant.kind) decides which section defaults exist: the last layer
    # that names it wins, as for any key
    kind = DEFAULT_KIND
    for layer in layers:
        kind = _new_kind(layer) if _new_kind(layer) is not None else kind
    cfg = default_dict(kind)
    for layer in layers:
        merge(cfg, layer)
    return cfg


def load_config(path: str | Path | None = None, overrides=()) -> Settings:
    """The checked settings of a config file (None: the defaults) and `key=value`
    overrides."""
    data = read_config_file(path) if path is not None else None
    layers = ([data] if data else []) + [parse_override(text) for text in overrides]
    return Settings.from_dict(merged_dict(layers))


def settings_from(data: dict, overrides=()) -> Settings:
    """Settings of a config mapping (a resolved config.yaml, summary.json's config) with
    `key=value` overrides."""
    return Settings.from_dict(merged_dict([data] + [parse_override(t) for t in overrides]))


def _nested(values: dict) -> dict:
    """{'a.b': v} -> {'a': {'b': v}}."""
    out: dict = {}
    for dotted, value in values.items():
        node = out
        *parents, last = dotted.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return out


def override(cfg: Settings, values: dict) -> Settings:
    """cfg with {dotted key: value} set (as --set would), checked again."""
    return Settings.from_dict(merged_dict([cfg.to_dict(), _nested(values)]))


__all__ = ['load_config', 'override', 'settings_from', 'default_config', 'default_dict', 'merged_dict',
           'parse_override', 'read_yaml', 'read_config_file', 'merge', 'DEFAULT_KIND']
