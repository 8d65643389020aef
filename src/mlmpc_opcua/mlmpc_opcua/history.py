"""The server's history of its units' sample tags, kept by the units' own record: each
value a unit writes to a historized tag is stored as it is written, where its value or
status differs from the tag's last one, the newest `count` per tag. HistoryRead (raw)
answers from that store.

This is what asyncua's historize_node_data_change keeps (a server-side subscription with
the StatusValue trigger), without that subscription: its monitored item on every tag
would make every write copy the value once more and notify once more."""
from __future__ import annotations

from asyncua import Server, ua
from asyncua.common.node import Node
from asyncua.server.history import HistoryDict, HistoryStorageInterface


class TagHistory:
    def __init__(self, storage: HistoryStorageInterface | None = None):
        self.storage = storage if storage is not None else HistoryDict()
        self.last: dict[ua.NodeId, ua.DataValue | None] = {}  # historized -> last kept

    def attach(self, server: Server) -> None:
        """HistoryRead on `server` reads this history (asyncua's documented way to give
        a server its history storage)."""
        server.iserver.history_manager.set_storage(self.storage)

    async def historize(self, nodes: list[Node], count: int) -> None:
        """The nodes' values kept from now on, the newest `count` each; the nodes say so
        (Historizing, the HistoryRead access bit) as asyncua's own historizing does."""
        for node in nodes:
            await node.write_attribute(ua.AttributeIds.Historizing, ua.DataValue(True))
            for attr in (ua.AttributeIds.AccessLevel, ua.AttributeIds.UserAccessLevel):
                await node.set_attr_bit(attr, ua.AccessLevel.HistoryRead)
            await self.storage.new_historized_node(node.nodeid, None, count)
            self.last[node.nodeid] = None

    def changed(self, nodeid: ua.NodeId, dv: ua.DataValue) -> bool:
        """Whether a value written to `nodeid` goes into its history."""
        if nodeid not in self.last:
            return False
        last = self.last[nodeid]
        return last is None or last.StatusCode != dv.StatusCode or last.Value != dv.Value

    async def record(self, nodeid: ua.NodeId, dv: ua.DataValue) -> None:
        """A value just written to `nodeid`."""
        if self.changed(nodeid, dv):
            self.last[nodeid] = dv
            await self.storage.save_node_value(nodeid, dv)
