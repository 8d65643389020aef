"""A campaign's config as typed, frozen settings: one section each (plant, reference,
mpc, learner, nmpc, output) and the case study's own (`cfg.reactor`), each checking
itself; read once per process by `load_config` and passed down as the object.

    cfg = load_config('config/reactor_m2.yaml', ['mpc.horizon=20'])
    cfg.mpc.horizon, cfg.learner.m2.lambda_, cfg.reactor.theta_schedule, cfg.n_samples
    cfg.to_dict()        # the resolved config, as config.yaml and summary.json hold it
    override(cfg, {'mpc.horizon': 20})   # a new, checked Settings with keys set

Built on the standard library's frozen dataclasses: values stay exactly as the file
gave them (an int stays an int, so summary.json and the nodes' config.yaml are what
they were), checking is a few lines per section, and no dependency is added for it.
"""
from ..section import ConfigError, Section, check_schedule, check_value
from .load import (default_config, default_dict, load_config, merge, merged_dict, override,
                   parse_override, read_config_file, read_yaml, settings_from)
from .model import Settings
from .sections import (AdaptationSettings, IlcSettings, IlmpcSettings, LearnerSettings,
                       M1LsSettings, M1Settings, M2Settings, M3Settings, MpcSettings,
                       NmpcSettings, OsqpSettings, OutputSettings, PlantSettings,
                       ReferenceSettings)

__all__ = ['ConfigError', 'Section', 'Settings', 'check_schedule', 'check_value',
           'default_config', 'default_dict', 'load_config', 'merge', 'merged_dict', 'override',
           'parse_override', 'read_config_file', 'read_yaml', 'settings_from',
           'AdaptationSettings', 'IlcSettings', 'IlmpcSettings', 'LearnerSettings',
           'M1LsSettings', 'M1Settings', 'M2Settings', 'M3Settings', 'MpcSettings',
           'NmpcSettings', 'OsqpSettings', 'OutputSettings', 'PlantSettings',
           'ReferenceSettings']
