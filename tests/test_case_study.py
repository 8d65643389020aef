"""Case studies as plug-ins: a throwaway case study, installed as a package of its own in a
temporary folder (an entry point in its *.dist-info, nothing else), is found by the
registry, gets its own config section, and runs a 2-batch campaign offline and through
the ROS graph with the generic core unchanged."""
from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.metadata
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mlmpc_core import case_study
from mlmpc_core.campaign import run_offline
from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.plants import io_sizes, make_plant
from mlmpc_core.summary import load_campaign

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'

# A jacketed tank of the Eq. 7 form, dT/dt = -theta (T - u) + d, simulated exactly (ZOH).
# Its constitutive relation for d is known (a constant heat input), so the generic
# Method 1 applies; so does the generic exact-model bound on its right-hand side; the
# reference is the generic reference.points.
PLUGIN = '''
import numpy as np

from mlmpc_core.case_study import CaseStudy
from mlmpc_core.data import Measurement
from mlmpc_core.section import Section, section, setting
from mlmpc_core.plants.guards import check_next_sample, check_truth_batch, one_finite_input


class TankPlant:
    nx, ny, nu = 1, 1, 1

    def __init__(self, cfg):
        self.p = cfg.tank
        self.n_samples, self.dt = cfg.n_samples, float(cfg.plant.dt)
        self.seed = int(cfg.seed)
        self.batch, self.k, self.theta = None, 0, float(self.p.theta)

    def _measure(self):
        y = self._x[self.k] + self.p.noise_std * self._noise[self.k]
        return Measurement(batch=self.batch, k=self.k, t=self.k * self.dt, y=np.array([y]),
                           x=np.array([y]))

    def start_batch(self, batch, **scenario):
        self.batch, self.k = int(batch), 0
        self._noise = np.random.default_rng([self.seed, self.batch]).standard_normal(
            self.n_samples + 1)
        self._x = np.full(self.n_samples + 1, np.nan)
        self._x[0] = self.p.T0
        self._u = np.full(self.n_samples, np.nan)
        return self._measure()

    def step(self, u):
        check_next_sample(self)
        u = one_finite_input(u, 'tank input')
        a = np.exp(-self.theta * self.dt)
        self._x[self.k + 1] = a * self._x[self.k] + (1 - a) * (u + self.p.d / self.theta)
        self._u[self.k] = u
        self.k += 1
        return self._measure()

    def truth(self, batch):
        check_truth_batch(self, batch)
        return {'theta': self.theta, 'd': np.full(self.n_samples, self.p.d),
                'x': self._x[:, None].copy(), 'y': self._x[:, None].copy(),
                'u': self._u.copy()}


@section
class TankSettings(Section):
    theta: float = setting(0.2, positive=True)
    d: float = 0.5
    T0: float = 20.0
    noise_std: float = setting(0.05, nonneg=True)


class TankCase(CaseStudy):
    name = 'tank'
    settings = TankSettings
    generic_defaults = {
        'plant': {'dt': 0.2, 'batch_minutes': 80.0},
        'reference': {'points': [[0.0, 20.0], [20.0, 30.0], [80.0, 30.0]]},
        'mpc': {'Q': 1.0e6, 'R': 1.0e6, 'P': 1.0e6, 'u_min': 10.0, 'u_max': 50.0,
                'du_min': -1.0, 'du_max': 1.0, 'Du_min': -10.0, 'Du_max': 10.0,
                'u_init': 20.0, 'inaccurate_tol': 1e-4},
        'learner': {'theta_hat0': 3.0, 'theta_max': 5.0, 'm2': {'noise_floor': 0.01}},
        'nmpc': {'tol': 1e-3},
    }
    methods = ('m1', 'm2', 'none', 'nmpc')
    plant_class = TankPlant

    def constitutive_disturbance(self, cfg, x):
        return np.full(x.shape[0], float(cfg.tank.d))

    def theta_for_batch(self, cfg, batch):
        return float(cfg.tank.theta)

    def exact_model(self, cfg, batch):
        from mlmpc_core.controllers.nmpc import ExactModel
        theta, d = float(cfg.tank.theta), float(cfg.tank.d)
        return ExactModel(nx=1, x0=(float(cfg.tank.T0),),
                          derivatives=lambda x, u: ((-theta * (x[0] - u) + d,), ((-theta,),),
                                                    (theta,)))


class TankWithoutModel(TankCase):
    name = 'tank_without_model'
    section = 'tank'
    exact_model = CaseStudy.exact_model
'''

SHORT = ['plant.kind=tank', 'batches=2', 'plant.batch_minutes=6.0', 'learner.method=m1',
         'tank.noise_std=0.05', 'mpc.horizon=10']


class InstalledIn(importlib.abc.MetaPathFinder):
    """Makes the modules and distributions of `folder` importable and found by
    importlib.metadata in this process, as an installed one's are (the graph's processes
    get the folder on PYTHONPATH)."""

    def __init__(self, folder: Path):
        self.folder = str(folder)

    def find_spec(self, name, path=None, target=None):
        return importlib.machinery.PathFinder.find_spec(name, [self.folder])

    def find_distributions(self, context=None):
        # importlib.metadata's own path finder: the importlib_metadata backport (which
        # dask imports) deletes PathFinder.find_distributions from the stdlib's finder
        name = context.name if context is not None else None
        return importlib.metadata.MetadataPathFinder.find_distributions(
            importlib.metadata.DistributionFinder.Context(name=name, path=[self.folder]))


@pytest.fixture(scope='module')
def plugin_dir(tmp_path_factory):
    """A folder that is a tiny installed distribution: its module and its dist-info."""
    d = tmp_path_factory.mktemp('plugin')
    (d / 'mlmpc_tank_case.py').write_text(PLUGIN)
    info = d / 'mlmpc_tank_case-0.1.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: mlmpc-tank-case\n'
                                   'Version: 0.1\n')
    (info / 'entry_points.txt').write_text(textwrap.dedent('''\
        [mlmpc.case_studies]
        tank = mlmpc_tank_case:TankCase
        '''))
    finder = InstalledIn(d)
    sys.meta_path.append(finder)
    yield d
    sys.meta_path.remove(finder)
    case_study._LOADED.pop('tank', None)
    sys.modules.pop('mlmpc_tank_case', None)


def test_builtin_case_studies_are_registered_entry_points():
    assert {'reactor', 'rbd'} <= set(case_study.available())
    # mlmpc_core's own metadata declares them, as any plug-in's does
    installed = {ep.name: ep.value for ep in importlib.metadata.entry_points(
        group=case_study.ENTRY_POINT_GROUP) if ep.dist.name.replace('-', '_') == 'mlmpc_core'}
    assert installed == {'reactor': 'mlmpc_core.cases.reactor.case:ReactorCase',
                         'rbd': 'mlmpc_core.cases.rbd.case:RbdCase'}
    assert case_study.get_case('rbd').input_gain and not case_study.get_case('reactor').input_gain
    with pytest.raises(case_study.CaseStudyError, match="'nonesuch'.*registered: .*reactor"):
        case_study.get_case('nonesuch')


def test_plugin_found_and_its_section_is_the_only_case_section(plugin_dir):
    assert 'tank' in case_study.available()
    cfg = load_config(None, SHORT)
    assert cfg.tank.to_dict() == {'theta': 0.2, 'd': 0.5, 'T0': 20.0, 'noise_std': 0.05}
    assert cfg.tank is cfg.case
    # no other case study's keys: only the generic plant keys and its own section
    assert set(cfg.plant.to_dict()) == {'kind', 'dt', 'batch_minutes', 'interface',
                                        'noise_redraw_batches'}
    assert 'rbd' not in cfg.to_dict() and 'reactor' not in cfg.to_dict()
    assert io_sizes(cfg) == (1, 1) and type(make_plant(cfg)).__name__ == 'TankPlant'
    with pytest.raises(ConfigError, match=r'tank\.theta'):
        load_config(None, SHORT + ['tank.theta=-1'])
    with pytest.raises(ConfigError, match=r'tank\.thet\b'):
        load_config(None, SHORT + ['tank.thet=1'])
    with pytest.raises(ConfigError, match=r'plant\.theta_schedule'):  # the reactor's key
        load_config(None, SHORT + ['plant.theta_schedule={1: 0.1}'])
    with pytest.raises(ConfigError, match=r"learner\.method.*'tank' supports m1, m2, none"):
        load_config(None, SHORT + ['learner.method=m3'])
    # a case that lists nmpc must give its exact model
    case_study._LOADED['tank_without_model'] = sys.modules['mlmpc_tank_case'].TankWithoutModel()
    try:
        with pytest.raises(ConfigError, match=r"nmpc needs an exact model.*tank_without_model"):
            load_config(None, SHORT + ['plant.kind=tank_without_model', 'learner.method=nmpc'])
    finally:
        case_study._LOADED.pop('tank_without_model')


def test_plugin_exact_model_bound(plugin_dir, tmp_path):
    """The generic NMPC on the tank's own right-hand side: it knows theta and d, so its
    batch 1 tracks far better than Method 1's (on theta_hat0), and its batch 2 as well as
    Method 1's once it has learnt them (then MlMpc's model is exact too)."""
    nmpc = run_offline(load_config(None, SHORT + ['learner.method=nmpc']), tmp_path / 'b')
    m1 = run_offline(load_config(None, SHORT), tmp_path / 'm1')
    assert all(e['fallback_count'] == 0 and e['theta_known'] for e in nmpc)
    assert nmpc[0]['theta_hat']['mean'] == pytest.approx(0.2, rel=1e-12)
    assert nmpc[0]['error_norm_true'] < 0.5 * m1[0]['error_norm_true']
    assert nmpc[1]['error_norm_true'] == pytest.approx(m1[1]['error_norm_true'], rel=0.15)


def test_plugin_campaign_offline(plugin_dir, tmp_path):
    cfg = load_config(None, SHORT)
    entries = run_offline(cfg, tmp_path)
    assert [e['batch'] for e in entries] == [1, 2]
    # batch 1 ran on theta_hat0 = 3.0 (true 0.2); Method 1 then gives the true model
    assert entries[0]['theta_hat']['mean'] == 3.0
    assert entries[1]['theta_hat']['mean'] == pytest.approx(0.2, abs=1e-12)
    assert entries[1]['d_hat']['mean'] == pytest.approx(0.5, abs=1e-12)
    doc = load_campaign(tmp_path)
    for e in entries:
        tr = doc['trajectories'][e['batch']]
        # the true error is the plant's noise-free output against the reference
        assert e['error_norm_true'] == pytest.approx(
            np.linalg.norm(tr['reference'] - tr['y_true']), rel=1e-12)
        assert e['error_norm'] == pytest.approx(np.linalg.norm(tr['reference'] - tr['y']),
                                                rel=1e-12)
        assert e['error_norm_true'] != e['error_norm']  # the sensor noise is not in it
    assert entries[1]['error_norm_true'] < entries[0]['error_norm_true']
    for name in ('error_norm.png', 'theta_hat.png', 'tracking.png', 'd_hat.png'):
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC


def test_plugin_campaign_through_the_graph(plugin_dir, tmp_path):
    """The same campaign through the plant, MPC and learner nodes (lockstep): the nodes
    find the case study through the same entry point, and give the offline numbers."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(plugin_dir), env.get('PYTHONPATH', '')])
    argv = [sys.executable, str(ROOT / 'scripts' / 'run_campaign.py'), '--out',
            str(tmp_path / 'ros'), '--set', 'output.figures=false']
    for s in SHORT:
        argv += ['--set', s]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ros = json.loads((tmp_path / 'ros' / 'summary.json').read_text())['batches']
    offline = run_offline(load_config(None, SHORT + ['output.figures=false']),
                          tmp_path / 'offline')
    assert [e['batch'] for e in ros] == [1, 2]
    for r, o in zip(ros, offline):
        assert r['error_norm'] == pytest.approx(o['error_norm'], rel=1e-9)
        assert r['error_norm_true'] == pytest.approx(o['error_norm_true'], rel=1e-9)
        assert r['theta_hat'] == pytest.approx(o['theta_hat'], rel=1e-12)
