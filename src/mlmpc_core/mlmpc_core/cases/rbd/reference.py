"""The optimal reference profiles of the RBD (Fig. 19-20), made offline by
scripts/rbd_reference.py and stored in data/rbd_reference.npz."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / 'data' / 'rbd_reference.npz'


@lru_cache(maxsize=1)
def load_reference() -> dict:
    """t_s (M+1,) s, T (M+1,) K, water (M+1,) kmol, Q (M,) kW, reflux (M,) kmol/s."""
    if not DATA.is_file():
        raise FileNotFoundError(f'{DATA} is missing: run scripts/rbd_reference.py')
    with np.load(DATA) as z:
        return {k: z[k].copy() for k in z.files}


def reference_temperature(cfg) -> np.ndarray:
    """Reactor temperature reference at the sample times t_k = k dt, (K+1,) K."""
    from ...reference import sample_times
    ref = load_reference()
    return np.interp(sample_times(cfg) * 60.0, ref['t_s'], ref['T'])
