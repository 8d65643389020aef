"""Plants the campaign can run; `make_plant(cfg)` picks one from cfg['plant']['kind']."""
from __future__ import annotations

from .reactor import ReactorPlant


def make_plant(cfg: dict):
    kind = cfg['plant']['kind']
    if kind == 'reactor':
        return ReactorPlant(cfg)
    if kind == 'rbd':
        from .rbd.plant import RbdPlant
        return RbdPlant(cfg)
    raise ValueError(f"unknown plant kind {kind!r} (config key 'plant.kind')")


__all__ = ['make_plant', 'ReactorPlant']
