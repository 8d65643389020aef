"""The generic config sections, each a frozen dataclass that checks itself.

A key in the units of a process (bounds, weights, the initial theta_hat, a noise level)
has no generic default: REQUIRED where every campaign reads it, null where only a method
(methods.Method.needs) or the within-batch adaptation does, and refused then. Each case
study gives its own in `CaseStudy.generic_defaults`, so nothing here is one process's.
"""
from __future__ import annotations

from typing import Literal

from ..section import (REQUIRED, ConfigError, Section, check_value, section, setting)

NOISE_REDRAW_OFFSET = 1000


@section
class PlantSettings(Section):
    kind: str = 'reactor'  # the case study, by its registered name
    # where the plant is: 'ros', the plant node; 'opcua', a plant server behind OPC UA
    # reached through the gateway node (section opcua)
    interface: Literal['ros', 'opcua'] = 'ros'
    dt: float = setting(REQUIRED, positive=True)  # min, the sample time
    batch_minutes: float = setting(REQUIRED, positive=True)
    # batches whose measurement noise comes from another stream (seed + NOISE_REDRAW_OFFSET),
    # every other batch's as the seed gives it: what another realisation of those batches
    # alone does to the rest of a campaign
    noise_redraw_batches: tuple = ()

    @property
    def n_samples(self) -> int:
        """K, the samples of a batch."""
        return int(round(self.batch_minutes / self.dt))

    def noise_stream(self, seed: int, batch: int) -> list[int]:
        """The seed sequence of `batch`'s measurement noise (numpy default_rng)."""
        redrawn = batch in self.noise_redraw_batches
        return [seed + NOISE_REDRAW_OFFSET if redrawn else seed, batch]

    def check(self, path: str) -> None:
        ratio = self.batch_minutes / self.dt
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(f"config key '{path}.batch_minutes' must be a multiple of "
                              f"'{path}.dt'")
        redraw = self.noise_redraw_batches
        if not isinstance(redraw, tuple) or not all(
                isinstance(b, int) and not isinstance(b, bool) and b >= 1 for b in redraw):
            raise ConfigError(f"config key '{path}.noise_redraw_batches' must be a list of "
                              f'batches >= 1, got {redraw!r}')


@section
class ReferenceSettings(Section):
    # (t [min], r) piecewise linear; None: the case study's reference needs none
    points: tuple | None = None

    def check(self, path: str) -> None:
        if self.points is None:
            return
        try:
            arr = [(float(a), float(b)) for a, b in self.points]
        except (TypeError, ValueError):
            raise ConfigError(f"config key '{path}.points' must be a list of [t, value] pairs")
        if len(arr) < 2 or any(b[0] <= a[0] for a, b in zip(arr, arr[1:])):
            raise ConfigError(f"config key '{path}.points' needs >= 2 points with increasing t")


@section
class OsqpSettings(Section):
    """Passed to OSQP as they are (as_kwargs)."""
    eps_abs: float = setting(1e-7, positive=True)
    eps_rel: float = setting(1e-7, nonneg=True)
    max_iter: int = setting(4000, positive=True)
    # polish off: it doubles the time per sample, and its C code prints to stdout
    polishing: bool = False
    check_termination: int = setting(25, nonneg=True)
    adaptive_rho: bool = True
    # no Ruiz scaling: the objective is already divided by its largest weight, and without
    # it a P update refactorises ~25 us faster
    scaling: int = setting(0, nonneg=True)

    def as_kwargs(self) -> dict:
        return self.to_dict()


@section
class AdaptationSettings(Section):
    """Within-batch correction of theta_hat from the batch's own measurements
    (adaptation.py). The noise and walk levels are in the process's units: null (no
    generic value) is refused once mpc.online_adaptation is on."""
    UNIT_KEYS = ('meas_std', 'model_std', 'theta_std0', 'theta_walk', 'apply_tol')
    meas_std: float | None = setting(None, positive=True)  # the sensor's noise
    model_std: float | None = setting(None, positive=True)  # per sample, besides theta
    theta_std0: float | None = setting(None, positive=True)  # 1/min, prior std at batch start
    theta_walk: float | None = setting(None, nonneg=True)  # 1/min per sample, random walk
    max_rel: float = setting(0.7, positive=True)  # |correction| <= this times mean theta_hat
    # applied only if beyond z_apply posterior std and dead_rel times mean theta_hat, while
    # the model explains the data (mean innovation^2 / its variance over ~window samples
    # below nis_max), and never once held at its bound for a window
    z_apply: float = setting(3.0, nonneg=True)
    dead_rel: float = setting(0.25, nonneg=True)
    nis_max: float = setting(3.0, positive=True)
    window: int = setting(25, positive=True)
    # samples in a row the data must show it before it is applied: a step of theta
    # persists, a noise excursion across the threshold lasts 1-3 samples
    persist: int = setting(5, positive=True)
    apply_tol: float | None = setting(None, nonneg=True)  # 1/min, change passed to the QP


@section
class MpcSettings(Section):
    horizon: int = setting(30, positive=True)  # N, samples
    Q: float = setting(REQUIRED, nonneg=True)
    R: float = setting(REQUIRED, nonneg=True)
    P: float = setting(REQUIRED, nonneg=True)  # terminal weight on the tracking error
    u_min: float = REQUIRED
    u_max: float = REQUIRED
    du_min: float = REQUIRED  # per sample (in-batch delta u)
    du_max: float = REQUIRED
    Du_min: float = REQUIRED  # batch to batch, u^i - u^(i-1)
    Du_max: float = REQUIRED
    x_min: float | None = None  # optional state bounds (hard)
    x_max: float | None = None
    terminal_x_min: float | None = None  # optional terminal set Omega
    terminal_x_max: float | None = None
    u_init: float = REQUIRED  # input before the first sample, and batch 1's "previous batch"
    solver: Literal['osqp', 'daqp'] = 'osqp'  # QP solver of the ML-MPC (qp_backends.py)
    # accept OSQP "solved inaccurate" when the primal residual is below this (output units)
    inaccurate_tol: float = setting(REQUIRED, positive=True)
    osqp: OsqpSettings = setting(default_factory=lambda: OsqpSettings())
    online_adaptation: bool = False  # false: the QP of every sample is the batch's model's
    adaptation: AdaptationSettings = setting(default_factory=lambda: AdaptationSettings())

    def horizon_for(self, n_samples: int) -> int:
        """The horizon a batch of n_samples allows."""
        return int(min(self.horizon, n_samples))

    def check(self, path: str) -> None:
        for lo, hi in (('u_min', 'u_max'), ('du_min', 'du_max'), ('Du_min', 'Du_max')):
            if getattr(self, lo) > getattr(self, hi):
                raise ConfigError(f"config key '{path}.{lo}' must be <= '{path}.{hi}'")
        if not self.u_min <= self.u_init <= self.u_max:
            raise ConfigError(f"config key '{path}.u_init' must lie in "
                              f'[{path}.u_min, {path}.u_max]')
        if not self.du_min <= 0.0 <= self.du_max:
            raise ConfigError(f"config keys '{path}.du_min' <= 0 <= '{path}.du_max' are needed "
                              '(holding the input must be allowed)')
        if not self.Du_min <= 0.0 <= self.Du_max:
            raise ConfigError(f"config keys '{path}.Du_min' <= 0 <= '{path}.Du_max' are needed "
                              '(repeating the previous batch must be allowed)')
        if self.online_adaptation:
            for key in AdaptationSettings.UNIT_KEYS:
                if getattr(self.adaptation, key) is None:
                    raise ConfigError(f"config key '{path}.adaptation.{key}' must be given "
                                      f"(in the process's units) when '{path}.online_"
                                      "adaptation' is on")


@section
class M1Settings(Section):
    # d_hat per interval: 'mean' of the constitutive value at k and k+1, or 'point' (k)
    d_interval: Literal['mean', 'point'] = 'mean'


@section
class M1LsSettings(Section):
    ridge: float = setting(1e-9, nonneg=True)  # of the regressor energy
    prefilter_cutoff: float = setting(0.2, positive=True)


@section
class M2Settings(Section):
    # lambda is dimensionless (times dt * estimated noise std / sqrt(K), estimators/m2.py);
    # penalty 'fused' = |d differences| + rho |d|, 'tv' (differences only) or the paper's
    # literal 'l1' on gamma; prefilter_cutoff: zero-phase low-pass on y and u before the
    # QP, filter_*: on d_hat after it (fractions of Nyquist, >= 1 = off)
    lambda_: float = setting(30.0, nonneg=True, key='lambda')
    penalty: Literal['fused', 'tv', 'l1'] = 'fused'
    rho: float = setting(0.1, nonneg=True)
    noise_floor: float | None = setting(None, positive=True)  # output units; m2 needs it
    prefilter_cutoff: float = setting(0.2, positive=True)
    filter_order: int = setting(2, positive=True)
    filter_cutoff: float = setting(0.1, positive=True)

    def check(self, path: str) -> None:
        if not self.filter_cutoff < 1.0:
            raise ConfigError(f"config key '{path}.filter_cutoff' must be < 1 "
                              '(a fraction of the Nyquist frequency)')


@section
class M3Settings(Section):
    gamma_theta: float | None = setting(None, nonneg=True)  # 1/(y unit^2 min^2); m3 needs it
    lambda_d: float = setting(0.25, nonneg=True)
    eps: float | None = setting(None, positive=True)  # 1/min, the projection's boundary layer
    smooth_cutoff: float = setting(0.1, positive=True)


@section
class IlmpcSettings(Section):
    lambda_d: float = setting(1.0, nonneg=True)
    smooth_cutoff: float = setting(0.1, positive=True)


@section
class IlcSettings(Section):
    gain: float = 0.5
    q_cutoff: float = setting(0.2, positive=True)
    q_order: int = setting(2, positive=True)


def _check_warm_start(dotted: str, value) -> None:
    if value is None or (isinstance(value, str) and value):
        return
    if hasattr(value, 'keys') and set(value) <= {'dir', 'batch'} \
            and isinstance(value.get('dir'), str) and value['dir']:
        b = value.get('batch')
        if b is None or (isinstance(b, int) and not isinstance(b, bool) and b >= 1):
            return
    raise ConfigError(f"config key {dotted!r} must be null, a run folder, or "
                      f'{{dir: FOLDER, batch: N >= 1}}, got {value!r}')


@section
class LearnerSettings(Section):
    method: str = 'm1'  # one of methods.METHODS (checked with the case's list)
    # a run folder (or {dir: FOLDER, batch: N}): batch 1 runs on its last model and its MPC
    # memory (warm_start.py); null: batch 1 starts cold
    warm_start: object = None
    theta_hat0: float = setting(REQUIRED, positive=True)  # 1/min
    d_hat0: float = 0.0
    theta_min: float = setting(0.0, nonneg=True)
    theta_max: float = setting(REQUIRED, positive=True)
    m1: M1Settings = setting(default_factory=lambda: M1Settings())
    m1_ls: M1LsSettings = setting(default_factory=lambda: M1LsSettings())
    m2: M2Settings = setting(default_factory=lambda: M2Settings())
    m3: M3Settings = setting(default_factory=lambda: M3Settings())
    ilmpc: IlmpcSettings = setting(default_factory=lambda: IlmpcSettings())
    ilc: IlcSettings = setting(default_factory=lambda: IlcSettings())

    def check(self, path: str) -> None:
        _check_warm_start(f'{path}.warm_start', self.warm_start)
        if not self.theta_min <= self.theta_hat0 <= self.theta_max:
            raise ConfigError(f"config key '{path}.theta_hat0' must lie in "
                              f'[{path}.theta_min, {path}.theta_max]')
        if not self.theta_max > self.theta_min:
            raise ConfigError(f"config key '{path}.theta_max' must be > '{path}.theta_min'")


@section
class NmpcSettings(Section):
    """The exact-model bound (controllers/nmpc.py): successive linearisation."""
    substeps: int = setting(4, positive=True)  # RK4 steps per sample
    max_iter: int = setting(5, positive=True)  # linearise-and-solve iterations per sample
    tol: float | None = setting(None, positive=True)  # output units; stop below this change


@section
class OutputSettings(Section):
    figures: bool = True
    trajectories: bool = True  # trajectories/batch_NNN.npz
    tracking_batches: tuple | None = None  # batches in tracking.png; None: the case's

    def check(self, path: str) -> None:
        tb = self.tracking_batches  # a list in the file is a tuple here (section.freeze)
        if tb is not None and not (isinstance(tb, tuple) and all(
                isinstance(b, int) and not isinstance(b, bool) and b >= 1 for b in tb)):
            shown = list(tb) if isinstance(tb, tuple) else tb
            raise ConfigError(f"config key '{path}.tracking_batches' must be null or a list "
                              f'of batch numbers >= 1, got {shown!r}')


@section
class OpcuaSettings(Section):
    """The plant server the gateway node connects to (plant.interface: opcua). File
    paths only: the password is in its own file, never in a config."""
    endpoint: str = 'opc.tcp://127.0.0.1:4840/mlmpc/'
    unit: int = setting(1, positive=True)  # the server's unit (Site/Unit_NN) of this graph
    security: Literal['SignAndEncrypt', 'None'] = 'SignAndEncrypt'  # None: insecure loopback
    policy: Literal['Basic256Sha256', 'Aes256_Sha256_RsaPss'] = 'Basic256Sha256'
    certificate: str | None = None  # the gateway's certificate (PEM), signed by the site CA
    private_key: str | None = None
    trusted: str | None = None  # folder of the trust list (the site CA)
    application_uri: str = 'urn:mlmpc:client:gateway'  # as in its certificate
    user: str = ''
    password_file: str | None = None  # mode 0600
    map: str | None = None  # tag map of a server with its own layout (mlmpc_opcua.tags)
    connect_timeout_s: float = setting(4.0, positive=True)

    def check_usable(self, path: str = 'opcua') -> None:
        """What a gateway needs (checked where plant.interface is opcua)."""
        if self.security == 'SignAndEncrypt' and not (self.certificate and self.private_key):
            raise ConfigError(f"config key '{path}.certificate' and '{path}.private_key' "
                              'are needed with security SignAndEncrypt')


__all__ = ['PlantSettings', 'ReferenceSettings', 'OsqpSettings', 'AdaptationSettings',
           'MpcSettings', 'M1Settings', 'M1LsSettings', 'M2Settings', 'M3Settings',
           'IlmpcSettings', 'IlcSettings', 'LearnerSettings', 'NmpcSettings',
           'OutputSettings', 'OpcuaSettings', 'check_value']
