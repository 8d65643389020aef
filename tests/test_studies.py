"""Studies (mlmpc_studies): the study file's expansion and refusals, a run on a Dask
LocalCluster (2 workers on 127.0.0.1) through `python -m mlmpc_studies.cli`, resume, a
failed cell and --retry-failed, the store read back with DuckDB, a small tuning run
resumed. ROS-free; cells are short (2 batches of 100 samples)."""
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
from mlmpc_core.config import load_config
from mlmpc_studies.query import query
from mlmpc_studies.store import TIMING, flatten
from mlmpc_studies.study_file import StudyError, load_study

SMALL = {'batches': 2, 'plant.batch_minutes': 20, 'output.figures': False}


def write_study(folder: Path, doc: dict, name='study.yaml') -> Path:
    doc = {'base': str(ROOT / 'config' / 'reactor_default.yaml'), **doc}
    path = folder / name
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def cli(*args, check=True):
    proc = subprocess.run([sys.executable, '-m', 'mlmpc_studies.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f'exit {proc.returncode}: {proc.stdout}\n{proc.stderr}')
    return proc


def stored_rows(out, sql='SELECT * FROM batches ORDER BY cell, batch') -> list[dict]:
    columns, rows = query(out, sql)
    return [dict(zip(columns, row)) for row in rows]


# --- the study file -------------------------------------------------------------------

def test_expansion_product_zip_range_and_keys(tmp_path):
    path = write_study(tmp_path, {
        'set': SMALL,
        'axes': {'learner.method': ['m1', 'm2'], 'seed': {'range': [3, 6]}},
        'zip': [{'reactor.noise_std': [0.0, 0.3], 'label': ['clean', 'noisy']}]})
    study = load_study(path)
    assert len(study.cells) == 2 * 3 * 2
    assert study.axes == ['learner.method', 'seed', 'reactor.noise_std', 'label']
    first = study.cells[0]
    assert first.values == {'learner.method': 'm1', 'seed': 3, 'reactor.noise_std': 0.0,
                            'label': 'clean'}
    # the seed of a cell is in its config, from the study file alone
    assert [c.config['seed'] for c in study.cells[:6]] == [3, 3, 4, 4, 5, 5]
    assert first.config['batches'] == 2 and first.config['reactor']['noise_std'] == 0.0
    # each cell's config is what --set gives run_campaign.py
    assert first.config == load_config(
        ROOT / 'config' / 'reactor_default.yaml',
        ['batches=2', 'plant.batch_minutes=20', 'output.figures=false',
         'learner.method=m1', 'seed=3', 'reactor.noise_std=0.0']).to_dict()
    keys = [c.key for c in study.cells]
    assert len(set(keys)) == len(keys)
    assert keys == [c.key for c in load_study(path).cells]  # stable
    assert study.column_types() == {'learner.method': 'str', 'seed': 'int',
                                    'reactor.noise_std': 'float', 'label': 'str'}


@pytest.mark.parametrize('doc, names', [
    ({'axes': {'learner.nope': [1]}}, "'learner.nope'"),
    ({'axes': {'seed': []}}, 'axes.seed'),
    ({'axes': {'seed': {'range': [4, 4]}}}, 'axes.seed'),
    ({'set': {'seed': 1}, 'axes': {'seed': [2, 3]}}, "'seed'"),
    ({'axes': {'seed': [1]}, 'zip': [{'seed': [2], 'label': ['a']}]}, "'seed'"),
    ({'zip': [{'seed': [1, 2], 'label': ['a']}]}, 'zip[0]'),
    ({'axes': {'mpc.horizon': [20, 0]}}, "'mpc.horizon'"),
    ({'axes': {'learner.method': ['m1', 'm9']}}, "'learner.method'"),
    ({'axess': {'seed': [1]}}, "'axess'"),
    ({'mode': 'cloud'}, "'mode'"),
])
def test_refusals_name_the_key(tmp_path, doc, names):
    with pytest.raises(StudyError) as err:
        load_study(write_study(tmp_path, doc))
    assert names in str(err.value)


def test_refused_study_runs_nothing(tmp_path):
    path = write_study(tmp_path, {'set': SMALL, 'axes': {'learner.nope': [1, 2]}})
    proc = cli('run', path, '--out', tmp_path / 'out', check=False)
    assert proc.returncode == 2 and "'learner.nope'" in proc.stderr
    assert not (tmp_path / 'out').exists()


# --- running, resuming, the store -----------------------------------------------------

@pytest.fixture(scope='module')
def ran(tmp_path_factory):
    """2 methods x 2 seeds, run once, then again on the same folder."""
    folder = tmp_path_factory.mktemp('study')
    path = write_study(folder, {'set': SMALL,
                                'axes': {'learner.method': ['m1', 'm2'], 'seed': [0, 1]}})
    out = folder / 'out'
    first = cli('run', path, '--out', out, '--workers', 2)
    second = cli('run', path, '--out', out, '--workers', 2)
    return load_study(path), out, first, second


def test_run_stores_every_cell_once(ran):
    study, out, first, _ = ran
    assert 'study: 4 cells; 0 already done, skipped; 4 to run' in first.stdout
    assert 'done 4 running 0 failed 0' in first.stderr  # the progress bar's last state
    rows = stored_rows(out)
    assert sorted({r['cell'] for r in rows}) == sorted(c.key for c in study.cells)
    assert len(rows) == 4 * 2
    assert sorted((r['cell'], r['batch']) for r in rows) == \
        sorted({(r['cell'], r['batch']) for r in rows})


def test_rerun_skips_finished_cells_and_says_how_many(ran):
    _, out, _, second = ran
    assert 'study: 4 cells; 4 already done, skipped; 0 to run' in second.stdout
    assert len(stored_rows(out)) == 8


def test_store_equals_each_cells_summary(ran):
    study, out, _, _ = ran
    rows = {(r['cell'], r['batch']): r for r in stored_rows(out)}
    for cell in study.cells:
        doc = json.loads((out / 'cells' / cell.key / 'summary.json').read_text())
        for entry in doc['batches']:
            row = rows[(cell.key, entry['batch'])]
            for name, value in flatten(entry).items():
                assert row[name] == value, (cell.key, name)
            assert row['learner.method'] == cell.values['learner.method']
            assert row['seed'] == cell.values['seed']


def test_a_cell_gives_what_run_campaign_offline_gives(ran, tmp_path):
    """The same campaign code: one cell against `run_campaign.py --offline` with the
    cell's overrides as --set, both on one BLAS thread (Dask's nanny gives each worker
    one: the thread count changes the last bits); every number but the wall-clock
    timings."""
    study, out, _, _ = ran
    cell = study.cells[-1]
    assert_stored_as_run_offline(out, cell.key, [
        'batches=2', 'plant.batch_minutes=20', 'output.figures=false',
        f"learner.method={cell.values['learner.method']}", f"seed={cell.values['seed']}"],
        tmp_path / 'direct')


def assert_stored_as_run_offline(out, key: str, sets: list, direct) -> list[dict]:
    """The stored rows of cell `key` equal `run_campaign.py --offline --set ...` run on
    one BLAS thread into `direct`, in every field but the wall-clock timings."""
    env = {**os.environ, 'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1'}
    subprocess.run([sys.executable, str(ROOT / 'scripts' / 'run_campaign.py'), '--offline',
                    '--config', str(ROOT / 'config' / 'reactor_default.yaml'),
                    *(f'--set={s}' for s in sets), '--out', str(direct)],
                   env=env, check=True, capture_output=True, timeout=300)
    entries = json.loads((Path(direct) / 'summary.json').read_text())['batches']
    rows = stored_rows(out, f"SELECT * FROM batches WHERE cell = '{key}' ORDER BY batch")
    for entry, row in zip(entries, rows, strict=True):
        for name, value in flatten(entry).items():
            if not name.startswith(TIMING):
                assert row[name] == value, name
    return rows


def test_a_graph_cell_gives_the_offline_cells_numbers(tmp_path):
    """mode: graph: the cell's campaign through the node graph (its own ROS domain) is
    stored like an offline cell, with the numbers of the same cell run offline."""
    sets = {**SMALL, 'plant.batch_minutes': 8, 'learner.method': 'm1'}
    rows = {}
    for mode in ('graph', 'offline'):
        path = write_study(tmp_path, {'set': sets, 'mode': mode, 'axes': {'seed': [3]}},
                           name=f'{mode}.yaml')
        cli('run', path, '--out', tmp_path / mode, '--workers', 1)
        rows[mode] = stored_rows(tmp_path / mode)
    [cell] = {r['cell'] for r in rows['graph']}
    assert (tmp_path / 'graph' / 'cells' / cell / 'batch_002.mcap').is_file()  # the graph ran
    assert [r['batch'] for r in rows['graph']] == [r['batch'] for r in rows['offline']] == [1, 2]
    for g, o in zip(rows['graph'], rows['offline']):
        assert g['cell'] != o['cell']  # the mode is part of the key
        assert math.isclose(g['error_norm'], o['error_norm'], rel_tol=1e-9), (g, o)
        assert g['missed_samples'] == 0 and g['seed'] == o['seed'] == 3


def test_query_and_report_commands(ran):
    _, out, _, _ = ran
    proc = cli('query', out, 'SELECT "learner.method", count(*) AS n FROM batches '
                             'GROUP BY ALL ORDER BY 1', '--csv')
    assert proc.stdout.split() == ['learner.method,n', 'm1,4', 'm2,4']
    proc = cli('report', out)
    for name in ('error_norm.png', 'converged.png', 'report.md'):
        assert (out / 'report' / name).stat().st_size > 0
    text = (out / 'report' / 'report.md').read_text()
    assert '| m1 | 2 |' in text and '| m2 | 2 |' in text


def test_trajectories_on_request(tmp_path):
    """trajectories: true: one row per sample, each array of the cell's batch_NNN.npz."""
    import numpy as np
    path = write_study(tmp_path, {'set': SMALL, 'trajectories': True, 'axes': {'seed': [4]}})
    (cell,) = load_study(path).cells
    out = tmp_path / 'out'
    cli('run', path, '--out', out, '--workers', 1, '--no-progress')
    rows = stored_rows(out, 'SELECT * FROM trajectories ORDER BY batch, k')
    assert len(rows) == 2 * 101
    npz = np.load(out / 'cells' / cell.key / 'trajectories' / 'batch_002.npz')
    second = [r for r in rows if r['batch'] == 2]
    assert [r['y'] for r in second] == list(npz['y'][:, 0])
    assert [r['x_1'] for r in second] == list(npz['x'][:, 1])
    assert [r['u'] for r in second[:-1]] == list(npz['u'][:, 0])
    assert second[-1]['u'] is None or np.isnan(second[-1]['u'])


def test_failed_cell_is_recorded_and_retried(tmp_path):
    """A warm start from a folder that does not exist passes the config's check (a path)
    and fails when the campaign starts: a failed cell; the other cell is stored. Once
    the folder exists, --retry-failed runs it."""
    source = tmp_path / 'source'
    path = write_study(tmp_path, {'set': SMALL,
                                  'axes': {'learner.warm_start': [None, str(source)]}})
    study = load_study(path)
    ok, bad = study.cells
    out = tmp_path / 'out'
    first = cli('run', path, '--out', out, '--workers', 2, check=False)
    assert first.returncode == 1
    assert f'cell {bad.key} failed: WarmStartError' in first.stdout
    record = json.loads((out / 'failed' / f'{bad.key}.json').read_text())
    assert 'WarmStartError' in record['error'] and 'Traceback' in record['traceback']
    assert record['values'] == {'learner.warm_start': str(source)}
    assert {r['cell'] for r in stored_rows(out)} == {ok.key}

    again = cli('run', path, '--out', out, '--workers', 2)
    assert '1 already done, skipped; 1 failed before, skipped' in again.stdout
    shutil.copytree(out / 'cells' / ok.key, source)
    retry = cli('run', path, '--out', out, '--workers', 2, '--retry-failed')
    assert '1 already done, skipped; 1 to run' in retry.stdout
    assert not (out / 'failed' / f'{bad.key}.json').exists()
    assert {r['cell'] for r in stored_rows(out)} == {ok.key, bad.key}


# --- tuning ---------------------------------------------------------------------------

def test_tuning_run_resumed(tmp_path):
    """2 trials, then the same command asked for 4: the storage in the study folder keeps
    the first 2 and only 2 more run; the tuned config is checked on a held-out seed."""
    path = write_study(tmp_path, {
        'set': {**SMALL, 'output.trajectories': False, 'learner.method': 'm3'},
        'axes': {'seed': [0]},
        'tune': {'space': {'learner.m3.gamma_theta': {'low': 0.01, 'high': 1.0,
                                                      'log': True}},
                 'objective': {'metric': 'error_norm', 'batches': [2, 2]},
                 'trials': 2, 'heldout': {'seed': [100]}}})
    out = tmp_path / 'out'
    first = cli('tune', path, '--out', out, '--workers', 2, '--no-progress')
    assert [line.split(':')[0] for line in first.stdout.splitlines()
            if line.startswith('trial ')] == ['trial 0', 'trial 1']
    second = cli('tune', path, '--out', out, '--workers', 2, '--no-progress',
                 '--trials', 4)
    assert 'trial 2:' in second.stdout and 'trial 3:' in second.stdout
    assert 'trial 0:' not in second.stdout

    import optuna
    storage = f"sqlite:///{out / 'tune' / 'optuna.db'}"
    trials = optuna.load_study(study_name='tune', storage=storage).trials
    assert [t.state.name for t in trials] == ['COMPLETE'] * 4
    values = {t.params['learner.m3.gamma_theta'] for t in trials}
    assert len(values) == 4  # a resumed search draws new values
    best = min(trials, key=lambda t: t.value)
    tuned = yaml.safe_load((out / 'tune' / 'tuned.yaml').read_text())
    assert tuned['learner']['m3']['gamma_theta'] == best.params['learner.m3.gamma_theta']
    held = stored_rows(out / 'tune' / 'heldout')
    assert {(r['label'], r['seed']) for r in held} == {('default', 100), ('tuned', 100)}


# --- the shipped study files ----------------------------------------------------------

@pytest.mark.parametrize('name, cells, sources', [
    ('compare_methods.yaml', 40, 0), ('noise.yaml', 300, 0), ('tune_m2.yaml', 5, 0),
    ('tune_m3.yaml', 5, 0), ('learning/warm.yaml', 24, 12), ('learning/within.yaml', 42, 0),
    ('learning/noise03.yaml', 45, 0), ('learning/claims.yaml', 7, 0),
    ('learning/rbd_warm.yaml', 2, 1), ('learning/rbd_adaptation.yaml', 2, 0),
    ('learning/figure.yaml', 4, 1)])
def test_shipped_study_files_expand(name, cells, sources):
    study = load_study(ROOT / 'studies' / name)
    assert (len(study.cells), len(study.sources)) == (cells, sources)


def test_compare_methods_study(tmp_path):
    """studies/compare_methods.yaml, shortened (one seed, 2 batches of 20 samples): every
    method and baseline stored, and the report's figure of them all."""
    doc = yaml.safe_load((ROOT / 'studies' / 'compare_methods.yaml').read_text())
    doc['set'] = {**doc['set'], **SMALL, 'plant.batch_minutes': 4.0}
    doc['axes']['seed'] = [0]
    path = write_study(tmp_path, doc)
    out = tmp_path / 'out'
    cli('run', path, '--out', out, '--workers', 2, '--no-progress')
    rows = stored_rows(out, 'SELECT method, count(*) AS n FROM batches GROUP BY ALL')
    assert {r['method']: r['n'] for r in rows} == {
        m: 2 for m in ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'ilc', 'none', 'nmpc')}
    cli('report', out)
    assert (out / 'report' / 'error_norm.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
