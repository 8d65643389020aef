"""The Cott-Macchietto reactor as an ML-MPC case study (plant.kind: cott_macchietto).

LPV form Eq. 7: dT/dt = -theta (T - Tj) + d with theta = UA / MCp and d = Qr / MCp, both
varying inside the batch. Method 1 is this package's (theta and d from the measured
holdups and temperature); m1_ls (d from constitutive_disturbance, a constant theta by
least squares), Methods 2 and 3, IL-MPC and ILC are the generic ones on the Eq. 7 form;
the exact-model bound (nmpc) is the generic one on this model's right-hand side.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mlmpc_core.case_study import CaseStudy

from . import model as M
from . import settings
from .plant import CottMacchiettoPlant

MODEL_CARD = Path(__file__).resolve().parents[1] / 'docs' / 'MODEL_CARD.md'


class CottMacchiettoCase(CaseStudy):
    name = 'cott_macchietto'
    section = settings.SECTION
    generic_defaults = settings.GENERIC_DEFAULTS
    settings = settings.CottMacchiettoSettings
    methods = ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'ilc', 'none', 'nmpc')
    input_gain = False
    model_card = str(MODEL_CARD)
    labels = ('T [degC]', 'Tj [degC]')
    plant_class = CottMacchiettoPlant

    def tracking_batches(self, batches: list[int]) -> list[int]:
        """Around the fouling at batch 7: 1, 2, 6, 7, 8 and the last."""
        return sorted({b for b in (1, 2, 6, 7, 8, max(batches)) if b in batches})

    def constitutive_disturbance(self, cfg, x: np.ndarray) -> np.ndarray:
        """d = Qr / MCp at the measured [T, MA, MB, MC, MD], (K+1,)."""
        x = np.asarray(x, dtype=float)
        return M.d_of(x[:, 0], np.clip(x[:, 1:5], 0.0, None), settings.params(cfg))

    def theta_for_batch(self, cfg, batch: int) -> float:
        """theta = UA / MCp of the charge in `batch` (it changes inside the batch)."""
        p = settings.params(cfg)
        charge = np.array([p['MA0'], p['MB0'], p['MC0'], p['MD0']])
        return float(M.theta_of(charge, settings.ua_for_batch(cfg, batch), p))

    def exact_model(self, cfg, batch: int):
        """model.rhs with the batch's UA, x = [T, MA, MB, MC, MD]; holdups >= 0."""
        from mlmpc_core.controllers.nmpc import ExactModel
        p, UA = settings.params(cfg), settings.ua_for_batch(cfg, batch)

        def derivatives(x, tj):
            return (M.rhs(0.0, x, tj, UA, p).tolist(), M.jacobian(0.0, x, tj, UA, p).tolist(),
                    M.input_sensitivity(x, UA, p).tolist())
        return ExactModel(nx=5, derivatives=derivatives,
                          x0=(p['T0'], p['MA0'], p['MB0'], p['MC0'], p['MD0']),
                          x_floor=(-np.inf, 0.0, 0.0, 0.0, 0.0))

    def estimator(self, cfg, method: str):
        if method == 'm1':
            from .estimators import Method1CottMacchietto
            return Method1CottMacchietto(cfg)
        return None

    def figures(self, doc: dict, out_dir: Path, batches=None) -> list[Path]:
        """The generic figures, and with trajectories theta_trajectory.png (theta_hat_k
        against the true UA / MCp_k) and holdups.png (the true MA..MD of the batches)."""
        paths = super().figures(doc, out_dir, batches)
        if doc['trajectories']:
            from .figures import plot_holdups, plot_theta_trajectory
            paths += [plot_theta_trajectory(doc, Path(out_dir) / 'theta_trajectory.png',
                                            batches),
                      plot_holdups(doc, Path(out_dir) / 'holdups.png', batches)]
        return paths
