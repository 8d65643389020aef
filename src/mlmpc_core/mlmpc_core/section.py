"""A config section as a frozen dataclass that checks itself.

Each field's annotation is its type (int, float, bool, str, a Literal of choices, a
nested Section, or any of these | None) and is checked when the section is built; a
field's metadata adds bounds (`positive`, `nonneg`) and the key spelling where it is not
a Python name (`key='lambda'`). `check()` adds the rules that span fields. Every refusal
is a ConfigError naming the dotted key.

Here and not in `settings/` because case studies build their own sections on it, and the
settings package imports the case-study registry.
"""
from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any, ClassVar, Literal, Union, get_args, get_origin


class ConfigError(ValueError):
    """A configuration key or value is not acceptable; the message names it."""


class _Required:
    """The default of a key that has no generic value: the case study (or the config)
    must give it."""

    def __repr__(self) -> str:
        return 'REQUIRED'

    def __deepcopy__(self, memo):
        return self


REQUIRED: Any = _Required()


def setting(default=dataclasses.MISSING, *, positive=False, nonneg=False, key=None,
            default_factory=dataclasses.MISSING):
    """A section field with its bounds and, where it differs from the field's name, the
    key's spelling in the config."""
    meta = {'positive': positive, 'nonneg': nonneg}
    if key is not None:
        meta['key'] = key
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def key_of(f: dataclasses.Field) -> str:
    return f.metadata.get('key', f.name)


class FrozenDict(dict):
    """A mapping value of a section (a schedule): read-only, picklable, JSON-able."""

    def _refuse(self, *args, **kwargs):
        raise TypeError('a config section is frozen: build new settings (config.override)')

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = _refuse
    __ior__ = _refuse

    def __reduce__(self):
        return FrozenDict, (dict(self),)

    def __hash__(self):
        return hash(tuple(self.items()))


def freeze(value):
    """Lists become tuples and mappings read-only, all the way down."""
    if isinstance(value, dict):
        return FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value):
    """freeze's inverse: plain dicts and lists, as a config file holds them."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, dict):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


def check_value(dotted: str, value, *, positive=False, nonneg=False, integer=False) -> None:
    """Refuse a value that is not a finite number of the kind, naming `dotted`."""
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or not math.isfinite(value):
        kind = 'an integer' if integer else 'a finite number'
        raise ConfigError(f'config key {dotted!r} must be {kind}, got {value!r}')
    if positive and value <= 0:
        raise ConfigError(f'config key {dotted!r} must be > 0, got {value!r}')
    if nonneg and value < 0:
        raise ConfigError(f'config key {dotted!r} must be >= 0, got {value!r}')


def check_schedule(dotted: str, node, *, from_batch_1: bool = False) -> dict:
    """A batch schedule {first batch: value} with integer keys >= 1, sorted; string keys
    (JSON / YAML quoting) become integers. from_batch_1: it must be non-empty and give
    batch 1's value. The values are the caller's to check."""
    if not isinstance(node, dict) or (from_batch_1 and not node):
        raise ConfigError(f'config key {dotted!r} must be a '
                          f"{'non-empty ' if from_batch_1 else ''}mapping first batch -> value")
    clean = {}
    for first, value in node.items():
        try:
            first_i = int(first)
        except (TypeError, ValueError):
            raise ConfigError(f'config key {dotted!r} has a non-integer batch {first!r}')
        if first_i < 1 or isinstance(first, bool):
            raise ConfigError(f'config key {dotted!r} entry {first!r} needs a batch >= 1')
        clean[first_i] = value
    if from_batch_1 and 1 not in clean:
        raise ConfigError(f'config key {dotted!r} must give the value of batch 1')
    return dict(sorted(clean.items()))


def check_choice(dotted: str, value, choices) -> None:
    if value not in choices:
        names = [repr(c) for c in choices]
        listed = names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"
        raise ConfigError(f'config key {dotted!r} must be {listed}, got {value!r}')


def _section_type(tp):
    return tp if isinstance(tp, type) and issubclass(tp, Section) else None


def _split_optional(tp):
    """(the type without None, whether None is allowed)."""
    if get_origin(tp) in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        return (args[0] if len(args) == 1 else Union[tuple(args)]), len(args) < len(get_args(tp))
    return tp, False


def _check_typed(dotted: str, value, tp, meta) -> None:
    tp, optional = _split_optional(tp)
    if value is None and optional:
        return
    if get_origin(tp) is Literal:
        check_choice(dotted, value, get_args(tp))
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f'config key {dotted!r} must be true or false, got {value!r}')
    elif tp in (int, float):
        check_value(dotted, value, positive=meta.get('positive', False),
                    nonneg=meta.get('nonneg', False), integer=tp is int)
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f'config key {dotted!r} must be a string, got {value!r}')
    # other annotations (mappings, lists, unions of them) are the section's check() to test


@dataclasses.dataclass(frozen=True)
class Section:
    """Base of every config section. A subclass is a frozen, keyword-only dataclass."""

    # keys whose value is a mapping set as a whole (a file replaces it, never merges)
    FREE: ClassVar[tuple] = ()

    @classmethod
    def _fields(cls):
        hints = typing.get_type_hints(cls)
        return [(f, hints[f.name]) for f in dataclasses.fields(cls)]

    @classmethod
    def defaults(cls) -> dict:
        """{key: default} with nested sections as dicts; REQUIRED where none is generic."""
        out = {}
        for f, tp in cls._fields():
            sub = _section_type(tp)
            if sub is not None:
                out[key_of(f)] = sub.defaults()
            elif f.default is not dataclasses.MISSING:
                out[key_of(f)] = thaw(f.default)
            elif f.default_factory is not dataclasses.MISSING:
                out[key_of(f)] = thaw(f.default_factory())
            else:
                out[key_of(f)] = REQUIRED
        return out

    @classmethod
    def from_dict(cls, data, path: str, owner: str = ''):
        """The section from a mapping of every key (a merged config's section), checked.
        owner: who must give a REQUIRED key (named in the refusal)."""
        if not isinstance(data, dict):
            raise ConfigError(f'config key {path!r} must be a mapping')
        known = {key_of(f) for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown config key '{path}.{unknown[0]}'")
        kwargs = {}
        for f, tp in cls._fields():
            key, dotted = key_of(f), f'{path}.{key_of(f)}'
            if key not in data or data[key] is REQUIRED:
                raise ConfigError(f'config key {dotted!r} has no generic default: '
                                  f'{owner or "the config"} must give it')
            sub = _section_type(tp)
            if sub is not None:
                kwargs[f.name] = sub.from_dict(data[key], dotted, owner)
                continue
            _check_typed(dotted, data[key], tp, f.metadata)
            kwargs[f.name] = freeze(data[key])
        return cls(**kwargs).checked(path)

    def checked(self, path: str):
        """The section after its cross-field rules (check); a section that normalises a
        value (a schedule's keys) returns a replaced copy."""
        self.check(path)
        return self

    def check(self, path: str) -> None:
        """Rules that span fields; ConfigError naming the key."""

    def replace(self, **changes):
        """A copy with fields changed (by field name), the values frozen; unchecked."""
        return dataclasses.replace(self, **{k: freeze(v) for k, v in changes.items()})

    def to_dict(self) -> dict:
        """{key: value} as a config file holds it (lists, plain mappings)."""
        return {key_of(f): thaw(getattr(self, f.name)) for f in dataclasses.fields(self)}


def section(cls):
    """Decorator: cls as a frozen, keyword-only Section dataclass."""
    return dataclasses.dataclass(frozen=True, kw_only=True)(cls)


__all__ = ['ConfigError', 'REQUIRED', 'Section', 'section', 'setting', 'check_value',
           'check_schedule', 'check_choice', 'freeze', 'thaw', 'key_of', 'FrozenDict']
