"""A plant server with a layout of its own, as a site's DCS would have: Objects/Plant/
Reactor<N>, its own tag names and numeric node ids (1000 * unit + the tag's number) in its
own namespace. The gateway reaches it only through a tag map (`tag_map`)."""
from __future__ import annotations

import sys

from asyncua import ua

from mlmpc_opcua.address_space import add_tags
from mlmpc_opcua.server import main

NAMESPACE = 'urn:example:site-dcs'
# project tag -> (this site's browse name, number)
NAMES = {'Unit': ('Reactor', 0), 'PV': ('TT_101_PV', 1), 'States': ('AI_STATE', 2),
         'SampleIndex': ('SEQ_K', 3), 'MV_Request': ('TIC_101_SP_REQ', 4),
         'MV_Applied': ('TIC_101_SP_OUT', 5), 'InputStatus': ('SP_QUALITY', 6),
         'Batch': ('BATCH_NO', 7), 'Attempt': ('BATCH_RUN', 8), 'TimingMode': ('MODE', 9),
         'PhaseState': ('PHASE', 10), 'BatchEvent': ('BATCH_MSG', 11),
         'RefusedRequests': ('SP_REFUSED', 12), 'StartBatch': ('START', 13)}


def node_number(unit: int, tag: str) -> int:
    return 1000 * unit + NAMES[tag][1]


def tag_map(ns_index: int, units=(1,)) -> dict:
    return {'units': {u: {tag: f'ns={ns_index};i={node_number(u, tag)}' for tag in NAMES}
                      for u in units}}


async def layout(server, ns, unit, io):
    try:
        plant = await server.nodes.objects.get_child(f'{ns}:Plant')
    except ua.UaStatusCodeError:
        plant = await server.nodes.objects.add_folder(ua.NodeId(1, ns),
                                                      ua.QualifiedName('Plant', ns))
    obj = await plant.add_object(ua.NodeId(node_number(unit, 'Unit'), ns),
                                 ua.QualifiedName(f'Reactor{unit}', ns))
    return await add_tags(obj, lambda tag: ua.NodeId(node_number(unit, tag), ns), io,
                          name_of=lambda tag: NAMES[tag][0])


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:] + ['--namespace', NAMESPACE], layout=layout))
