"""Configuration: unknown keys and bad values are refused with a message naming the key;
overrides are parsed as YAML; theta_schedule maps batches to the plant's theta."""
import subprocess
import sys
from pathlib import Path

import pytest

from mlmpc_core.config import ConfigError, load_config, parse_override, theta_for_batch

REPO = Path(__file__).resolve().parents[1]


def test_defaults_are_the_paper_settings():
    cfg = load_config()
    assert cfg['mpc']['horizon'] == 30
    assert cfg['mpc']['Q'] == cfg['mpc']['R'] == 1e6
    assert (cfg['mpc']['u_min'], cfg['mpc']['u_max']) == (10.0, 50.0)
    assert cfg['learner']['theta_hat0'] == 3.0
    assert cfg['batches'] == 10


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
    ('plant.theta_schedule={2: 0.05}', 'plant.theta_schedule'),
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
    assert cfg['mpc']['horizon'] == 12 and cfg['batches'] == 3
    assert cfg['learner']['m2']['lambda'] == 50


def test_theta_schedule_mapping():
    cfg = load_config()
    assert [theta_for_batch(cfg, b) for b in (1, 6, 7, 10)] == [0.09, 0.09, 0.05, 0.05]
    # string keys (JSON / YAML quoting) become batch numbers; the last entry at or before wins
    cfg = load_config(None, ["plant.theta_schedule={'1': 0.1, '3': 0.2, 5: 0.3}"])
    assert cfg['plant']['theta_schedule'] == {1: 0.1, 3: 0.2, 5: 0.3}
    assert [theta_for_batch(cfg, b) for b in range(1, 7)] == [0.1, 0.1, 0.2, 0.2, 0.3, 0.3]


def test_config_files_load():
    for f in sorted((REPO / 'config').glob('reactor_*.yaml')):
        cfg = load_config(f)
        method = f.stem.split('_', 1)[1]
        assert cfg['learner']['method'] == ('m1' if method == 'default' else method), f


def test_script_exits_2_naming_the_key(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / 'scripts' / 'run_campaign.py'),
                           '--set', 'mpc.horizn=3', '--offline', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert 'mpc.horizn' in proc.stderr
