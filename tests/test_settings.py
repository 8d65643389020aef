"""The typed settings: frozen sections that check themselves, the case studies' own
defaults, and the one method table."""
import dataclasses
import pickle

import pytest
import yaml

from mlmpc_core import case_study, methods
from mlmpc_core.config import (ConfigError, MpcSettings, OsqpSettings, Settings,
                               default_dict, load_config, override, read_yaml, settings_from)
from mlmpc_core.config.model import GENERIC_SECTIONS, generic_defaults
from mlmpc_core.section import REQUIRED

CASES = ('reactor', 'rbd', 'cott_macchietto')


def _required(d: dict, prefix=''):
    for key, value in d.items():
        if isinstance(value, dict):
            yield from _required(value, f'{prefix}{key}.')
        elif value is REQUIRED:
            yield f'{prefix}{key}'


@pytest.mark.parametrize('kind', CASES)
def test_settings_are_frozen_and_round_trip_through_the_resolved_yaml(kind):
    cfg = load_config(None, [f'plant.kind={kind}'])
    assert isinstance(cfg, Settings)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.mpc.horizon = 3
    # what a node reads back from the launcher's config.yaml is the same settings
    text = yaml.safe_dump(cfg.to_dict(), sort_keys=False)
    assert settings_from(read_yaml(text)) == cfg
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    assert getattr(cfg, cfg.case_study.config_section) is cfg.case


def test_mapping_and_list_values_are_read_only():
    cfg = load_config()
    with pytest.raises(TypeError):
        cfg.reactor.theta_schedule[3] = 0.07
    assert isinstance(cfg.reference.points, tuple)


def test_the_generic_defaults_hold_no_process_units():
    """Every key in a process's units has no generic value; every shipped case gives all."""
    required = set(_required(generic_defaults()))
    assert {'plant.dt', 'plant.batch_minutes', 'mpc.u_min', 'mpc.u_max', 'mpc.Q',
            'mpc.u_init', 'learner.theta_hat0', 'learner.theta_max'} <= required
    assert generic_defaults()['reference']['points'] is None
    assert generic_defaults()['mpc']['adaptation']['meas_std'] is None
    for kind in CASES:
        assert not set(_required(default_dict(kind))), kind


def test_a_case_that_omits_a_key_in_its_units_is_refused_naming_it():
    base = type(case_study.get_case('cott_macchietto'))

    class Partial(base):
        name = 'partial'
        generic_defaults = {k: v for k, v in base.generic_defaults.items()
                            if k not in ('plant', 'nmpc')}
    case_study._LOADED['partial'] = Partial()
    try:
        # every campaign reads the sample time: no generic value, refused at once
        with pytest.raises(ConfigError, match=r"'plant\.dt' has no generic default: "
                                              r"case study 'partial'"):
            load_config(None, ['plant.kind=partial'])
        given = ['plant.kind=partial', 'plant.dt=0.5', 'plant.batch_minutes=120.0']
        assert load_config(None, given).nmpc.tol is None  # only the nmpc bound reads it
        with pytest.raises(ConfigError, match=r"'nmpc\.tol' must be given .* for "
                                              r"learner.method nmpc: case study 'partial'"):
            load_config(None, given + ['learner.method=nmpc'])
        assert load_config(None, given + ['learner.method=nmpc', 'nmpc.tol=0.01']).nmpc.tol \
            == 0.01
        with pytest.raises(ConfigError, match=r"'mpc\.adaptation\.meas_std' must be given"):
            load_config(None, given + ['mpc.online_adaptation=true'])
    finally:
        case_study._LOADED.pop('partial')


def test_each_section_checks_itself_and_names_the_key():
    good = default_dict()['mpc']
    assert MpcSettings.from_dict(good, 'mpc').horizon == 30
    with pytest.raises(ConfigError, match=r"'mpc\.horizon' must be an integer"):
        MpcSettings.from_dict({**good, 'horizon': 2.5}, 'mpc')
    with pytest.raises(ConfigError, match=r"'mpc\.u_min' must be <= 'mpc\.u_max'"):
        MpcSettings.from_dict({**good, 'u_min': 99.0}, 'mpc')
    with pytest.raises(ConfigError, match=r"unknown config key 'mpc\.osqp\.rho0'"):
        MpcSettings.from_dict({**good, 'osqp': {**good['osqp'], 'rho0': 1}}, 'mpc')
    with pytest.raises(ConfigError, match=r"'mpc\.solver' must be 'osqp' or 'daqp'"):
        MpcSettings.from_dict({**good, 'solver': 'gurobi'}, 'mpc')
    with pytest.raises(ConfigError, match=r"'x\.eps_abs' must be > 0"):
        OsqpSettings.from_dict({**good['osqp'], 'eps_abs': 0.0}, 'x')


def test_values_stay_as_the_file_gave_them():
    """An int stays an int (config.yaml and summary.json read as they were written)."""
    cfg = load_config(None, ['mpc.Q=1000000', 'mpc.horizon=12'])
    assert type(cfg.mpc.Q) is int and cfg.to_dict()['mpc']['Q'] == 1000000
    assert cfg.to_dict()['reactor']['theta_schedule'] == {1: 0.09, 7: 0.05}
    assert override(cfg, {'mpc.horizon': 20}).mpc.horizon == 20 and cfg.mpc.horizon == 12
    assert cfg.mpc.horizon_for(8) == 8 and cfg.mpc.horizon_for(400) == 12


def test_the_method_table_owns_every_method():
    for name, method in methods.METHODS.items():
        cfg = load_config(None, [f'learner.method={name}'])
        assert methods.method_of(cfg) is method
        assert callable(method.controller) and callable(method.estimator)
    adaptive = {m for m, spec in methods.METHODS.items() if spec.adapts}
    assert adaptive == {'m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'none'}
    assert [m for m, spec in methods.METHODS.items() if spec.needs_u_ff] == ['ilc']
    for spec in methods.METHODS.values():  # what a method needs is a real config key
        cfg = load_config()
        assert all(cfg.value(key) is not None for key in spec.needs), spec.name


def test_a_new_method_is_one_table_entry(monkeypatch):
    """A method the table gains runs wherever the case study lists it."""
    from mlmpc_core.estimators import NoLearning

    entry = methods.Method('frozen_d', methods.METHODS['m1'].controller, NoLearning)
    monkeypatch.setitem(methods.METHODS, 'frozen_d', entry)
    reactor = case_study.get_case('reactor')
    monkeypatch.setattr(type(reactor), 'methods', reactor.methods + ('frozen_d',))
    cfg = load_config(None, ['learner.method=frozen_d', 'plant.batch_minutes=4.0'])
    assert type(methods.make_controller(cfg)).__name__ == 'MlMpc'
    assert isinstance(methods.make_learner(cfg), NoLearning)
    # the model check and the adaptation rule read the same entry
    assert load_config(None, ['learner.method=frozen_d', 'mpc.online_adaptation=true'])


def test_the_generic_sections_are_what_a_file_holds():
    assert list(load_config().to_dict()) == ['batches', 'seed', *GENERIC_SECTIONS, 'reactor']
