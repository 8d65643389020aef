"""The plant's own numbers, checked: the case study's plant simulated again with the
inputs a log says it applied must give every logged measurement, bit for bit."""
import numpy as np

from mlmpc_core.plants import make_plant


def assert_resimulated(cfg, batch: int, meas, applied) -> None:
    """meas: the batch's logged measurements (samples 0..K); applied: its inputs (K,)."""
    plant = make_plant(cfg)
    m = plant.start_batch(batch)
    assert np.array_equal(m.y, meas[0].y) and np.array_equal(m.x, meas[0].x)
    for k in range(len(applied)):
        m = plant.step(np.array([applied[k]]))
        assert np.array_equal(m.y, meas[k + 1].y) and np.array_equal(m.x, meas[k + 1].x), k
