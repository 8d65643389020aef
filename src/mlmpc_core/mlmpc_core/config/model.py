"""Settings: a campaign's whole config, one frozen section each, and the case study's own
section under its name (`cfg.reactor`, `cfg.rbd`, ...)."""
from __future__ import annotations

from dataclasses import dataclass

from ..case_study import CaseStudy, get_case
from ..methods import METHODS
from ..section import ConfigError, Section, check_value
from .sections import (LearnerSettings, MpcSettings, NmpcSettings, OpcuaSettings,
                       OutputSettings, PlantSettings, ReferenceSettings)

# the generic sections, in the order a config file and summary.json hold them
GENERIC_SECTIONS = {'plant': PlantSettings, 'reference': ReferenceSettings,
                    'mpc': MpcSettings, 'learner': LearnerSettings, 'nmpc': NmpcSettings,
                    'output': OutputSettings, 'opcua': OpcuaSettings}
TOP_LEVEL = {'batches': 10, 'seed': 0}


def generic_defaults() -> dict:
    """Every generic key with its default (REQUIRED where a case study must give it)."""
    return {**TOP_LEVEL, **{name: cls.defaults() for name, cls in GENERIC_SECTIONS.items()}}


@dataclass(frozen=True)
class Settings:
    batches: int
    seed: int
    plant: PlantSettings
    reference: ReferenceSettings
    mpc: MpcSettings
    learner: LearnerSettings
    nmpc: NmpcSettings
    output: OutputSettings
    opcua: OpcuaSettings
    case: Section  # the case study's section, also reachable by its name

    def __getattr__(self, name: str):
        # only called for names that are not fields: the case's section by its name (read
        # through __dict__, so a half-built copy, as copy and pickle make, does not recurse)
        fields = self.__dict__
        if 'plant' in fields and name == get_case(fields['plant'].kind).config_section:
            return fields['case']
        raise AttributeError(f'{type(self).__name__} has no section {name!r}')

    @property
    def case_study(self) -> CaseStudy:
        return get_case(self.plant.kind)

    @property
    def n_samples(self) -> int:
        """K, the samples of a batch."""
        return self.plant.n_samples

    def theta_for_batch(self, batch: int) -> float:
        """The plant's true theta in `batch`, as its case study schedules it."""
        return float(self.case_study.theta_for_batch(self, int(batch)))

    @classmethod
    def from_dict(cls, data: dict) -> 'Settings':
        """Checked settings from a merged config (every key present)."""
        case = get_case(data['plant']['kind'])
        owner = f'case study {case.name!r} (CaseStudy.generic_defaults) or the config'
        for key in TOP_LEVEL:
            if key not in data:
                raise ConfigError(f'config key {key!r} is missing')
        check_value('batches', data['batches'], positive=True, integer=True)
        check_value('seed', data['seed'], nonneg=True, integer=True)
        known = set(TOP_LEVEL) | set(GENERIC_SECTIONS) | {case.config_section}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'unknown config key {unknown[0]!r}')
        sections = {name: sec.from_dict(data.get(name, {}), name, owner)
                    for name, sec in GENERIC_SECTIONS.items()}
        own = case.settings.from_dict(data.get(case.config_section, {}), case.config_section,
                                      f'case study {case.name!r}')
        settings = cls(batches=data['batches'], seed=data['seed'], case=own, **sections)
        settings.check()
        return settings

    def check(self) -> None:
        """The rules across sections: the method and the case study."""
        case = self.case_study
        method = self.learner.method
        if method not in METHODS:
            raise ConfigError(f"config key 'learner.method' must be one of "
                              f"{', '.join(METHODS)}, got {method!r}")
        if method not in case.methods:
            raise ConfigError(f"config key 'learner.method': plant.kind {case.name!r} "
                              f"supports {', '.join(case.methods)}, got {method!r}")
        if METHODS[method].needs_exact_model and \
                type(case).exact_model is CaseStudy.exact_model:
            raise ConfigError(f"config key 'learner.method': {method} needs an exact model, "
                              f'and case study {case.name!r} lists {method} without one '
                              '(CaseStudy.exact_model)')
        for dotted in METHODS[method].needs:
            if self.value(dotted) is None:
                raise ConfigError(f'config key {dotted!r} must be given (in the process\'s '
                                  f'units) for learner.method {method}: case study '
                                  f'{case.name!r} gives no value')
        if self.mpc.online_adaptation and not METHODS[method].adapts:
            adaptive = ', '.join(m.name for m in METHODS.values() if m.adapts)
            raise ConfigError("config key 'mpc.online_adaptation' works with learner.method "
                              f'{adaptive}, got {method!r}')
        if self.plant.interface == 'opcua':
            self.opcua.check_usable()
        case.check(self)

    def value(self, dotted: str):
        """The value of a dotted key, e.g. 'learner.m2.noise_floor'."""
        node = self.to_dict()
        for part in dotted.split('.'):
            node = node[part]
        return node

    def to_dict(self) -> dict:
        """The resolved config as a file holds it (what each node reads, summary.json)."""
        out = {key: getattr(self, key) for key in TOP_LEVEL}
        out.update({name: getattr(self, name).to_dict() for name in GENERIC_SECTIONS})
        out[self.case_study.config_section] = self.case.to_dict()
        return out


__all__ = ['Settings', 'GENERIC_SECTIONS', 'TOP_LEVEL', 'generic_defaults']
