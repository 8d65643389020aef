"""A study's source cells (mlmpc_studies.sources): a cell with `learner.warm_start:
{source: NAME}` runs after the campaign it starts warm from, on a Dask LocalCluster of 2
workers. The expansion and its refusals; a run whose warm cell equals a warm start from
the source's folder by hand; a failed source; the redrawn-noise key the learning studies
use. ROS-free; short cells."""
import json
import math
import os
import subprocess
import sys

import pytest

from mlmpc_core.campaign import run_offline
from mlmpc_core.config import ConfigError, load_config
from mlmpc_studies.study_file import StudyError, load_study

from test_studies import ROOT, SMALL, assert_stored_as_run_offline, cli, stored_rows, write_study

WARM = {'source': 'unit_a'}
SOURCE = {'batches': 3, 'reactor.theta_schedule': {1: 0.09}}


def warm_study(folder, **extra):
    return write_study(folder, {
        'set': {**SMALL, 'reactor.theta_schedule': {1: 0.07}},
        'sources': {'unit_a': SOURCE},
        'axes': {'learner.method': ['m1_ls', 'm2'], 'learner.warm_start': [None, WARM]},
        'zip': [{'seed': [5, 6], 'sources.unit_a.seed': [0, 1]}], **extra})


def test_a_cells_source_is_its_own_config_with_the_sources_keys(tmp_path):
    study = load_study(warm_study(tmp_path))
    assert len(study.cells) == 2 * 2 * 2 and len(study.sources) == 4
    for cell in study.cells:
        if cell.values['learner.warm_start'] is None:
            assert cell.needs is None and cell.config['learner']['warm_start'] is None
            continue
        source = next(s for s in study.sources if s.key == cell.needs)
        assert source.values == {'source': 'unit_a'}
        assert cell.config['learner']['warm_start'] == {'dir': f'cells/{source.key}'}
        method, seed = cell.values['learner.method'], cell.values['seed']
        # the cell's own keys without its warm start, the source's, its moved seed
        assert source.config == load_config(ROOT / 'config' / 'reactor_default.yaml', [
            'batches=3', 'plant.batch_minutes=20', 'output.figures=false',
            'reactor.theta_schedule={1: 0.09}', f'learner.method={method}',
            f'seed={seed - 5}', 'output.trajectories=true']).to_dict()
    assert [s.key for s in load_study(warm_study(tmp_path)).sources] == \
        [s.key for s in study.sources]  # stable


def test_cells_of_one_source_config_share_one_source_cell(tmp_path):
    study = load_study(write_study(tmp_path, {
        'set': {k: v for k, v in SMALL.items() if k != 'batches'},
        'sources': {'unit_a': {'batches': 3}},
        'axes': {'batches': [2, 4], 'learner.warm_start': [WARM]}}))
    assert len(study.cells) == 2 and len(study.sources) == 1
    assert {c.needs for c in study.cells} == {study.sources[0].key}


@pytest.mark.parametrize('doc, names', [
    ({'axes': {'learner.warm_start': [{'source': 'unit_b'}]}}, "'unit_b'"),
    ({'zip': [{'seed': [1], 'sources.unit_b.seed': [0]}]}, "'sources.unit_b.seed'"),
    ({'sources': {'unit_a': {'learner.warm_start': '/tmp'}}}, 'sources.unit_a'),
    ({'sources': {'unit_a': {'mpc.horizon': 0}},
      'axes': {'learner.warm_start': [WARM]}}, "source 'unit_a'"),
    ({'sources': {'unit.a': {}}}, "'unit.a'"),
    ({'sources': [1]}, 'sources'),
])
def test_source_refusals_name_the_key(tmp_path, doc, names):
    doc = {'set': SMALL, 'sources': {'unit_a': SOURCE}, **doc}
    with pytest.raises(StudyError) as err:
        load_study(write_study(tmp_path, doc))
    assert names in str(err.value)


def test_a_warm_cell_equals_a_warm_start_from_its_sources_folder(tmp_path):
    """Run (sources and cells on 2 workers), then the same campaign by hand: a warm
    start from the stored source's folder, on one BLAS thread as the workers are; every
    number but the wall-clock timings. A second run skips sources and cells alike."""
    path = warm_study(tmp_path)
    study, out = load_study(path), tmp_path / 'out'
    first = cli('run', path, '--out', out, '--workers', 2, '--no-progress')
    assert 'study: 8 cells (and 4 source cells); 0 already done' in first.stdout
    sources = stored_rows(out, 'SELECT * FROM sources ORDER BY cell, batch')
    assert len(sources) == 4 * 3 and {r['source'] for r in sources} == {'unit_a'}

    cell = next(c for c in study.cells if c.needs and c.values['learner.method'] == 'm2')
    folder = out / 'cells' / cell.needs
    source_entries = json.loads((folder / 'summary.json').read_text())['batches']
    assert [r['error_norm'] for r in sources if r['cell'] == cell.needs] == \
        [e['error_norm'] for e in source_entries]
    rows = assert_stored_as_run_offline(out, cell.key, [
        'batches=2', 'plant.batch_minutes=20', 'output.figures=false',
        'reactor.theta_schedule={1: 0.07}', 'learner.method=m2',
        f"seed={cell.values['seed']}", f'learner.warm_start={folder}'], tmp_path / 'direct')
    assert rows[0]['source_cell'] == cell.needs and rows[0]['warm_start_batch'] == 3
    cold = stored_rows(out, 'SELECT error_norm FROM batches WHERE batch = 1 AND '
                            '"learner.warm_start" = \'null\'')
    assert rows[0]['error_norm'] < 0.2 * min(r['error_norm'] for r in cold)

    again = cli('run', path, '--out', out, '--workers', 2, '--no-progress')
    assert '12 already done, skipped; 0 to run' in again.stdout


def test_graph_cells_start_warm_from_a_graph_source(tmp_path):
    """mode: graph: the source runs through the node graph (its batch logs), and the warm
    cell's learner reads them; the numbers are the offline study's."""
    rows = {}
    for mode in ('graph', 'offline'):
        path = write_study(tmp_path, {
            'mode': mode, 'set': {**SMALL, 'plant.batch_minutes': 8},
            'sources': {'unit_a': {'reactor.theta_schedule': {1: 0.07}}},
            'axes': {'learner.warm_start': [WARM]}}, name=f'{mode}.yaml')
        cli('run', path, '--out', tmp_path / mode, '--workers', 1, '--no-progress')
        rows[mode] = stored_rows(tmp_path / mode)
    [source] = {r['source_cell'] for r in rows['graph']}
    assert (tmp_path / 'graph' / 'cells' / source / 'batch_002.mcap').is_file()
    assert rows['graph'][0]['warm_start_batch'] == 2
    for g, o in zip(rows['graph'], rows['offline'], strict=True):
        assert math.isclose(g['error_norm'], o['error_norm'], rel_tol=1e-9), (g, o)
        assert g['missed_samples'] == 0


def test_a_failed_source_fails_its_cells_and_is_retried(tmp_path):
    """The source cell's folder cannot be made (a file is in its place): the source
    fails, its warm cell fails naming it, the cold cell is stored; --retry-failed runs
    both once the file is gone."""
    path = write_study(tmp_path, {'set': SMALL, 'sources': {'unit_a': {'batches': 3}},
                                  'axes': {'learner.warm_start': [None, WARM]}})
    study, out = load_study(path), tmp_path / 'out'
    cold, warm = study.cells
    (out / 'cells').mkdir(parents=True)
    blocker = out / 'cells' / warm.needs
    blocker.write_text('not a folder')
    first = cli('run', path, '--out', out, '--workers', 2, '--no-progress', check=False)
    assert first.returncode == 1
    assert f'cell {warm.needs} failed: FileExistsError' in first.stdout
    assert f'cell {warm.key} failed: its source cell {warm.needs} failed' in first.stdout
    assert {r['cell'] for r in stored_rows(out)} == {cold.key}

    blocker.unlink()
    retry = cli('run', path, '--out', out, '--workers', 2, '--no-progress',
                '--retry-failed')
    assert '1 already done, skipped; 2 to run' in retry.stdout
    assert {r['cell'] for r in stored_rows(out)} == {cold.key, warm.key}


def test_redrawn_noise_changes_that_batch_alone(tmp_path):
    """plant.noise_redraw_batches: batch 2's noise from another stream; batch 1 is the
    same to the bit, batch 2 differs; a redraw of every batch is another seed's noise."""
    base = ['batches=2', 'plant.batch_minutes=20', 'output.figures=false',
            'output.trajectories=false']
    runs = {name: run_offline(load_config(None, base + sets), tmp_path / name)
            for name, sets in (('plain', []), ('redrawn', ['plant.noise_redraw_batches=[2]']),
                               ('all', ['plant.noise_redraw_batches=[1, 2]']),
                               ('seed', ['seed=1000']))}
    norms = {name: [e['error_norm'] for e in entries] for name, entries in runs.items()}
    assert norms['redrawn'][0] == norms['plain'][0]
    assert norms['redrawn'][1] != norms['plain'][1]
    assert norms['all'] == norms['seed']
    for bad in ('[0]', '[true]', '7'):
        with pytest.raises(ConfigError, match='plant.noise_redraw_batches'):
            load_config(None, [f'plant.noise_redraw_batches={bad}'])


def test_compare_learning_reads_docs_figure_table_from_its_study(tmp_path):
    """mlmpc-compare-learning --parts figure: studies/learning/figure.yaml (a source and
    4 cells of 10 batches) on 2 workers; its table is docs/LEARNING.md's, row by row."""
    env = {**os.environ, 'MLMPC_ROOT': str(ROOT)}
    proc = subprocess.run([sys.executable, '-m', 'mlmpc_cli.compare_learning', '--out',
                           str(tmp_path), '--parts', 'figure', '--workers', '2'],
                          env=env, check=True, capture_output=True, text=True, timeout=600)
    assert 'study: 4 cells (and 1 source cell); 0 already done' in proc.stdout
    rows = [line for line in (tmp_path / 'tables.md').read_text().splitlines()
            if line.startswith('| ') and line[2].isdigit()]
    doc = set((ROOT / 'docs' / 'LEARNING.md').read_text().splitlines())
    assert len(rows) == 10 and all(row in doc for row in rows), rows
    assert (tmp_path / 'learning.png').read_bytes()[:4] == b'\x89PNG'
