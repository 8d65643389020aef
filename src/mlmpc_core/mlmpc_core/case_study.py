"""Case studies as plug-ins: one batch process = one `CaseStudy` subclass, found by name.

A case study brings what the generic core must not know: its config section (a frozen
Section of its keys, with defaults and checks), its values for the generic keys in its
process's units (bounds, weights, the initial theta_hat), its plant, its reference, the LPV form its model takes, its Method 1 where
one exists and which methods apply, its figures and its model card. The generic code
(config, QP, estimators, campaign, nodes, log tools) asks `cfg.case_study` (or
`case_of(cfg)`) and never branches on `plant.kind`.

Registry: Python entry points of the group `mlmpc.case_studies` (the way ros2cli finds
its verbs); the entry point's name is the `plant.kind` value, its value `module:Class`.
A package declares it in its setup.py:

    entry_points={'mlmpc.case_studies': ['mycase = my_package.case:MyCase']}
"""
from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from .section import Section

ENTRY_POINT_GROUP = 'mlmpc.case_studies'


class CaseStudyError(LookupError):
    """No case study of that name is registered, or its entry point does not load."""


class UnknownCaseStudy(CaseStudyError):
    """No case study of that name is registered."""


class CaseStudy:
    """Base of a case study; a subclass sets the attributes and overrides what differs.

    The defaults below are those of a process in the paper's Eq. 7 form that has no
    Method 1 of its own and uses the generic piecewise-linear reference and figures.
    """

    name: str = ''  # the value of plant.kind
    section: str | None = None  # config section of the case's keys; None: `name`
    # the section's keys: a frozen Section (mlmpc_core.section) with every default; its
    # FREE keys hold a mapping set as a whole (batch schedules): a file or override
    # replaces it instead of merging key by key
    settings: type[Section] = Section
    # the case's values for generic keys, e.g. {'plant': {'dt': 0.5}, 'mpc': {'Q': 1.0}}:
    # every generic key in the process's units (REQUIRED in config.sections) must be here
    generic_defaults: dict = {}
    # learner.method values that apply to this process
    methods: tuple = ('m2', 'm3', 'ilmpc', 'ilc', 'none')
    # LPV form of the model: False = Eq. 7, dx/dt = -theta (x - u) + d;
    # True = Eq. 26, dx/dt = -theta x + b u + d with the input gain b = LpvModel.b_hat
    input_gain: bool = False
    model_card: str | None = None  # the model card: every parameter with unit and source
    labels: tuple = ('y[0]', 'u[0]')  # axis labels of the output and the input, with units
    plant_class: type | None = None  # ny, nu, nx; plant_class(cfg)

    @property
    def config_section(self) -> str:
        return self.section or self.name

    @property
    def defaults(self) -> dict:
        """Every key of the section with its default."""
        return self.settings.defaults()

    @property
    def free_mappings(self) -> tuple:
        return tuple(self.settings.FREE)

    def section_defaults(self) -> dict:
        return self.settings.defaults()

    def check(self, cfg) -> None:
        """Rules between the case's section and the generic ones (ConfigError naming
        the key); the section checks its own keys."""

    def make_plant(self, cfg):
        return self.plant_class(cfg)

    def io_sizes(self) -> tuple[int, int]:
        """(ny, nu) of the plant, without building one."""
        return int(self.plant_class.ny), int(self.plant_class.nu)

    def reference(self, cfg) -> np.ndarray:
        """r_k at t_k = k dt, k = 0..K, (K+1,): the piecewise-linear `reference.points`."""
        return points_reference(cfg)

    def tracking_batches(self, batches: list[int]) -> list[int]:
        """The batches tracking.png shows when output.tracking_batches is null: the first
        two and the last."""
        return sorted({b for b in (1, 2, max(batches)) if b in batches})

    def nominal_input_gain(self, cfg) -> float | None:
        """The input gain b of batch 1 (and of a model that comes without b_hat) for a
        case of the Eq. 26 form; None for the Eq. 7 form (b = theta)."""
        return None

    def constitutive_disturbance(self, cfg, x: np.ndarray) -> np.ndarray:
        """Method 1 (Eq. 8): d = f_d(x) at every sample from the measured states x
        (K+1, nx), (K+1,). Only cases with a constitutive relation for d provide it."""
        raise NotImplementedError(f'case study {self.name!r} has no constitutive relation '
                                  'for d (Method 1)')

    def theta_for_batch(self, cfg, batch: int) -> float:
        """The plant's true theta in `batch`, for the methods that take it from the
        plant (Method 1 with theta known, the exact-model bound)."""
        raise NotImplementedError(f'case study {self.name!r} has no scheduled true theta')

    def exact_model(self, cfg, batch: int):
        """The process's own dynamics with the plant's true parameters of `batch`, for the
        exact-model bound (learner.method nmpc): a controllers.nmpc.ExactModel, or None
        when the case offers no bound (then 'nmpc' must not be in `methods`)."""
        return None

    def estimator(self, cfg, method: str):
        """The case's own estimator for `method` (e.g. a Method 1 of another form), or
        None: the generic one of mlmpc_core.estimators."""
        return None

    def scenario(self, cfg, rng: np.random.Generator) -> dict:
        """A fleet unit's own plant, drawn with rng: {dotted config key: value} over the
        fleet's config (mlmpc_core.fleet). Default: none (the units differ in their seed)."""
        return {}

    def scenario_features(self, cfg, batch: int) -> dict:
        """What tells this unit's plant from another's in `batch`, as named numbers (for
        a fleet's warm start from the closest unit, mlmpc_core.fleet). Default: none."""
        return {}

    def figures(self, doc: dict, out_dir: Path, batches=None) -> list[Path]:
        """The PNGs of a campaign folder (doc: summary.load_campaign). Default: the
        generic error_norm, theta_hat, tracking and d_hat figures."""
        from .figures import generic_figures
        return generic_figures(doc, Path(out_dir), batches or self.tracking_batches(
            [int(b) for b in doc['trajectories']] or [1]))


def make_figures(out_dir, batches=None, doc: dict | None = None) -> list[Path]:
    """The figures of a campaign folder (or of `doc`, built elsewhere, e.g. from logs),
    as its case study draws them."""
    from .summary import load_campaign
    out_dir = Path(out_dir)
    doc = load_campaign(out_dir) if doc is None else doc
    return get_case(doc['config']['plant']['kind']).figures(doc, out_dir, batches)


def sample_times(cfg) -> np.ndarray:
    """t_k = k dt, k = 0..K, in minutes from the batch's start."""
    return np.arange(cfg.n_samples + 1) * float(cfg.plant.dt)


def points_reference(cfg) -> np.ndarray:
    """The piecewise-linear reference through `reference.points` at the sample times."""
    if cfg.reference.points is None:
        from .section import ConfigError
        raise ConfigError(f"config key 'reference.points' must be given: case study "
                          f'{cfg.plant.kind!r} follows the piecewise-linear reference')
    pts = np.asarray(cfg.reference.points, dtype=float)
    return np.interp(sample_times(cfg), pts[:, 0], pts[:, 1])


_LOADED: dict[str, CaseStudy] = {}


def _entry_points() -> dict[str, metadata.EntryPoint]:
    found: dict[str, metadata.EntryPoint] = {}
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)  # first on sys.path wins, as for imports
    return found


def available() -> list[str]:
    """The names (plant.kind values) of every registered case study."""
    return sorted(set(_entry_points()) | set(_LOADED))


def get_case(name: str) -> CaseStudy:
    """The case study registered as `name`, loaded once per process (the entry points
    are scanned only for a name not loaded yet: a scan costs tens of ms)."""
    if name in _LOADED:
        return _LOADED[name]
    eps = _entry_points()
    if name not in eps:
        raise UnknownCaseStudy(f'no case study {name!r} is registered (entry point group '
                             f"{ENTRY_POINT_GROUP!r}); registered: {', '.join(sorted(eps))}")
    try:
        obj = eps[name].load()
    except Exception as exc:  # an installed plug-in that does not import
        raise CaseStudyError(f'case study {name!r} ({eps[name].value}) does not load: '
                             f'{type(exc).__name__}: {exc}') from exc
    case = obj() if isinstance(obj, type) else obj
    if not isinstance(case, CaseStudy):
        raise CaseStudyError(f'case study {name!r} ({eps[name].value}) is not a CaseStudy')
    if case.name != name:
        raise CaseStudyError(f"case study {eps[name].value} is named {case.name!r}, "
                             f'registered as {name!r}')
    _LOADED[name] = case
    return case


def case_of(cfg) -> CaseStudy:
    """The case study a config runs (its plant.kind)."""
    return get_case(cfg.plant.kind)


__all__ = ['CaseStudy', 'CaseStudyError', 'UnknownCaseStudy', 'ENTRY_POINT_GROUP', 'available', 'case_of',
           'get_case', 'make_figures', 'sample_times', 'points_reference']
