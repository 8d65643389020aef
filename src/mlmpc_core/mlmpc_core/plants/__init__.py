"""Plants the campaign can run; `make_plant(cfg)` picks one from cfg['plant']['kind']."""
from __future__ import annotations

from .reactor import ReactorPlant


def plant_class(cfg: dict):
    kind = cfg['plant']['kind']
    if kind == 'reactor':
        return ReactorPlant
    if kind == 'rbd':
        from .rbd.plant import RbdPlant
        return RbdPlant
    raise ValueError(f"unknown plant kind {kind!r} (config key 'plant.kind')")


def make_plant(cfg: dict):
    return plant_class(cfg)(cfg)


def io_sizes(cfg: dict) -> tuple[int, int]:
    """(ny, nu) of the configured plant: what a node checks a message's size against."""
    cls = plant_class(cfg)
    return int(cls.ny), int(cls.nu)


__all__ = ['make_plant', 'plant_class', 'io_sizes', 'ReactorPlant']
