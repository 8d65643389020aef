"""The case's config section (CottMacchiettoSettings: defaults and checks) and the
helpers that read it; and its values for generic keys (GENERIC_DEFAULTS).

Kept free of the registry so the plant, the estimator and the tests can use it alone.
"""
from __future__ import annotations

from typing import Literal

from mlmpc_core.section import (ConfigError, Section, check_schedule, check_value, freeze,
                                section, setting)

from . import model as M

SECTION = 'cott_macchietto'
POSITIVE_PARAMS = ('Cp_', 'MW_', 'k12', 'k22', 'U', 'A_ht', 'Vj', 'rho_j', 'Fj')


@section
class CottMacchiettoSettings(Section):
    """The `cott_macchietto` section."""
    FREE = ('params', 'fouling_schedule')
    # published values (model.PARAMETERS); overriding one is a deliberate plant change
    params: dict = setting(default_factory=lambda: freeze({}))
    # first batch -> factor on the published U (fouling of the jacket wall); ours
    fouling_schedule: dict = setting(default_factory=lambda: freeze({1: 1.0, 7: 0.75}))
    T_noise_std: float = setting(0.1, nonneg=True)  # degC, on the measured reactor temperature
    M_noise_std: float = setting(0.02, nonneg=True)  # kmol, on each measured holdup
    rtol: float = setting(1e-9, positive=True)
    atol: float = setting(1e-10, positive=True)
    ode_method: Literal['Radau', 'BDF', 'LSODA'] = 'Radau'
    # Method 1: interval value of theta and d, 'mean' of k and k+1 or 'point' (k)
    m1_interval: Literal['mean', 'point'] = 'mean'

    def checked(self, path: str):
        if not isinstance(self.params, dict):
            raise ConfigError(f"config key '{path}.params' must be a mapping name -> value")
        for key, value in self.params.items():
            if key not in M.PARAMETERS:
                raise ConfigError(f"config key '{path}.params.{key}' is not a parameter of "
                                  f"the model ({', '.join(M.PARAMETERS)})")
            check_value(f'{path}.params.{key}', value, positive=key.startswith(POSITIVE_PARAMS),
                        nonneg=key in ('MA0', 'MB0', 'MC0', 'MD0'))
        sched = check_schedule(f'{path}.fouling_schedule', self.fouling_schedule,
                               from_batch_1=True)
        for first, factor in sched.items():
            check_value(f'{path}.fouling_schedule.{first}', factor, positive=True)
        return self.replace(fouling_schedule={f: float(x) for f, x in sched.items()})


# this reactor's values for the generic keys in its units; reasons: docs/MODEL_CARD.md,
# "Chosen for the campaign"
GENERIC_DEFAULTS: dict = {
    'plant': {'dt': 0.5,  # min: 240 samples per batch
              'batch_minutes': 120.0},
    # (t [min], T [degC]) piecewise linear: heat-up at 2.33 K/min, then a hold; ours
    'reference': {'points': [[0.0, 20.0], [30.0, 90.0], [120.0, 90.0]]},
    'mpc': {
        'horizon': 30,  # 15 min preview
        'Q': 1.0e6,  # 1/K^2
        'R': 1.0e4,  # on the batch-to-batch change of the jacket increments
        'P': 1.0e6,
        'u_min': 20.0, 'u_max': 120.0,  # degC, jacket
        'du_min': -5.0, 'du_max': 5.0,  # degC per sample
        'Du_min': -50.0, 'Du_max': 50.0,  # degC, batch to batch
        'u_init': 20.0,
        'inaccurate_tol': 1e-4,  # degC
    },
    'learner': {'theta_hat0': 1.0,  # 1/min, poorly chosen on purpose (plant: 0.0875 .. 0.092)
                'theta_max': 5.0,  # 1/min
                # degC and 1/min: the values tuned on the batch reactor of Eq. 15
                'm2': {'noise_floor': 0.01}, 'm3': {'gamma_theta': 0.1, 'eps': 0.01}},
    # the exact-model bound: one RK4 step per 0.5 min sample is enough
    'nmpc': {'substeps': 1, 'max_iter': 4, 'tol': 1e-3},
}


def params(cfg) -> dict:
    """The published parameters with the config's overrides."""
    p = M.published()
    p.update({k: float(v) for k, v in cfg.case.params.items()})
    return p


def ua_for_batch(cfg, batch: int) -> float:
    """UA of `batch` in kJ/(min K): U A times the schedule's factor (last at or before)."""
    p = params(cfg)
    factor = None
    for first, value in sorted(cfg.case.fouling_schedule.items()):
        if int(first) <= batch:
            factor = value
    return float(p['U'] * p['A_ht'] * factor)
