"""Configuration: unknown keys and bad values are refused with a message naming the key;
overrides are parsed as YAML; theta_schedule maps batches to the plant's theta."""
import subprocess
import sys
from pathlib import Path

import pytest

from mlmpc_core.config import ConfigError, load_config, parse_override

REPO = Path(__file__).resolve().parents[1]


def test_defaults_are_the_paper_settings():
    cfg = load_config()
    assert cfg.mpc.horizon == 30
    assert cfg.mpc.Q == cfg.mpc.R == 1e6
    assert (cfg.mpc.u_min, cfg.mpc.u_max) == (10.0, 50.0)
    assert cfg.learner.theta_hat0 == 3.0
    assert cfg.batches == 10


def test_unknown_key_is_refused_and_named():
    with pytest.raises(ConfigError, match=r"mpc\.horizn"):
        load_config(None, ['mpc.horizn=20'])
    with pytest.raises(ConfigError, match=r"'bogus'"):
        load_config(None, ['bogus=1'])


def test_unknown_key_in_file_is_refused(tmp_path):
    f = tmp_path / 'c.yaml'
    f.write_text('learner:\n  method: m2\n  lamda: 3\n')
    with pytest.raises(ConfigError, match=r"learner\.lamda"):
        load_config(f)


@pytest.mark.parametrize('override, key', [
    ('mpc.horizon=0', 'mpc.horizon'),
    ('mpc.horizon=2.5', 'mpc.horizon'),
    ('mpc.Q=-1', 'mpc.Q'),
    ('learner.method=m9', 'learner.method'),
    ('plant.dt=abc', 'plant.dt'),
    ('mpc.u_min=60', 'mpc.u_min'),
    ('reactor.theta_schedule={2: 0.05}', 'reactor.theta_schedule'),
    ('nmpc.max_iter=0', 'nmpc.max_iter'),
    ('output.figures=maybe', 'output.figures'),
])
def test_bad_value_is_refused_and_named(override, key):
    with pytest.raises(ConfigError) as exc:
        load_config(None, [override])
    assert key in str(exc.value)


def test_override_parsing():
    assert parse_override('a.b.c=3') == {'a': {'b': {'c': 3}}}
    assert parse_override('x=0.5') == {'x': 0.5}
    assert parse_override('x=[1, 2]') == {'x': [1, 2]}
    assert parse_override('x=null') == {'x': None}
    assert parse_override('learner.method=m1_ls') == {'learner': {'method': 'm1_ls'}}
    with pytest.raises(ConfigError):
        parse_override('no_equals_sign')
    cfg = load_config(None, ['mpc.horizon=12', 'learner.m2.lambda=50', 'batches=3'])
    assert cfg.mpc.horizon == 12 and cfg.batches == 3
    assert cfg.learner.m2.lambda_ == 50


def test_theta_schedule_mapping():
    cfg = load_config()
    assert [cfg.theta_for_batch(b) for b in (1, 6, 7, 10)] == [0.09, 0.09, 0.05, 0.05]
    # string keys (JSON / YAML quoting) become batch numbers; the last entry at or before wins
    cfg = load_config(None, ["reactor.theta_schedule={'1': 0.1, '3': 0.2, 5: 0.3}"])
    assert cfg.reactor.theta_schedule == {1: 0.1, 3: 0.2, 5: 0.3}
    assert [cfg.theta_for_batch(b) for b in range(1, 7)] == [0.1, 0.1, 0.2, 0.2, 0.3, 0.3]


# campaign files whose name is not <kind>_<method>.yaml: (plant.kind, learner.method)
NAMED_OTHERWISE = {'cott_macchietto': ('cott_macchietto', 'm1')}


def test_config_files_load():
    files = sorted((REPO / 'config').glob('*.yaml'))
    assert {'reactor_default', 'rbd_m1', 'cott_macchietto'} <= {f.stem for f in files}
    for f in files:
        cfg = load_config(f)
        kind, method = NAMED_OTHERWISE.get(f.stem) or f.stem.split('_', 1)
        if method == 'default':
            method = 'm1'
        assert (cfg.plant.kind, cfg.learner.method) == (kind, method), f


def test_deployment_files_load():
    """config/deployments/ holds deployment files (the campaign's --deployment), read by
    the deployment loader: each places every node of the graph, or runs a fleet."""
    from mlmpc_bringup.deployment import load
    from mlmpc_ros.names import ROLES
    files = sorted((REPO / 'config' / 'deployments').glob('*.yaml'))
    assert {'three_hosts', 'fleet_three_hosts'} <= {f.stem for f in files}
    for f in files:
        dep = load(f, list(ROLES))
        assert dep.placed or dep.fleet is not None, f
        if dep.placed:
            assert sorted(n for nodes in dep.hosts.values() for n in nodes) == sorted(ROLES), f
        assert (dep.fleet is not None) == f.stem.startswith('fleet_'), f


def test_script_exits_2_naming_the_key(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'run_campaign.py'),
                           '--set', 'mpc.horizn=3', '--offline', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'mpc.horizn' in proc.stderr


def test_yaml_floats_need_no_dot_or_exponent_sign(tmp_path):
    """YAML 1.1 (PyYAML) reads 1.0e6 and 1e6 as strings; a config means the numbers."""
    f = tmp_path / 'c.yaml'
    f.write_text('mpc:\n  Q: 1.0e6\n  R: 1e6\n  P: 2.5E+5\n  inaccurate_tol: 1.e-4\n'
                 'learner:\n  method: "1e6"\n')
    with pytest.raises(ConfigError, match="learner.method.*'1e6'"):  # quoted: a string
        load_config(f)
    f.write_text('mpc:\n  Q: 1.0e6\n  R: 1e6\n  P: 2.5E+5\n  inaccurate_tol: 1.e-4\n')
    m = load_config(f).mpc
    assert (m.Q, m.R, m.P, m.inaccurate_tol) == (1e6, 1e6, 2.5e5, 1e-4)
    assert all(type(getattr(m, k)) is float for k in ('Q', 'R', 'P', 'inaccurate_tol'))
    assert parse_override('mpc.Q=1.0e6') == {'mpc': {'Q': 1e6}}
    assert parse_override('x=1_000') == {'x': 1000} and parse_override('x=e6') == {'x': 'e6'}


def test_a_case_studys_keys_in_the_plant_section_are_refused_naming_the_new_key(tmp_path):
    """The layout of old run folders (the reactor's keys under plant)."""
    with pytest.raises(ConfigError, match=r"plant\.theta_schedule .* is now "
                                          r"reactor\.theta_schedule"):
        load_config(None, ['plant.theta_schedule={1: 0.1}'])
    old = tmp_path / 'run'
    old.mkdir()
    (old / 'config.yaml').write_text('plant:\n  kind: reactor\n  dt: 0.2\n  noise_std: 0.1\n'
                                     '  theta_schedule: {1: 0.09}\n')
    with pytest.raises(ConfigError, match=r"plant\.noise_std, plant\.theta_schedule .* are "
                                          r"now reactor\.noise_std, reactor\.theta_schedule"):
        load_config(old / 'config.yaml')
    from mlmpc_core.warm_start import WarmStartError, source_config
    with pytest.raises(WarmStartError, match=r'reactor\.noise_std'):
        source_config(old, load_config())
    assert set(load_config().plant.to_dict()) == {'kind', 'dt', 'batch_minutes', 'interface',
                                                  'noise_redraw_batches'}


def test_a_case_study_gives_its_own_generic_defaults():
    cm = load_config(None, ['plant.kind=cott_macchietto'])
    assert (cm.plant.dt, cm.plant.batch_minutes) == (0.5, 120.0)
    assert cm.mpc.R == 1e4 and cm.mpc.u_max == 120.0
    assert cm.reference.points == ((0.0, 20.0), (30.0, 90.0), (120.0, 90.0))
    assert cm.nmpc.substeps == 1 and cm.nmpc.tol == 1e-3
    rbd = load_config(None, ['plant.kind=rbd'])
    assert (rbd.plant.dt, rbd.mpc.u_min, rbd.learner.theta_hat0) == (2.0, -50.0, 0.05)
    # a file for one case, switched to another: what the file set stays, keys it left at
    # their default take the new case's
    swapped = load_config(REPO / 'config' / 'reactor_m2.yaml',
                          ['mpc.R=7.0', 'plant.kind=cott_macchietto', 'learner.method=m2'])
    assert swapped.mpc.R == 7.0 and swapped.plant.dt == 0.5
    assert swapped.mpc.u_max == 120.0 and 'reactor' not in swapped.to_dict()


def test_a_case_study_may_give_defaults_only_for_generic_keys():
    from mlmpc_core import case_study

    class Bad(type(case_study.get_case('cott_macchietto'))):
        name = 'bad_defaults'
        generic_defaults = {'mpc': {'horizn': 20}}
    case_study._LOADED['bad_defaults'] = Bad()
    try:
        with pytest.raises(ConfigError, match=r"'bad_defaults' gives a default for "
                                              r"'mpc\.horizn'"):
            load_config(None, ['plant.kind=bad_defaults'])
    finally:
        case_study._LOADED.pop('bad_defaults')
