"""The plant's safe input: what it applies over a sample whose input did not come in time
(or came malformed). Shared by every plant boundary (the ROS plant node, the OPC UA
plant server), so a held sample is the same whichever plant ran."""
from __future__ import annotations

import numpy as np


def parse_safe_input(value: str, u_min: float, u_max: float):
    """'hold' -> None; a number inside [u_min, u_max] -> float; else ValueError."""
    if value == 'hold':
        return None
    u = float(value)
    if not u_min <= u <= u_max:
        raise ValueError(f'{u} outside the input bounds [{u_min:g}, {u_max:g}]')
    return u


def safe_input(target, u_last: np.ndarray, u_bounds: tuple, du_bounds: tuple) -> np.ndarray:
    """target None: hold u_last; else move towards target within the delta u bounds,
    inside the input bounds."""
    if target is None:
        return u_last
    u = np.clip(target, u_last + du_bounds[0], u_last + du_bounds[1])
    return np.clip(u, *u_bounds)
