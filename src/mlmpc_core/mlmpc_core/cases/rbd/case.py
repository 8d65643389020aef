"""The reactive batch distillation column (the paper's case study) as a case study.

LPV form Eq. 26 (dT/dt = -theta_T T + alpha_Q Q + d', input gain b = alpha_Q); its
Method 1 from the constitutive relations of the reactor's energy balance
(method1.py); the methods that apply: m1 and none. Its keys are the `rbd`
section; units and sources: docs/models/rbd.md (the model card).
"""
from __future__ import annotations

from typing import Literal

from ...case_study import CaseStudy
from ...section import (ConfigError, Section, check_schedule, check_value, freeze, section,
                        setting)

IC_KEYS = ('n_acid0', 'n_glycol0', 'n_water0', 'T0')
KINETICS_KEYS = ('T_ref', 'k_ref', 'E', 'dH')


@section
class RbdSettings(Section):
    """The `rbd` section: the column's charge, physics and numerics (docs/models/rbd.md)."""
    FREE = ('ic_schedule', 'kinetics')
    n_acid0: float = setting(20.0, positive=True)  # kmol maleic-acid end groups RCOOH1D (paper)
    n_glycol0: float = setting(20.0, positive=True)  # kmol glycol hydroxyls R'OH (paper)
    n_water0: float = setting(0.0, nonneg=True)  # kmol water in the charge
    T0: float = setting(373.0, positive=True)  # K (paper)
    # per-batch changes of the initial conditions: first batch -> {key: value}
    ic_schedule: dict = setting(default_factory=lambda: freeze({}))
    noise_std: float = setting(0.1, nonneg=True)  # K, on the measured reactor temperature
    cp: dict = setting(default_factory=lambda: freeze({  # kJ/(kmol K)
        'RCOOH1D': 200.0, 'RCOOH2D': 200.0, 'RCOOHS': 295.0, 'ROH': 190.0,
        'RCOOR1D': 315.0, 'RCOOR2D': 315.0, 'RCOORS': 410.0, 'H2O': 75.3}))
    C_vessel: float = setting(2000.0, positive=True)  # kJ/K, reactor wall and stirrer
    tau_tray: float = setting(60.0, positive=True)  # s, weir time constant of a tray
    # kmol, dead holdup of a tray (trays start wet with it, water)
    tray_weir: float = setting(0.1, positive=True)
    drum0: float = setting(1.0e-4, positive=True)  # kmol water in the drum at the start
    drum_cut: float = setting(0.05, positive=True)  # kmol, reflux cut-off as the drum empties
    k_boil: float = setting(1.0, positive=True)  # kmol/(s K), stiff boiling law
    s_boil: float = setting(0.01, positive=True)  # K, its smoothing width
    kinetics: dict = setting(default_factory=lambda: freeze({}))  # overrides of default_kinetics()
    # 'data' (optimal profile, data/rbd_reference.npz) or kmol/s
    reflux: object = 'data'
    # 'data' (optimal T profile) or 'points' (reference.points)
    reference: Literal['data', 'points'] = 'data'
    rtol: float = setting(1.0e-6, positive=True)
    atol: float = setting(1.0e-8, positive=True)
    # Method 1: alpha_Q = 1/C in K/(kW min) of batch 1; None = from the nominal charge
    alpha_hat0: float | None = setting(None, positive=True)

    def checked(self, path: str):
        for name, value in self.cp.items():
            check_value(f'{path}.cp.{name}', value, positive=True)
        if self.reflux != 'data':
            check_value(f'{path}.reflux', self.reflux, nonneg=True)
        sched = check_schedule(f'{path}.ic_schedule', self.ic_schedule)
        for first, change in sched.items():
            if not isinstance(change, dict):
                raise ConfigError(f"config key '{path}.ic_schedule' entry {first!r} needs a "
                                  'mapping of initial conditions')
            for key, value in change.items():
                if key not in IC_KEYS:
                    raise ConfigError(f"config key '{path}.ic_schedule.{first}.{key}' is "
                                      f"unknown ({', '.join(IC_KEYS)})")
                check_value(f'{path}.ic_schedule.{first}.{key}', value, nonneg=True)
        if not isinstance(self.kinetics, dict) or set(self.kinetics) - set(KINETICS_KEYS):
            raise ConfigError(f"config key '{path}.kinetics' may only set "
                              f"{', '.join(KINETICS_KEYS)}")
        return self.replace(ic_schedule={first: {k: float(v) for k, v in change.items()}
                                         for first, change in sched.items()})


class RbdCase(CaseStudy):
    name = 'rbd'
    section = 'rbd'
    settings = RbdSettings
    # the generic keys in the column's units (K, kW, min)
    generic_defaults = {
        'plant': {'dt': 2.0,  # min (120 s): 170 samples per batch
                  'batch_minutes': 340.0},  # 20,400 s
        'mpc': {
            'horizon': 30,  # 1 h preview
            'Q': 1.0,  # 1/K^2
            'R': 1.0e-3,  # 1/kW^2 on the batch-to-batch change of the Q increments
            'P': 1.0,
            'u_min': -50.0, 'u_max': 300.0,  # kW (the jacket can cool)
            'du_min': -30.0, 'du_max': 30.0,  # kW per sample
            'Du_min': -150.0, 'Du_max': 150.0,  # kW, batch to batch
            'u_init': 0.0,
            'inaccurate_tol': 1e-4,  # K
            # within-batch adaptation: the reactor's levels, not tuned for the column
            'adaptation': {'meas_std': 0.1, 'model_std': 0.01, 'theta_std0': 0.05,
                           'theta_walk': 1.0e-4, 'apply_tol': 1.0e-3},
        },
        # 1/min, poorly chosen on purpose (plant: 0 .. ~0.003)
        'learner': {'theta_hat0': 0.05, 'theta_max': 1.0},
    }
    methods = ('m1', 'none')
    input_gain = True
    model_card = 'docs/models/rbd.md'
    labels = ('T [K]', 'Q [kW]')

    @property
    def plant_class(self):
        from .plant import RbdPlant
        return RbdPlant

    def check(self, cfg) -> None:
        if cfg.rbd.reference == 'points' and cfg.reference.points is None:
            raise ConfigError("config key 'reference.points' must be given when "
                              "'rbd.reference' is 'points'")

    def reference(self, cfg):
        """The stored optimal temperature profile (rbd.reference 'data') or reference.points."""
        if cfg.rbd.reference == 'data':
            from .reference import reference_temperature
            return reference_temperature(cfg)
        return super().reference(cfg)

    def nominal_input_gain(self, cfg) -> float:
        from .method1 import nominal_alpha
        return nominal_alpha(cfg)

    def estimator(self, cfg, method: str):
        if method == 'm1':
            from .method1 import Method1Rbd
            return Method1Rbd(cfg)
        return None

    def figures(self, doc: dict, out_dir, batches=None):
        from .figures import make_rbd_figures
        return make_rbd_figures(doc, out_dir, batches)
