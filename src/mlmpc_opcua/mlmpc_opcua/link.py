"""The gateway's OPC UA session (no ROS): connect, subscribe to a unit's sample tags by
data change, write MV_Request, call the unit's methods (StartBatch, the phase commands;
an operator's on a session of the operator's login), and reconnect by itself when the
server is gone. Runs on an asyncio loop of its own thread; `on_notification(tag, value, stamp)`
is called there, in arrival order."""
from __future__ import annotations

import asyncio
import logging
import threading
import time
from pathlib import Path

from asyncua import ua

from mlmpc_opcua.client import Credentials, connect, failure_line, resolve, status_name
from mlmpc_opcua.tags import HISTORIZED, JOINED

log = logging.getLogger('mlmpc_opcua.link')
WATCH_S = 0.5  # how often the session is checked (a read of the server's state)
PUBLISH_MS = 1  # the subscription's publishing interval (ms): what a sample may wait
QUEUE = 64  # notifications a monitored item keeps between publishes


def monitored_item(node, handle: int, mfilter) -> ua.MonitoredItemCreateRequest:
    """A data-change item of the node's Value with a filter (Subscription's
    subscribe_data_change takes none)."""
    return ua.MonitoredItemCreateRequest(
        ItemToMonitor=ua.ReadValueId(NodeId=node.nodeid, AttributeId=ua.AttributeIds.Value),
        MonitoringMode=ua.MonitoringMode.Reporting,
        RequestedParameters=ua.MonitoringParameters(
            ClientHandle=handle, SamplingInterval=0.0, QueueSize=QUEUE, DiscardOldest=True,
            Filter=mfilter))


class Link:
    def __init__(self, endpoint: str, cred: Credentials, unit: int, map_file: Path | None,
                 on_notification, timeout_s: float, on_new_server=lambda: None,
                 last_stamp=lambda: None):
        """on_new_server(): the server was started again since the last session (its
        samples' timestamps begin afresh); called before its first notification.
        last_stamp(): the SourceTimestamp of the last sample taken; after a reconnect to
        the same server, what it wrote since comes from its history first."""
        self.endpoint, self.cred, self.unit, self.map_file = endpoint, cred, unit, map_file
        self.on_notification, self.timeout_s = on_notification, timeout_s
        self.on_new_server, self.last_stamp = on_new_server, last_stamp
        self.held_back = None  # notifications of a new session while its gap is read
        self.server_started = None  # the server's StartTime, as of the last session
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True,
                                       name='opcua-link')
        self.client = None
        self.tags: dict = {}
        self.tag_of: dict = {}
        self.connected = False
        self.reconnects = 0
        self.rtt_ms = float('nan')  # the last check's round trip
        self.last_error = ''
        self._watch = None

    # --- called from other threads -----------------------------------------------------
    def start(self) -> None:
        """Connect once (raises a RuntimeError with the one-line reason), then keep the
        session up from the loop's thread."""
        self.thread.start()
        try:
            self._run(self._connect(), self.timeout_s + 2.0)
        except Exception as exc:  # noqa: BLE001  (its status code is the message)
            self.stop()
            raise RuntimeError(failure_line(self.endpoint, exc)) from None
        self._watch = asyncio.run_coroutine_threadsafe(self._keep_up(), self.loop)

    def stop(self) -> None:
        if self._watch is not None:
            self._watch.cancel()
        if self.thread.is_alive():
            try:
                self._run(self._disconnect(), 2.0)
            except Exception:  # noqa: BLE001  (the server may be gone)
                pass
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(timeout=2.0)

    def _run(self, coro, timeout: float):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def write_request(self, stamp, u, done) -> None:
        """Write MV_Request for the sample of `stamp`; done(status code name, rtt_ms)."""
        asyncio.run_coroutine_threadsafe(self._write(stamp, u, done), self.loop)

    def call(self, method: str, args: list, timeout: float, login: Credentials | None = None):
        """(status code name, outputs) of the unit's method `method` (a tag), on this
        session, or with `login` on a session of its own for this call."""
        return self._run(self._call(method, args, login), timeout)

    # --- on the loop ---------------------------------------------------------------------
    async def _connect(self) -> None:
        self.client = await connect(self.endpoint, self.cred, self.timeout_s)
        try:
            self.tags = await resolve(self.client, self.unit, self.map_file)
            self.tag_of = {node.nodeid: tag for tag, node in self.tags.items()}
            started = await self.client.get_node(
                ua.NodeId(ua.ObjectIds.Server_ServerStatus_StartTime)).read_value()
            same_server = started == self.server_started
            if self.server_started is not None and not same_server:
                self.on_new_server()
            self.server_started = started
            since = self.last_stamp() if same_server else None
            self.held_back = [] if since is not None else None
            sub = await self.client.create_subscription(PUBLISH_MS, self)
            # every write makes a notification: the timestamp changes even where the
            # value does not (a held input)
            flt = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
            items = [monitored_item(self.tags[t], handle, flt)
                     for handle, t in enumerate(HISTORIZED, 1)]
            for created in await sub.create_monitored_items(items):
                if isinstance(created, ua.StatusCode):
                    created.check()
            if since is not None:
                await self._read_gap(since)
        except BaseException:
            await self._disconnect()
            raise
        finally:
            held, self.held_back = self.held_back or [], None
        for item in held:
            self.on_notification(*item)
        self.connected = True

    async def _read_gap(self, since) -> None:
        """The samples and events the server wrote since `since` (while the connection
        was down: held samples, as the plant applied them), from its history. A tag's
        history holds a value only where it changed, so each sample takes every tag's
        latest value at or before its timestamp."""
        history = {}
        for tag in HISTORIZED:
            values = [(dv.SourceTimestamp, dv.Value.Value)
                      for dv in await self.tags[tag].read_raw_history()
                      if dv.SourceTimestamp is not None]
            history[tag] = sorted(values, key=lambda item: item[0])
        gap = [stamp for stamp, _ in history['PV'] if stamp > since]
        for stamp, value in history['BatchEvent']:
            if stamp > since:
                self.on_notification('BatchEvent', value, stamp)
        for stamp in gap:
            for tag in JOINED:
                earlier = [value for t, value in history[tag] if t <= stamp]
                if earlier:
                    self.on_notification(tag, earlier[-1], stamp)
        log.warning('reconnected: %d samples written meanwhile read from the history',
                    len(gap))

    def datachange_notification(self, node, value, data) -> None:
        tag = self.tag_of.get(node.nodeid)
        if tag is None:
            return
        item = (tag, value, data.monitored_item.Value.SourceTimestamp)
        if self.held_back is not None:
            self.held_back.append(item)
        else:
            self.on_notification(*item)

    def status_change_notification(self, status) -> None:
        log.warning('subscription status: %s', status)

    async def _disconnect(self) -> None:
        self.connected = False
        if self.client is not None:
            try:
                await asyncio.wait_for(self.client.disconnect(), 2.0)
            except Exception:  # noqa: BLE001
                pass
            self.client = None

    async def _keep_up(self) -> None:
        state = ua.NodeId(ua.ObjectIds.Server_ServerStatus_State)
        while True:
            await asyncio.sleep(WATCH_S)
            try:
                t0 = time.perf_counter()
                await asyncio.wait_for(self.client.get_node(state).read_value(), 1.0)
                self.rtt_ms = (time.perf_counter() - t0) * 1e3
                continue
            except Exception as exc:  # noqa: BLE001
                self.last_error = failure_line(self.endpoint, exc)
                log.warning('lost the plant server: %s', self.last_error)
            await self._disconnect()
            while not self.connected:
                try:
                    await self._connect()
                    self.reconnects += 1
                    log.warning('reconnected to %s', self.endpoint)
                except Exception as exc:  # noqa: BLE001
                    self.last_error = failure_line(self.endpoint, exc)
                    await asyncio.sleep(WATCH_S)

    async def _write(self, stamp, u, done) -> None:
        if not self.connected:
            done('BadNotConnected', float('nan'))
            return
        dv = ua.DataValue(ua.Variant([float(v) for v in u], ua.VariantType.Double),
                          SourceTimestamp=stamp)
        t0 = time.perf_counter()
        try:
            await self.tags['MV_Request'].write_value(dv)
            done('Good', (time.perf_counter() - t0) * 1e3)
        except Exception as exc:  # noqa: BLE001
            done(status_name(exc), float('nan'))

    async def _call(self, method: str, args: list, login: Credentials | None):
        if not self.connected:
            return 'BadNotConnected', []
        if method not in self.tags:
            return 'BadMethodInvalid', []
        request = ua.CallMethodRequest(ObjectId=self.tags['Unit'].nodeid,
                                       MethodId=self.tags[method].nodeid, InputArguments=args)
        client = None
        try:
            client = self.client if login is None else \
                await connect(self.endpoint, login, self.timeout_s)
            # the service's own call: Node.call_method raises on a Bad status code and
            # drops the outputs that say why
            [result] = await client.uaclient.call([request])
        except Exception as exc:  # noqa: BLE001  (its status code says what failed)
            return status_name(exc), []
        finally:
            if login is not None and client is not None:
                try:
                    await asyncio.wait_for(client.disconnect(), 2.0)
                except Exception:  # noqa: BLE001
                    pass
        return result.StatusCode.name, [v.Value for v in result.OutputArguments or []]
