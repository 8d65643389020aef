"""The plant of the configured case study: `make_plant(cfg)` asks mlmpc_core.case_study."""
from __future__ import annotations

from ..case_study import case_of


def plant_class(cfg):
    return case_of(cfg).plant_class


def make_plant(cfg):
    return case_of(cfg).make_plant(cfg)


def io_sizes(cfg) -> tuple[int, int]:
    """(ny, nu) of the configured plant: what a node checks a message's size against."""
    return case_of(cfg).io_sizes()


__all__ = ['make_plant', 'plant_class', 'io_sizes']
