"""Campaign configuration: defaults, YAML/JSON files, `key=value` overrides, validation.

Every key has a default: the generic ones here (a case study may give its own values for
them, `CaseStudy.generic_defaults`), those of the case study (plant.kind) in its
`CaseStudy.defaults` under its own section. A file or an override may only set keys that
exist, so a typo is refused with a message that names it instead of being ignored.
"""
from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import yaml

METHODS = ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'ilc', 'none', 'nmpc')
# the methods whose controller is MlMpc on a learned (or kept) theta_hat
ADAPTIVE_METHODS = ('m1', 'm1_ls', 'm2', 'm3', 'ilmpc', 'none')

# the values are the paper's reactor's; a case study gives its own for any of them in
# CaseStudy.generic_defaults
DEFAULTS: dict = {
    'batches': 10,
    'seed': 0,
    # the generic plant keys; the case study's own keys are added from its `defaults`
    # under its section (mlmpc_core.case_study)
    'plant': {
        'kind': 'reactor',  # the case study (plant.kind), by its registered name
        'dt': 0.2,  # min; 400 samples per 80 min batch
        'batch_minutes': 80.0,
    },
    'reference': {
        # (t [min], T [degC]), piecewise linear
        'points': [[0.0, 20.0], [20.0, 30.0], [50.0, 30.0], [60.0, 35.0],
                   [70.0, 35.0], [80.0, 25.0]],
    },
    'mpc': {
        'horizon': 30,
        'Q': 1.0e6,
        'R': 1.0e6,
        'P': 1.0e6,  # terminal weight on the tracking error
        'u_min': 10.0, 'u_max': 50.0,  # degC
        'du_min': -1.0, 'du_max': 1.0,  # per sample (in-batch delta u)
        'Du_min': -10.0, 'Du_max': 10.0,  # batch to batch, u^i - u^(i-1)
        'x_min': None, 'x_max': None,  # optional state bounds (soft-free: hard)
        'terminal_x_min': None, 'terminal_x_max': None,  # optional terminal set Omega
        'u_init': 20.0,  # input before the first sample and batch-1 "previous batch" input
        # QP solver of the ML-MPC (qp_backends.py): osqp (the design's), or daqp
        'solver': 'osqp',
        # accept OSQP "solved inaccurate" when the primal residual is below this (degC)
        'inaccurate_tol': 1e-4,
        # polish off: it doubles the time per sample, and its C code prints to stdout
        'osqp': {'eps_abs': 1e-7, 'eps_rel': 1e-7, 'max_iter': 4000, 'polishing': False,
                 'check_termination': 25, 'adaptive_rho': True,
                 # no Ruiz scaling: the objective is already divided by its largest weight,
                 # and without it a P update refactorises ~25 us faster
                 'scaling': 0},
        # within-batch correction of theta_hat from the batch's own measurements
        # (adaptation.py); false: the QP of every sample is today's
        'online_adaptation': False,
        'adaptation': {
            'meas_std': 0.1,  # degC, the sensor's noise (raised if the batch's data show more)
            'model_std': 0.01,  # degC per sample, model error besides theta (d_hat)
            'theta_std0': 0.05,  # 1/min, prior std of the correction at batch start
            'theta_walk': 1.0e-4,  # 1/min per sample, random walk of the correction
            'max_rel': 0.7,  # |correction| <= this times the model's mean theta_hat
            # applied only if beyond z_apply posterior std and dead_rel times mean theta_hat,
            # while the model explains the data (mean innovation^2 / its variance over
            # ~window samples below nis_max), and never once held at its bound for a window
            'z_apply': 3.0, 'dead_rel': 0.25, 'nis_max': 3.0, 'window': 25,
            # samples in a row the data must show it before it is applied: a step of theta
            # persists, a noise excursion across the threshold lasts 1-3 samples
            'persist': 5,
            'apply_tol': 1.0e-3,  # 1/min, change that is passed on to the QP
        },
    },
    'learner': {
        'method': 'm1',
        # a run folder (or {dir: FOLDER, batch: N}): batch 1 runs on its last model and
        # its MPC memory (warm_start.py); null: batch 1 starts cold
        'warm_start': None,
        'theta_hat0': 3.0,  # 1/min, poorly chosen on purpose (true 0.09)
        'd_hat0': 0.0,  # K/min
        'theta_min': 0.0, 'theta_max': 5.0,
        # d_hat per interval: 'mean' of the reaction heat at k and k+1, or 'point' (k)
        'm1': {'d_interval': 'mean'},
        'm1_ls': {'ridge': 1e-9, 'prefilter_cutoff': 0.2},  # ridge: of the regressor energy
        # lambda is dimensionless (times dt * estimated noise std / sqrt(K), estimators/m2.py);
        # penalty 'fused' = |d differences| + rho |d|, 'tv' (differences only) or the
        # paper's literal 'l1' on gamma; prefilter_cutoff: zero-phase low-pass on T and Tj
        # before the QP, filter_*: on d_hat after it (fractions of Nyquist, >= 1 = off)
        'm2': {'lambda': 30.0, 'penalty': 'fused', 'rho': 0.1, 'noise_floor': 0.01,
               'prefilter_cutoff': 0.2,
               'filter_order': 2, 'filter_cutoff': 0.1},
        # gamma_theta in 1/(degC^2 min^2): the error still falls at 3x, diverges at 10x
        # eps: width of the projection's boundary layer; 0.01 keeps it below theta = 0.013
        # (with 0.1 it reaches 0.116, slowing the learning of the true 0.09 and 0.05)
        'm3': {'gamma_theta': 0.1, 'lambda_d': 0.25, 'eps': 0.01, 'smooth_cutoff': 0.1},
        'ilmpc': {'lambda_d': 1.0, 'smooth_cutoff': 0.1},
        'ilc': {'gain': 0.5, 'q_cutoff': 0.2, 'q_order': 2},
    },
    # exact-model bound (controllers/nmpc.py): successive linearisation of the case's model
    'nmpc': {
        'substeps': 4,  # RK4 steps per sample for the prediction and its sensitivities
        'max_iter': 5,  # linearise-and-solve iterations per sample
        'tol': 1e-3,  # degC; stop when the input sequence changes less than this
    },
    'output': {
        'figures': True,
        'trajectories': True,  # trajectories/batch_NNN.npz
        'tracking_batches': None,  # batches in tracking.png; None: 1, 2, 6, 7, 8, last
    },
}


class ConfigError(ValueError):
    """A configuration key or value is not acceptable; the message names it."""


def _case(kind):
    """The registered case study of plant.kind `kind` (ConfigError naming the key)."""
    from .case_study import CaseStudyError, UnknownCaseStudy, available, get_case
    if not isinstance(kind, str) or not kind:
        raise ConfigError(f"config key 'plant.kind' must be the name of a case study, got {kind!r}")
    try:
        return get_case(kind)
    except UnknownCaseStudy:
        raise ConfigError(f"config key 'plant.kind' must be one of {', '.join(available())} "
                          f'(the registered case studies), got {kind!r}') from None
    except CaseStudyError as exc:
        raise ConfigError(f"config key 'plant.kind' {kind!r}: {exc}") from None


class _Loader(yaml.SafeLoader):
    """YAML 1.1 with YAML 1.2's floats: PyYAML reads 1.0e6 and 1e6 (no sign in the
    exponent, or no dot) as strings, where every reader of a config means the number."""


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def read_yaml(text: str):
    """A config (file, override value, a run folder's config.yaml) from YAML text."""
    return yaml.load(text, Loader=_Loader)


def _set_generic(base: dict, new: dict, kind: str, prefix: str) -> None:
    for key, value in new.items():
        name = f'{prefix}{key}'
        if key not in base or name == 'plant.kind':
            raise ConfigError(f'case study {kind!r} gives a default for {name!r}, which is '
                              'not a generic config key')
        if isinstance(base[key], dict) and isinstance(value, dict):
            _set_generic(base[key], value, kind, name + '.')
        else:
            base[key] = copy.deepcopy(value)


def _generic_defaults(kind: str) -> dict:
    """The generic defaults as case study `kind` gives them (without its own section)."""
    case = _case(kind)
    if case.config_section in DEFAULTS:
        raise ConfigError(f'case study {kind!r} names the generic section '
                          f'{case.config_section!r} as its own')
    cfg = copy.deepcopy(DEFAULTS)
    _set_generic(cfg, case.generic_defaults, kind, '')
    cfg['plant']['kind'] = kind
    return cfg


def _follow(cfg: dict, old: dict, new: dict) -> None:
    """Generic keys still at the old case's default take the new case's."""
    for key, value in new.items():
        if isinstance(value, dict) and isinstance(cfg.get(key), dict):
            _follow(cfg[key], old[key], value)
        elif cfg.get(key) == old[key] and old[key] != value:
            cfg[key] = copy.deepcopy(value)


def _swap_case(cfg: dict, kind) -> None:
    """Make `kind` the case study of cfg: its section replaces the old case's, and generic
    keys nobody set (still at the old case's default) take the new case's default."""
    old_kind = cfg['plant']['kind']
    _follow(cfg, _generic_defaults(old_kind), _generic_defaults(kind))
    cfg.pop(_case(old_kind).config_section, None)
    cfg['plant']['kind'] = kind
    case = _case(kind)
    cfg[case.config_section] = case.section_defaults()


def default_config(kind: str | None = None) -> dict:
    """The defaults of case study `kind` (None: the default plant.kind)."""
    kind = kind or DEFAULTS['plant']['kind']
    cfg = _generic_defaults(kind)
    case = _case(kind)
    cfg[case.config_section] = case.section_defaults()
    return cfg


def _free_mappings(cfg: dict) -> set:
    case = _case(cfg['plant']['kind'])
    return {f'{case.config_section}.{key}' for key in case.free_mappings}


def _new_kind(new: dict):
    plant = new.get('plant') if isinstance(new, dict) else None
    if isinstance(plant, dict) and 'kind' in plant:
        return plant['kind']
    return None


def _merge(base: dict, new: dict, prefix: str, free: set | None = None) -> None:
    """Set the keys of `new` in `base` (refusing unknown keys). At the top level a new
    plant.kind first swaps the case study's defaults."""
    if not prefix:
        kind = _new_kind(new)
        if kind is not None and kind != base['plant']['kind']:
            _swap_case(base, kind)
        free = _free_mappings(base)
    if prefix == 'plant.':
        _refuse_moved_keys(base['kind'], new)
    for key, value in new.items():
        name = f'{prefix}{key}'
        if key not in base:
            raise ConfigError(f'unknown config key {name!r}')
        if isinstance(base[key], dict) and name not in free:
            if not isinstance(value, dict):
                raise ConfigError(f'config key {name!r} must be a mapping')
            _merge(base[key], value, name + '.', free)
        else:
            base[key] = value


def _refuse_moved_keys(kind: str, plant: dict) -> None:
    """A case study's keys in the generic plant section (as config files and run folders
    written before each case had its own section spell them): refused, naming the new key."""
    case = _case(kind)
    moved = [key for key in plant if key not in DEFAULTS['plant'] and key in case.defaults]
    if moved:
        section = case.config_section
        keys, verb = ('keys', 'are') if len(moved) > 1 else ('key', 'is')
        raise ConfigError(
            f"config {keys} {', '.join(f'plant.{k}' for k in moved)} of case study {kind!r} "
            f"{verb} now {', '.join(f'{section}.{k}' for k in moved)}: its keys live in its "
            f'own section {section!r}, the plant section keeps only '
            f"{', '.join(DEFAULTS['plant'])}")


def parse_override(text: str) -> dict:
    """'a.b.c=value' -> {'a': {'b': {'c': value}}}, the value parsed as YAML."""
    if '=' not in text:
        raise ConfigError(f'override {text!r} is not key=value')
    key, raw = text.split('=', 1)
    key = key.strip()
    if not key:
        raise ConfigError(f'override {text!r} has an empty key')
    try:
        value = read_yaml(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f'override {key!r}: cannot parse value {raw!r}: {exc}') from exc
    node: dict = {}
    cursor = node
    parts = key.split('.')
    for part in parts[:-1]:
        cursor[part] = {}
        cursor = cursor[part]
    cursor[parts[-1]] = value
    return node


def load_config(path: str | Path | None = None, overrides: list[str] = ()) -> dict:
    data = None
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f'config file {str(path)!r} does not exist')
        text = path.read_text()
        try:
            data = json.loads(text) if path.suffix == '.json' else read_yaml(text)
        except (ValueError, yaml.YAMLError) as exc:
            raise ConfigError(f'config file {str(path)!r} is not valid: {exc}') from exc
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f'config file {str(path)!r} must hold a mapping')
    layers = ([data] if data else []) + [parse_override(text) for text in overrides]
    # the case study (plant.kind) decides which section defaults exist: the last layer
    # that names it wins, as for any key
    kind = DEFAULTS['plant']['kind']
    for layer in layers:
        kind = _new_kind(layer) if _new_kind(layer) is not None else kind
    cfg = default_config(kind)
    for layer in layers:
        _merge(cfg, layer, '')
    validate(cfg)
    return cfg


def check_number(cfg: dict, dotted: str, *, positive=False, nonneg=False, integer=False,
                 allow_none=False):
    """Refuse (ConfigError naming `dotted`) a value that is not a finite number of the kind."""
    node = cfg
    for part in dotted.split('.'):
        node = node[part]
    if node is None and allow_none:
        return
    check_value(dotted, node, positive=positive, nonneg=nonneg, integer=integer)


def check_value(dotted: str, value, *, positive=False, nonneg=False, integer=False) -> None:
    """check_number's test of one value (e.g. an entry of a schedule), named `dotted`."""
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type or not math.isfinite(value):
        kind = 'an integer' if integer else 'a finite number'
        raise ConfigError(f'config key {dotted!r} must be {kind}, got {value!r}')
    if positive and value <= 0:
        raise ConfigError(f'config key {dotted!r} must be > 0, got {value!r}')
    if nonneg and value < 0:
        raise ConfigError(f'config key {dotted!r} must be >= 0, got {value!r}')


_number = check_number


def check_schedule(cfg: dict, dotted: str, *, from_batch_1: bool = False) -> dict:
    """A batch schedule {first batch: value} with integer keys >= 1, sorted (ConfigError
    naming `dotted` otherwise); string keys (JSON / YAML quoting) become integers.
    from_batch_1: it must be non-empty and give batch 1's value. The values are the
    caller's to check."""
    node = cfg
    for part in dotted.split('.'):
        node = node[part]
    if not isinstance(node, dict) or (from_batch_1 and not node):
        raise ConfigError(f'config key {dotted!r} must be a '
                          f"{'non-empty ' if from_batch_1 else ''}mapping first batch -> value")
    clean = {}
    for first, value in node.items():
        try:
            first_i = int(first)
        except (TypeError, ValueError):
            raise ConfigError(f'config key {dotted!r} has a non-integer batch {first!r}')
        if first_i < 1 or isinstance(first, bool):
            raise ConfigError(f'config key {dotted!r} entry {first!r} needs a batch >= 1')
        clean[first_i] = value
    if from_batch_1 and 1 not in clean:
        raise ConfigError(f'config key {dotted!r} must give the value of batch 1')
    return dict(sorted(clean.items()))


def validate(cfg: dict) -> None:
    from .case_study import CaseStudy
    _number(cfg, 'batches', positive=True, integer=True)
    _number(cfg, 'seed', nonneg=True, integer=True)
    p = cfg['plant']
    case = _case(p['kind'])
    for key in ('dt', 'batch_minutes'):
        _number(cfg, f'plant.{key}', positive=True)
    ratio = p['batch_minutes'] / p['dt']
    if abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError("config key 'plant.batch_minutes' must be a multiple of 'plant.dt'")
    case.validate(cfg)

    pts = cfg['reference']['points']
    try:
        arr = [(float(a), float(b)) for a, b in pts]
    except (TypeError, ValueError):
        raise ConfigError("config key 'reference.points' must be a list of [t, value] pairs")
    if len(arr) < 2 or any(b[0] <= a[0] for a, b in zip(arr, arr[1:])):
        raise ConfigError("config key 'reference.points' needs >= 2 points with increasing t")

    m = cfg['mpc']
    _number(cfg, 'mpc.horizon', positive=True, integer=True)
    for key in ('Q', 'R', 'P'):
        _number(cfg, f'mpc.{key}', nonneg=True)
    for lo, hi in (('u_min', 'u_max'), ('du_min', 'du_max'), ('Du_min', 'Du_max')):
        _number(cfg, f'mpc.{lo}')
        _number(cfg, f'mpc.{hi}')
        if m[lo] > m[hi]:
            raise ConfigError(f"config key 'mpc.{lo}' must be <= 'mpc.{hi}'")
    for key in ('x_min', 'x_max', 'terminal_x_min', 'terminal_x_max'):
        _number(cfg, f'mpc.{key}', allow_none=True)
    _number(cfg, 'mpc.u_init')
    if not m['u_min'] <= m['u_init'] <= m['u_max']:
        raise ConfigError("config key 'mpc.u_init' must lie in [mpc.u_min, mpc.u_max]")
    if not m['du_min'] <= 0.0 <= m['du_max']:
        raise ConfigError("config keys 'mpc.du_min' <= 0 <= 'mpc.du_max' are needed "
                          '(holding the input must be allowed)')
    if not m['Du_min'] <= 0.0 <= m['Du_max']:
        raise ConfigError("config keys 'mpc.Du_min' <= 0 <= 'mpc.Du_max' are needed "
                          '(repeating the previous batch must be allowed)')
    if m['solver'] not in ('osqp', 'daqp'):
        raise ConfigError("config key 'mpc.solver' must be 'osqp' or 'daqp', "
                          f"got {m['solver']!r}")
    _number(cfg, 'mpc.inaccurate_tol', positive=True)
    _number(cfg, 'mpc.osqp.eps_abs', positive=True)
    _number(cfg, 'mpc.osqp.eps_rel', nonneg=True)
    _number(cfg, 'mpc.osqp.max_iter', positive=True, integer=True)
    if not isinstance(m['online_adaptation'], bool):
        raise ConfigError("config key 'mpc.online_adaptation' must be true or false, "
                          f"got {m['online_adaptation']!r}")
    for key in ('meas_std', 'model_std', 'theta_std0', 'max_rel', 'nis_max'):
        _number(cfg, f'mpc.adaptation.{key}', positive=True)
    _number(cfg, 'mpc.adaptation.window', positive=True, integer=True)
    _number(cfg, 'mpc.adaptation.persist', positive=True, integer=True)
    for key in ('theta_walk', 'apply_tol', 'z_apply', 'dead_rel'):
        _number(cfg, f'mpc.adaptation.{key}', nonneg=True)
    if m['online_adaptation'] and cfg['learner']['method'] not in ADAPTIVE_METHODS:
        # ilc applies a feed-forward, nmpc the plant's own model: no theta_hat to correct
        raise ConfigError("config key 'mpc.online_adaptation' works with learner.method "
                          f"{', '.join(ADAPTIVE_METHODS)}, got {cfg['learner']['method']!r}")

    ln = cfg['learner']
    if ln['method'] not in METHODS:
        raise ConfigError(f"config key 'learner.method' must be one of {', '.join(METHODS)}, "
                          f"got {ln['method']!r}")
    if ln['method'] not in case.methods:
        raise ConfigError(f"config key 'learner.method': plant.kind {p['kind']!r} supports "
                          f"{', '.join(case.methods)}, got {ln['method']!r}")
    if ln['method'] == 'nmpc' and type(case).exact_model is CaseStudy.exact_model:
        raise ConfigError(f"config key 'learner.method': nmpc needs an exact model, and "
                          f"case study {p['kind']!r} lists nmpc without one "
                          '(CaseStudy.exact_model)')
    _warm_start_key(ln['warm_start'])
    _number(cfg, 'learner.theta_hat0', positive=True)
    _number(cfg, 'learner.d_hat0')
    _number(cfg, 'learner.theta_min', nonneg=True)
    _number(cfg, 'learner.theta_max', positive=True)
    if not ln['theta_min'] <= ln['theta_hat0'] <= ln['theta_max']:
        raise ConfigError("config key 'learner.theta_hat0' must lie in "
                          '[learner.theta_min, learner.theta_max]')
    _number(cfg, 'learner.m2.lambda', nonneg=True)
    _number(cfg, 'learner.m2.filter_cutoff', positive=True)
    if not cfg['learner']['m2']['filter_cutoff'] < 1.0:
        raise ConfigError("config key 'learner.m2.filter_cutoff' must be < 1 "
                          '(a fraction of the Nyquist frequency)')
    _number(cfg, 'learner.m3.gamma_theta', nonneg=True)
    _number(cfg, 'learner.m3.lambda_d', nonneg=True)
    _number(cfg, 'learner.m3.eps', positive=True)
    if not ln['theta_max'] > ln['theta_min']:
        raise ConfigError("config key 'learner.theta_max' must be > 'learner.theta_min'")
    if ln['m1']['d_interval'] not in ('mean', 'point'):
        raise ConfigError("config key 'learner.m1.d_interval' must be 'mean' or 'point', "
                          f"got {ln['m1']['d_interval']!r}")
    _number(cfg, 'learner.m1_ls.ridge', nonneg=True)
    if ln['m2']['penalty'] not in ('fused', 'tv', 'l1'):
        raise ConfigError("config key 'learner.m2.penalty' must be 'fused', 'tv' or 'l1', "
                          f"got {ln['m2']['penalty']!r}")
    _number(cfg, 'learner.m2.rho', nonneg=True)
    _number(cfg, 'learner.m2.noise_floor', positive=True)
    _number(cfg, 'learner.m2.filter_order', positive=True, integer=True)
    # cutoffs are fractions of the Nyquist frequency; a value >= 1 switches that filter off
    for key in ('m1_ls.prefilter_cutoff', 'm2.prefilter_cutoff', 'm3.smooth_cutoff',
                'ilmpc.smooth_cutoff', 'ilc.q_cutoff'):
        _number(cfg, f'learner.{key}', positive=True)
    _number(cfg, 'learner.ilmpc.lambda_d', nonneg=True)
    _number(cfg, 'learner.ilc.gain')
    _number(cfg, 'learner.ilc.q_order', positive=True, integer=True)

    _number(cfg, 'nmpc.substeps', positive=True, integer=True)
    _number(cfg, 'nmpc.max_iter', positive=True, integer=True)
    _number(cfg, 'nmpc.tol', positive=True)
    out = cfg['output']
    for key in ('figures', 'trajectories'):
        if not isinstance(out[key], bool):
            raise ConfigError(f"config key 'output.{key}' must be true or false, got {out[key]!r}")
    tb = out['tracking_batches']
    if tb is not None and (not isinstance(tb, list) or not all(
            isinstance(b, int) and not isinstance(b, bool) and b >= 1 for b in tb)):
        raise ConfigError("config key 'output.tracking_batches' must be null or a list of "
                          f'batch numbers >= 1, got {tb!r}')


def _warm_start_key(value) -> None:
    if value is None or (isinstance(value, str) and value):
        return
    if isinstance(value, dict) and set(value) <= {'dir', 'batch'} \
            and isinstance(value.get('dir'), str) and value['dir']:
        b = value.get('batch')
        if b is None or (isinstance(b, int) and not isinstance(b, bool) and b >= 1):
            return
    raise ConfigError("config key 'learner.warm_start' must be null, a run folder, or "
                      f'{{dir: FOLDER, batch: N >= 1}}, got {value!r}')


def n_samples(cfg: dict) -> int:
    return int(round(cfg['plant']['batch_minutes'] / cfg['plant']['dt']))


def theta_for_batch(cfg: dict, batch: int) -> float:
    """The plant's true theta in `batch`, as its case study schedules it."""
    return float(_case(cfg['plant']['kind']).theta_for_batch(cfg, int(batch)))
