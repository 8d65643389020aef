"""Wall time of one 20,400 s RBD batch of the rigorous plant (cases/rbd), open loop on
the optimal Q and reflux profiles, 170 samples of 120 s (one BDF solve per sample), and
its real-time factor (1000x is 20.4 s of wall time per batch).

    mlmpc-benchmark-rbd [--repeat 3]
"""
import argparse
import os
import sys
import time

import numpy as np

from mlmpc_core.cases.rbd.reference import load_reference
from mlmpc_core.config import load_config
from mlmpc_core.plants import make_plant

from .common import checkout


TARGET_FACTOR = 1000.0  # simulated seconds per wall second


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--repeat', type=int, default=3)
    args = ap.parse_args(argv)
    cfg = load_config(checkout() / 'config' / 'rbd_m1.yaml')
    plant = make_plant(cfg)
    ref = load_reference()
    walls, nfevs = [], []
    for _ in range(args.repeat):
        plant.nfev = 0
        t0 = time.perf_counter()
        plant.start_batch(1)
        for k in range(plant.n_samples):
            plant.step([ref['Q'][k]])
        walls.append(time.perf_counter() - t0)
        nfevs.append(plant.nfev)
    sim = plant.n_samples * plant.dt_s
    wall = float(np.median(walls))
    factor = sim / wall
    verdict = 'met' if factor >= TARGET_FACTOR else 'NOT met'
    lines = (
        f'{plant.n_samples} samples, {sim:.0f} s simulated: wall median {wall:.2f} s '
        f'(min {min(walls):.2f}, max {max(walls):.2f}) over {args.repeat} runs, '
        f'{factor:.0f}x real time, {int(np.median(nfevs))} RHS calls per batch '
        f'(vectorised Jacobian columns count once), load average {os.getloadavg()[0]:.2f}',
        f'real-time factor {factor:.0f}x (median): target >= {TARGET_FACTOR:.0f}x, i.e. '
        f'< {sim / TARGET_FACTOR:.1f} s wall per batch: {verdict}')
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    sys.exit(main())
