"""The batch reactor of Eq. 15 (Oh & Lee), the paper's illustrative example, as a case study.

LPV form Eq. 7 (dT/dt = -theta (T - Tj) + d); Method 1 from the reaction heat of the
measured T and CA (Eq. 17) with theta from the plant's schedule; every method applies.
Its keys are the `reactor` section; the generic defaults (reference, MPC bounds and
weights) are written for it.
"""
from __future__ import annotations

from typing import Literal

import numpy as np

from ...case_study import CaseStudy
from ...section import Section, check_schedule, check_value, freeze, section, setting
from .plant import ReactorPlant, reaction_heat, reactor_derivatives


@section
class ReactorSettings(Section):
    """The `reactor` section: the plant of Eq. 15 (docs/models/reactor.md)."""
    FREE = ('theta_schedule',)
    noise_std: float = setting(0.1, nonneg=True)  # degC, on the measured temperature
    ca_noise_std: float = setting(0.002, nonneg=True)  # mol/l, on the measured concentration
    # first batch -> UA/MCp (1/min); fouling from batch 7
    theta_schedule: dict = setting(default_factory=lambda: freeze({1: 0.09, 7: 0.05}))
    T0: float = 20.0  # degC
    CA0: float = setting(0.9, positive=True)  # mol/l
    k0: float = setting(2.53e19, positive=True)  # l/(mol min)
    E_R: float = setting(13550.0, positive=True)  # K
    dHV_MCp: float = -1.64  # K l/mol
    rtol: float = setting(1e-10, positive=True)
    atol: float = setting(1e-12, positive=True)
    # stiff implicit solver of solve_ivp
    ode_method: Literal['Radau', 'BDF', 'LSODA'] = 'Radau'

    def checked(self, path: str):
        sched = check_schedule(f'{path}.theta_schedule', self.theta_schedule,
                               from_batch_1=True)
        for first, theta in sched.items():
            check_value(f'{path}.theta_schedule.{first}', theta, positive=True)
        return self.replace(theta_schedule={f: float(t) for f, t in sched.items()})


class ReactorCase(CaseStudy):
    name = 'reactor'
    settings = ReactorSettings
    # the generic keys in this process's units (degC, 1/min, min)
    generic_defaults = {
        'plant': {'dt': 0.2,  # min; 400 samples per 80 min batch
                  'batch_minutes': 80.0},
        # (t [min], T [degC]), piecewise linear
        'reference': {'points': [[0.0, 20.0], [20.0, 30.0], [50.0, 30.0], [60.0, 35.0],
                                 [70.0, 35.0], [80.0, 25.0]]},
        'mpc': {
            'Q': 1.0e6, 'R': 1.0e6,
            'P': 1.0e6,  # terminal weight on the tracking error
            'u_min': 10.0, 'u_max': 50.0,  # degC
            'du_min': -1.0, 'du_max': 1.0,  # degC per sample (in-batch delta u)
            'Du_min': -10.0, 'Du_max': 10.0,  # degC, batch to batch
            'u_init': 20.0,  # degC
            'inaccurate_tol': 1e-4,  # degC
            'adaptation': {
                'meas_std': 0.1,  # degC, the sensor's noise (raised if the data show more)
                'model_std': 0.01,  # degC per sample, model error besides theta (d_hat)
                'theta_std0': 0.05,  # 1/min, prior std of the correction at batch start
                'theta_walk': 1.0e-4,  # 1/min per sample, random walk of the correction
                'apply_tol': 1.0e-3,  # 1/min, change that is passed on to the QP
            },
        },
        'learner': {
            'theta_hat0': 3.0,  # 1/min, poorly chosen on purpose (true 0.09)
            'theta_max': 5.0,  # 1/min
            'm2': {'noise_floor': 0.01},  # degC
            # gamma_theta in 1/(degC^2 min^2): the error still falls at 3x, diverges at 10x;
            # eps: the projection's boundary layer, 0.01 keeps it below theta = 0.013 (with
            # 0.1 it reaches 0.116, slowing the learning of the true 0.09 and 0.05)
            'm3': {'gamma_theta': 0.1, 'eps': 0.01},
        },
        'nmpc': {'tol': 1e-3},  # degC; stop when the input sequence changes less than this
    }
    methods = ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'ilc', 'none', 'nmpc')
    input_gain = False
    model_card = 'docs/models/reactor.md'
    labels = ('T [degC]', 'Tj [degC]')
    plant_class = ReactorPlant

    def tracking_batches(self, batches: list[int]) -> list[int]:
        """Around the fouling at batch 7: 1, 2, 6, 7, 8 and the last."""
        return sorted({b for b in (1, 2, 6, 7, 8, max(batches)) if b in batches})

    def scenario(self, cfg, rng: np.random.Generator) -> dict:
        """A unit's jacket: theta of batch 1 within +-10 % of the fleet's, fouled to
        50-70 % of it from a batch among 4..8; its initial CA within +-5 %."""
        theta1 = self.theta_for_batch(cfg, 1) * float(rng.uniform(0.9, 1.1))
        fouled_from = int(rng.integers(4, 9))
        fouled = theta1 * float(rng.uniform(0.5, 0.7))
        ca0 = float(cfg.reactor.CA0) * float(rng.uniform(0.95, 1.05))
        return {'reactor.theta_schedule': {1: round(theta1, 5), fouled_from: round(fouled, 5)},
                'reactor.CA0': round(ca0, 5)}

    def scenario_features(self, cfg, batch: int) -> dict:
        """The jacket's theta in that batch and the initial concentration."""
        return {'theta': self.theta_for_batch(cfg, batch), 'CA0': float(cfg.reactor.CA0)}

    def constitutive_disturbance(self, cfg, x: np.ndarray) -> np.ndarray:
        """The reaction heat (Eq. 17) at the measured [T, CA]."""
        return reaction_heat(x[:, 0], x[:, 1], cfg.reactor)

    def exact_model(self, cfg, batch: int):
        """Eq. 15 with the batch's scheduled theta, x = [T, CA]."""
        from ...controllers.nmpc import ExactModel
        p = cfg.reactor
        return ExactModel(nx=2, derivatives=reactor_derivatives(
                              self.theta_for_batch(cfg, batch), p),
                          x0=(float(p.T0), float(p.CA0)))

    def theta_for_batch(self, cfg, batch: int) -> float:
        """The schedule's theta: the last entry at or before `batch`."""
        theta = None
        for first, value in cfg.reactor.theta_schedule.items():
            if first <= batch:
                theta = value
        return float(theta)
