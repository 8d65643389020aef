"""The plant server's history kept by its own record (mlmpc_opcua.history): a real asyncua
server, not started (HistoryRead through its own session), no ROS."""
from __future__ import annotations

import asyncio
import copy
import datetime as dt

from asyncua import Server, ua

from mlmpc_opcua.history import TagHistory
from mlmpc_opcua.unit_runtime import EPOCH, Written


async def _written_and_read(values, count):
    server = Server()
    await server.init()
    history = TagHistory()
    history.attach(server)
    ns = await server.register_namespace('urn:mlmpc:test')
    kept = await server.nodes.objects.add_variable(ns, 'Kept', 0.0)
    other = await server.nodes.objects.add_variable(ns, 'NotKept', 0.0)
    await history.historize([kept], count)
    for i, value in enumerate(values):
        stamp = EPOCH + dt.timedelta(seconds=i)
        for node in (kept, other):
            dv = Written(ua.Variant(value, ua.VariantType.Double), SourceTimestamp=stamp,
                         ServerTimestamp=stamp)
            await server.write_attribute_value(node.nodeid, dv)
            await history.record(node.nodeid, dv)
    raw = await kept.read_raw_history()
    access = await kept.read_attribute(ua.AttributeIds.AccessLevel)
    return (raw, await kept.read_attribute(ua.AttributeIds.Historizing), access,
            history.last.get(other.nodeid, 'not historized'))


def test_a_tag_keeps_its_values_where_they_changed_the_newest_count_newest_first():
    raw, historizing, access, other = asyncio.run(
        _written_and_read([1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 4.0, 4.0], count=3))
    # a value unchanged from the last is not kept (the StatusValue trigger's rule)
    assert [(dv.Value.Value, (dv.SourceTimestamp - EPOCH).seconds) for dv in raw] == \
        [(4.0, 6), (3.0, 5), (2.0, 2)]
    assert historizing.Value.Value is True
    assert access.Value.Value & (1 << ua.AccessLevel.HistoryRead.value)
    assert other == 'not historized'


def test_a_written_value_is_its_own_copy():
    dv = Written(ua.Variant([1.0, 2.0], ua.VariantType.Double), SourceTimestamp=EPOCH)
    assert copy.deepcopy(dv) is dv
    assert copy.deepcopy(ua.DataValue(dv.Value)) is not dv
