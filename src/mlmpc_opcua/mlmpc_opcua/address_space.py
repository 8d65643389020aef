"""The project's address space: one object per unit under Objects/Site, each with the
tags of mlmpc_opcua.tags. A layout is a coroutine (server, ns, unit, io) -> {tag: node};
a site's own server has a layout of its own (tests/support/other_layout_server.py)."""
from __future__ import annotations

import re
from dataclasses import dataclass

from asyncua import Server, ua
from asyncua.common.node import Node

UNECE_UNITS = 'http://www.opcfoundation.org/UA/units/un/cefact'
# UNECE common codes of the units the case studies use (OPC UA Part 8: UnitId packs the
# code's three characters)
UNECE = {'degC': ('CEL', '°C'), 'K': ('KEL', 'K'), 'kW': ('KWT', 'kW'),
         'mol/l': ('C38', 'mol/l')}


def unit_id(code: str) -> int:
    return int.from_bytes(code.encode().rjust(3, b'\0'), 'big')


@dataclass(frozen=True)
class UnitIO:
    """What the address space states about a unit's values."""
    ny: int
    nx: int
    nu: int
    y_label: str
    u_label: str
    u_range: tuple[float, float]
    timing_mode: str


def eu_information(label: str) -> ua.EUInformation:
    """EUInformation from a label like 'T [degC]'."""
    found = re.search(r'\[(.+)\]', label)
    unit = found.group(1) if found else ''
    code, shown = UNECE.get(unit, (None, unit))
    return ua.EUInformation(NamespaceUri=UNECE_UNITS, UnitId=unit_id(code) if code else -1,
                            DisplayName=ua.LocalizedText(shown),
                            Description=ua.LocalizedText(label))


async def add_engineering(var: Node, label: str, low: float, high: float) -> None:
    def nid(prop):
        return ua.NodeId(f'{var.nodeid.Identifier}.{prop}', var.nodeid.NamespaceIndex)
    await var.add_property(nid('EngineeringUnits'), ua.QualifiedName('EngineeringUnits', 0),
                           eu_information(label))
    await var.add_property(nid('EURange'), ua.QualifiedName('EURange', 0),
                           ua.Range(Low=low, High=high))


def _array(n: int) -> ua.Variant:
    return ua.Variant([0.0] * n, ua.VariantType.Double)


async def add_tags(parent: Node, ns, io: UnitIO, name_of=lambda tag: tag) -> dict[str, Node]:
    """Every tag of a unit as a child of `parent`; name_of gives each tag's browse name
    (a site's own layout names them its way). ns: a namespace index, or a callable
    tag -> node id (fixed ids)."""
    def nid(tag):
        return ns(tag) if callable(ns) else ns

    def qname(tag):
        return ua.QualifiedName(name_of(tag), parent.nodeid.NamespaceIndex)
    tags: dict[str, Node] = {}

    async def var(tag, value, vtype=None, writable=False):
        node = await parent.add_variable(nid(tag), qname(tag), value, vtype)
        if writable:
            await node.set_writable()
        tags[tag] = node
        return node

    pv = await var('PV', _array(io.ny))
    await add_engineering(pv, io.y_label, -1e3, 1e3)
    await var('States', _array(io.nx))
    await var('SampleIndex', ua.Variant(0, ua.VariantType.UInt32))
    mv = await var('MV_Request', _array(io.nu), writable=True)
    await add_engineering(mv, io.u_label, *io.u_range)
    applied = await var('MV_Applied', _array(io.nu))
    await add_engineering(applied, io.u_label, *io.u_range)
    await var('InputStatus', 'none', ua.VariantType.String)
    await var('Batch', ua.Variant(0, ua.VariantType.UInt32))
    await var('Attempt', ua.Variant(0, ua.VariantType.UInt32))
    await var('TimingMode', io.timing_mode, ua.VariantType.String)
    await var('PhaseState', 'IDLE', ua.VariantType.String)
    await var('BatchEvent', '', ua.VariantType.String)
    await var('RefusedRequests', ua.Variant(0, ua.VariantType.UInt32))
    tags['StartBatch'] = await parent.add_method(
        nid('StartBatch'), qname('StartBatch'), None,
        [ua.VariantType.UInt32, ua.VariantType.UInt32, ua.VariantType.String],
        [ua.VariantType.Boolean, ua.VariantType.String, ua.VariantType.UInt32,
         ua.VariantType.Double])
    tags['Unit'] = parent
    return tags


async def add_phase_methods(unit: Node) -> dict[str, Node]:
    """The unit's phase methods (tags.PHASE_METHODS) on its object, in its namespace, node
    ids '<the unit's id>.<method>': what the server adds where a layout gave none."""
    from mlmpc_opcua.tags import PHASE_METHODS
    S = ua.VariantType.String
    ns = unit.nodeid.NamespaceIndex
    return {name: await unit.add_method(ua.NodeId(f'{unit.nodeid.Identifier}.{name}', ns),
                                        ua.QualifiedName(name, ns), None, [S], [S, S, S])
            for name in PHASE_METHODS}


async def project_layout(server: Server, ns: int, unit: int, io: UnitIO) -> dict[str, Node]:
    """Objects/Site/Unit_NN/<tag>, string node ids 'Site.Unit_NN.<tag>'."""
    from mlmpc_opcua.tags import SITE, unit_name
    try:
        site = await server.nodes.objects.get_child(f'{ns}:{SITE}')
    except ua.UaStatusCodeError:  # the first unit makes the folder
        site = await server.nodes.objects.add_folder(ua.NodeId(SITE, ns),
                                                     ua.QualifiedName(SITE, ns))
    name = unit_name(unit)
    obj = await site.add_object(ua.NodeId(f'{SITE}.{name}', ns), ua.QualifiedName(name, ns))
    return await add_tags(obj, lambda tag: ua.NodeId(f'{SITE}.{name}.{tag}', ns), io)
