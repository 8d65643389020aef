"""The launcher's decisions, without ROS: supervised restarts (RestartPolicy), what a run
may do with its folder (refuse / --force / --resume), and the config diff it names."""
import hashlib
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from mlmpc_bringup import run_folder as rf
from mlmpc_bringup.respawn import GiveUp, NodeState, Restart, RestartPolicy
from mlmpc_core.config import load_config

ROOT = Path(__file__).resolve().parent.parent

RUN_CAMPAIGN = str(ROOT / 'scripts' / 'run_campaign.py')


# --- RestartPolicy ---------------------------------------------------------------------------

def test_restarts_back_off_then_give_up():
    p = RestartPolicy(max_restarts=3, backoff_s=(0.5, 1.0, 2.0))
    assert p.state is NodeState.RUNNING and not p.due(0.0)
    t = 10.0
    for n, delay in enumerate((0.5, 1.0, 2.0), start=1):
        d = p.on_exit(-9, t)
        assert d == Restart(at=t + delay, delay_s=delay, restart=n, limit=3)
        assert p.state is NodeState.BACKING_OFF
        assert not p.due(t + delay - 1e-6) and p.due(t + delay)
        p.restarted(t + delay)
        assert p.state is NodeState.RUNNING and p.restarts == n
        t += 100.0
    d = p.on_exit(1, t)
    assert isinstance(d, GiveUp) and 'gave up after 3 restarts' in d.reason
    assert p.state is NodeState.GAVE_UP and not p.due(t + 1e6)
    with pytest.raises(RuntimeError):
        p.on_exit(1, t)


def test_the_last_backoff_repeats_and_zero_restarts_gives_up_at_once():
    p = RestartPolicy(max_restarts=5, backoff_s=(0.1, 0.3))
    delays = []
    for i in range(5):
        d = p.on_exit(1, float(i))
        delays.append(d.delay_s)
        p.restarted(d.at)
    assert delays == [0.1, 0.3, 0.3, 0.3, 0.3]
    assert isinstance(RestartPolicy(max_restarts=0).on_exit(1, 0.0), GiveUp)


def test_a_config_error_is_not_restarted():
    """Exit code 2 is run_node's 'bad config or parameter': the same argv fails again."""
    p = RestartPolicy()
    d = p.on_exit(2, 0.0)
    assert isinstance(d, GiveUp) and 'bad config' in d.reason
    assert p.state is NodeState.GAVE_UP


def test_restarts_older_than_the_window_no_longer_count():
    def twice_restarted():  # restarted at 1 s and at 11 s
        p = RestartPolicy(max_restarts=2, backoff_s=(1.0,), window_s=60.0)
        for t in (0.0, 10.0):
            p.restarted(p.on_exit(1, t).at)
        return p
    # at 30 s both are within 60 s: budget spent
    assert isinstance(twice_restarted().on_exit(1, 30.0), GiveUp)
    # at 65 s the first has left the window: this is restart 2 of 2 again
    d = twice_restarted().on_exit(1, 65.0)
    assert isinstance(d, Restart) and d.restart == 2


def test_misuse_is_refused():
    with pytest.raises(ValueError):
        RestartPolicy(max_restarts=-1)
    with pytest.raises(ValueError):
        RestartPolicy(backoff_s=(-1.0,))
    with pytest.raises(ValueError):
        RestartPolicy(window_s=0)
    with pytest.raises(RuntimeError):
        RestartPolicy().restarted(0.0)  # nothing pending


# --- run folder ------------------------------------------------------------------------------

def _cfg(*overrides):
    return load_config(None, ['batches=3', 'plant.batch_minutes=8.0', *overrides])


def _fake_campaign(out: Path, cfg: dict, batches=(1,)) -> None:
    """A folder as a stopped campaign leaves it (only the files the rules look at)."""
    out.mkdir(parents=True, exist_ok=True)
    rf.write_config(cfg, out)
    rf.new_campaign(out)
    (out / 'summary.json').write_text(json.dumps(
        {'method': 'm1', 'batches': [{'batch': b, 'error_norm': 1.0} for b in batches]}))
    for b in batches:
        (out / f'batch_{b:03d}.mcap').write_bytes(b'\x89MCAP0\r\n' + bytes([b]) * 50)
        (out / f'model_batch_{b:03d}.json').write_text('{}')
    (out / 'batch_002.mcap.tmp').write_bytes(b'cut')
    (out / 'trajectories').mkdir(exist_ok=True)
    (out / 'trajectories' / 'batch_001.npz').write_bytes(b'npz')
    (out / 'logs').mkdir(exist_ok=True)
    (out / 'logs' / 'learner.log').write_text('log')
    (out / 'error_norm.png').write_bytes(b'png')


def _snapshot(folder: Path) -> dict:
    """Every file's bytes (hashed) and every folder, by relative path."""
    snap = {}
    for path in sorted(folder.rglob('*')):
        rel = str(path.relative_to(folder))
        snap[rel] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else 'dir'
    return snap


@pytest.mark.parametrize('marker', ['summary.json', 'config.yaml', 'campaign.json',
                                    'batch_001.mcap', 'batch_003.mcap.tmp', 'trajectories/'])
def test_any_marker_means_the_folder_holds_a_campaign(tmp_path, marker):
    assert not rf.holds_campaign(tmp_path) and not rf.holds_campaign(tmp_path / 'absent')
    (tmp_path / 'notes.txt').write_text('mine')
    (tmp_path / 'logs').mkdir()
    assert not rf.holds_campaign(tmp_path)  # other files and logs/ alone are no campaign
    if marker.endswith('/'):
        (tmp_path / marker).mkdir()
    else:
        (tmp_path / marker).write_text('x')
    assert rf.holds_campaign(tmp_path)
    with pytest.raises(rf.RunFolderError) as err:
        rf.plan_run(tmp_path, _cfg())
    assert '--resume' in str(err.value) and '--force' in str(err.value)


def test_fresh_folder_and_force(tmp_path):
    assert rf.plan_run(tmp_path / 'new', _cfg()).mode == 'fresh'
    assert rf.plan_run(tmp_path, _cfg()).mode == 'fresh'  # empty
    out = tmp_path / 'run'
    _fake_campaign(out, _cfg())
    (out / 'notes.txt').write_text('the user\'s')
    (out / 'data').mkdir()
    (out / 'data' / 'plant.csv').write_text('1,2')
    plan = rf.plan_run(out, _cfg('mpc.horizon=25'), force=True)
    assert plan.mode == 'force' and plan.cfg.mpc.horizon == 25
    assert (out / 'summary.json').exists()  # deciding changed nothing
    campaign = rf.prepare(plan)
    # only what a campaign writes is gone; the new campaign's own files are there
    assert sorted(p.name for p in out.iterdir()) == \
        ['campaign.json', 'campaign.key', 'config.yaml', 'data', 'notes.txt']
    assert (out / 'data' / 'plant.csv').read_text() == '1,2'
    assert load_config(out / 'config.yaml').mpc.horizon == 25
    doc = json.loads((out / 'campaign.json').read_text())
    assert doc['campaign_id'] == campaign.campaign_id and len(campaign.campaign_id) == 16
    assert 'created' in doc and 'key_file' not in doc
    assert stat.S_IMODE((out / 'campaign.key').stat().st_mode) == 0o600
    assert campaign.key_file == (out / 'campaign.key').resolve()


def test_resume_needs_a_campaign_and_the_same_config(tmp_path):
    with pytest.raises(rf.RunFolderError, match='holds no campaign'):
        rf.plan_run(tmp_path, None, resume=True)
    with pytest.raises(rf.RunFolderError, match='exclude each other'):
        rf.plan_run(tmp_path, None, resume=True, force=True)
    cfg = _cfg()
    _fake_campaign(tmp_path, cfg, batches=(1,))
    before = _snapshot(tmp_path)
    plan = rf.plan_run(tmp_path, None, resume=True)  # no config given: the folder's
    assert plan.mode == 'resume' and plan.cfg == cfg and plan.done == (1,)
    assert rf.plan_run(tmp_path, _cfg(), resume=True).mode == 'resume'  # equal: fine
    with pytest.raises(rf.RunFolderError) as err:
        rf.plan_run(tmp_path, _cfg('mpc.horizon=25', 'learner.method=m2'), resume=True)
    text = str(err.value)
    assert 'mpc.horizon: 30 (folder) vs 25 (given)' in text
    assert 'learner.method: "m1" (folder) vs "m2" (given)' in text
    assert 'batches' not in text
    # resuming reuses the identity and writes nothing
    old = json.loads((tmp_path / 'campaign.json').read_text())
    campaign = rf.prepare(plan)
    assert campaign.campaign_id == old['campaign_id']
    assert _snapshot(tmp_path) == before


def test_resume_of_a_complete_campaign(tmp_path):
    _fake_campaign(tmp_path, _cfg(), batches=(1, 2, 3))
    plan = rf.plan_run(tmp_path, None, resume=True)
    assert plan.mode == 'complete' and plan.done == (1, 2, 3)
    with pytest.raises(ValueError):
        rf.prepare(plan)


def test_resume_without_config_yaml_is_refused(tmp_path):
    (tmp_path / 'summary.json').write_text('{"batches": []}')
    with pytest.raises(rf.RunFolderError, match='no config.yaml'):
        rf.plan_run(tmp_path, None, resume=True)


def test_config_diff_names_dotted_keys():
    a = {'mpc': {'horizon': 20, 'u_min': 0.0}, 'plant': {'theta_schedule': {1: 0.09}},
         'batches': 3}
    b = {'mpc': {'horizon': 25, 'u_min': 0.0}, 'plant': {'theta_schedule': {1: 0.09, 2: 7.0}},
         'batches': 3.0}
    assert rf.config_diff(a, b) == ['mpc.horizon: 20 (folder) vs 25 (given)',
                                    'plant.theta_schedule.2: (absent) (folder) vs 7.0 (given)']
    assert rf.config_diff(a, a) == []


def test_user_key_file(tmp_path):
    from mlmpc_ros.auth import create_key_file
    key = create_key_file(tmp_path / 'keys' / 'mine.key')
    campaign = rf.prepare(rf.plan_run(tmp_path / 'run', _cfg()), key)
    assert campaign.key_file == key.resolve()
    assert not (tmp_path / 'run' / 'campaign.key').exists()
    assert json.loads((tmp_path / 'run' / 'campaign.json').read_text())['key_file'] == str(key)
    # a resume finds it again; another key is refused
    assert rf.prepare(rf.plan_run(tmp_path / 'run', None, resume=True)).key_file == key
    other = create_key_file(tmp_path / 'keys' / 'other.key')
    with pytest.raises(rf.RunFolderError, match='resume with that one'):
        rf.prepare(rf.plan_run(tmp_path / 'run', None, resume=True), other)
    # an unusable key stops a --force before it deletes anything
    os.chmod(other, 0o644)
    before = _snapshot(tmp_path / 'run')
    with pytest.raises(rf.RunFolderError, match='must be private'):
        rf.prepare(rf.plan_run(tmp_path / 'run', _cfg(), force=True), other)
    assert _snapshot(tmp_path / 'run') == before


# --- the same rules through run_campaign.py (no node is started) -----------------------------

def _run(*args, timeout=120):
    return subprocess.run([sys.executable, RUN_CAMPAIGN, *args], capture_output=True,
                          text=True, timeout=timeout)


def test_refused_runs_change_nothing(tmp_path):
    _fake_campaign(tmp_path, _cfg(), batches=(1,))
    before = _snapshot(tmp_path)
    for extra in ([], ['--offline'], ['--set', 'batches=3']):
        proc = _run('--out', str(tmp_path), *extra)
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert '--resume' in proc.stderr and '--force' in proc.stderr
    proc = _run('--out', str(tmp_path), '--resume', '--set', 'mpc.horizon=25')
    assert proc.returncode == 2 and 'mpc.horizon: 30 (folder) vs 25 (given)' in proc.stderr
    proc = _run('--out', str(tmp_path), '--resume', '--offline')
    assert proc.returncode == 2 and 'not supported offline' in proc.stderr
    assert _snapshot(tmp_path) == before


def test_resume_of_a_complete_campaign_says_so(tmp_path):
    _fake_campaign(tmp_path, _cfg(), batches=(1, 2, 3))
    before = _snapshot(tmp_path)
    proc = _run('--out', str(tmp_path), '--resume')
    assert proc.returncode == 0, proc.stderr
    assert 'already complete (3 of 3 batches)' in proc.stdout
    assert _snapshot(tmp_path) == before


def test_offline_force_starts_afresh(tmp_path):
    _fake_campaign(tmp_path, _cfg(), batches=(1, 2))
    proc = _run('--out', str(tmp_path), '--offline', '--force', '--set', 'batches=1',
                '--set', 'plant.batch_minutes=8.0', '--set', 'output.figures=false')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    doc = json.loads((tmp_path / 'summary.json').read_text())
    assert [e['batch'] for e in doc['batches']] == [1]
    assert not list(tmp_path.glob('batch_*.mcap*')) and not (tmp_path / 'logs').exists()
