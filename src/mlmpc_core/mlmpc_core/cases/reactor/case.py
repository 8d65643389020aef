"""The batch reactor of Eq. 15 (Oh & Lee), the paper's illustrative example, as a case study.

LPV form Eq. 7 (dT/dt = -theta (T - Tj) + d); Method 1 from the reaction heat of the
measured T and CA (Eq. 17) with theta from the plant's schedule; every method applies.
Its keys are the `reactor` section; the generic defaults (reference, MPC bounds and
weights) are written for it.
"""
from __future__ import annotations

import numpy as np

from ...case_study import CaseStudy
from ...config import ConfigError, check_number, check_schedule, check_value
from .plant import ReactorPlant, reaction_heat, reactor_derivatives


class ReactorCase(CaseStudy):
    name = 'reactor'
    defaults = {
        'noise_std': 0.1,  # degC, on the measured temperature
        'ca_noise_std': 0.002,  # mol/l, on the measured concentration
        # first batch -> UA/MCp (1/min); fouling from batch 7
        'theta_schedule': {1: 0.09, 7: 0.05},
        'T0': 20.0,  # degC
        'CA0': 0.9,  # mol/l
        'k0': 2.53e19,  # l/(mol min)
        'E_R': 13550.0,  # K
        'dHV_MCp': -1.64,  # K l/mol
        'rtol': 1e-10,
        'atol': 1e-12,
        'ode_method': 'Radau',  # stiff implicit solver of solve_ivp (Radau, BDF or LSODA)
    }
    free_mappings = ('theta_schedule',)
    methods = ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'ilc', 'none', 'nmpc')
    input_gain = False
    model_card = 'docs/models/reactor.md'
    labels = ('T [degC]', 'Tj [degC]')
    plant_class = ReactorPlant

    def validate(self, cfg: dict) -> None:
        p = cfg['reactor']
        for key in ('CA0', 'k0', 'E_R', 'rtol', 'atol'):
            check_number(cfg, f'reactor.{key}', positive=True)
        for key in ('noise_std', 'ca_noise_std'):
            check_number(cfg, f'reactor.{key}', nonneg=True)
        check_number(cfg, 'reactor.T0')
        check_number(cfg, 'reactor.dHV_MCp')
        if p['ode_method'] not in ('Radau', 'BDF', 'LSODA'):
            raise ConfigError("config key 'reactor.ode_method' must be Radau, BDF or LSODA, "
                              f"got {p['ode_method']!r}")
        sched = check_schedule(cfg, 'reactor.theta_schedule', from_batch_1=True)
        for first, theta in sched.items():
            check_value(f'reactor.theta_schedule.{first}', theta, positive=True)
        p['theta_schedule'] = {first: float(theta) for first, theta in sched.items()}

    def scenario(self, cfg: dict, rng: np.random.Generator) -> dict:
        """A unit's jacket: theta of batch 1 within +-10 % of the fleet's, fouled to
        50-70 % of it from a batch among 4..8; its initial CA within +-5 %."""
        theta1 = self.theta_for_batch(cfg, 1) * float(rng.uniform(0.9, 1.1))
        fouled_from = int(rng.integers(4, 9))
        fouled = theta1 * float(rng.uniform(0.5, 0.7))
        ca0 = float(cfg['reactor']['CA0']) * float(rng.uniform(0.95, 1.05))
        return {'reactor.theta_schedule': {1: round(theta1, 5), fouled_from: round(fouled, 5)},
                'reactor.CA0': round(ca0, 5)}

    def scenario_features(self, cfg: dict, batch: int) -> dict:
        """The jacket's theta in that batch and the initial concentration."""
        return {'theta': self.theta_for_batch(cfg, batch), 'CA0': float(cfg['reactor']['CA0'])}

    def constitutive_disturbance(self, cfg: dict, x: np.ndarray) -> np.ndarray:
        """The reaction heat (Eq. 17) at the measured [T, CA]."""
        return reaction_heat(x[:, 0], x[:, 1], cfg['reactor'])

    def exact_model(self, cfg: dict, batch: int):
        """Eq. 15 with the batch's scheduled theta, x = [T, CA]."""
        from ...controllers.nmpc import ExactModel
        p = cfg['reactor']
        return ExactModel(nx=2, derivatives=reactor_derivatives(
                              self.theta_for_batch(cfg, batch), p),
                          x0=(float(p['T0']), float(p['CA0'])))

    def theta_for_batch(self, cfg: dict, batch: int) -> float:
        """The schedule's theta: the last entry at or before `batch`."""
        theta = None
        for first, value in cfg['reactor']['theta_schedule'].items():
            if first <= batch:
                theta = value
        return float(theta)
