"""One unit on the plant server: its stepper (the plant and the input rule) wired to its
tags. Every sample is written as one set of values sharing a SourceTimestamp (the sample
time, strictly increasing per unit), PV last; an MV_Request names its sample by that
timestamp. Lockstep: sample k+1 follows the request for k (or the safe input after
input_timeout_s); real time: a wall tick every dt / rate_factor."""
from __future__ import annotations

import asyncio
import datetime as dt
import json
import logging
import time

from asyncua import Server, ua

from mlmpc_opcua.stepping import INPUT_STATUS_NAMES, Refused, Sample, UnitStepper

log = logging.getLogger('mlmpc_opcua.unit')
EPOCH = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)  # lockstep sample time origin
RECENT = 64  # sample stamps remembered, to name a passed sample


def _dv(value, vtype, stamp) -> ua.DataValue:
    return ua.DataValue(ua.Variant(value, vtype), SourceTimestamp=stamp,
                        ServerTimestamp=dt.datetime.now(dt.timezone.utc))


class UnitRuntime:
    def __init__(self, server: Server, stepper: UnitStepper, tags: dict, timing: str,
                 rate_factor: float, input_timeout_s: float):
        self.server, self.stepper, self.tags = server, stepper, tags
        self.timing, self.rate_factor, self.input_timeout_s = timing, rate_factor, \
            input_timeout_s
        self.seq = 0
        self.last_stamp = EPOCH
        self.stamps: dict = {}  # SourceTimestamp -> (batch, attempt, k) of recent samples
        self.current = None  # stamp of the sample now waiting for its input
        self.refused = 0
        self.got_input = asyncio.Event()
        self.task: asyncio.Task | None = None
        server.link_method(tags['StartBatch'], self.on_start_batch)

    async def stamp_initial_values(self, tags) -> None:
        """The values a unit begins with carry EPOCH, before any sample's timestamp, so
        no reader takes them for a sample newer than the ones to come."""
        for tag in tags:
            node = self.tags[tag]
            dv = await node.read_data_value()
            await self.server.write_attribute_value(node.nodeid, ua.DataValue(
                dv.Value, SourceTimestamp=EPOCH, ServerTimestamp=EPOCH))

    # --- time ---------------------------------------------------------------------------
    def _next_stamp(self) -> dt.datetime:
        self.seq += 1
        if self.timing == 'lockstep':
            stamp = EPOCH + dt.timedelta(seconds=self.seq * self.stepper.dt * 60.0)
        else:
            stamp = max(dt.datetime.now(dt.timezone.utc),
                        self.last_stamp + dt.timedelta(microseconds=1))
        self.last_stamp = stamp
        return stamp

    async def _write(self, tag: str, value, vtype, stamp) -> None:
        await self.server.write_attribute_value(self.tags[tag].nodeid, _dv(value, vtype, stamp))

    # --- what the unit publishes ----------------------------------------------------------
    async def _publish(self, s: Sample, event: tuple | None = None) -> None:
        """The sample's values, PV last; an event (kind, detail) of this sample first."""
        stamp = self._next_stamp()
        D, U32, S = ua.VariantType.Double, ua.VariantType.UInt32, ua.VariantType.String
        if event is not None and event[0] == 'START':
            await self._event(*event, stamp)
        await self._write('States', [float(v) for v in s.x], D, stamp)
        await self._write('SampleIndex', s.k, U32, stamp)
        await self._write('MV_Applied', [] if s.u_applied is None
                          else [float(v) for v in s.u_applied], D, stamp)
        await self._write('InputStatus', INPUT_STATUS_NAMES[s.input_status], S, stamp)
        await self._write('Batch', s.batch, U32, stamp)
        await self._write('Attempt', s.attempt, U32, stamp)
        self.stamps[stamp] = (s.batch, s.attempt, s.k)
        if len(self.stamps) > RECENT:
            self.stamps.pop(next(iter(self.stamps)))
        self.current = stamp
        self.stepper.published_at = time.perf_counter()
        await self._write('PV', [float(v) for v in s.y], D, stamp)
        if event is not None and event[0] == 'END':
            await self._event(*event, stamp)

    async def _event(self, kind: str, detail: dict, stamp) -> None:
        st = self.stepper
        await self._write('BatchEvent', json.dumps({'event': kind, 'batch': st.batch,
                                                    'attempt': st.attempt,
                                                    'missed': st.missed if kind == 'END'
                                                    else 0, 'detail': detail}),
                          ua.VariantType.String, stamp)
        phase = {'START': 'RUNNING', 'END': 'COMPLETE', 'ABORTED': 'ABORTED'}[kind]
        await self._write('PhaseState', phase, ua.VariantType.String, stamp)

    # --- commands -----------------------------------------------------------------------
    async def on_start_batch(self, _parent, batch, attempt, scenario_json):
        st = self.stepper
        try:
            scenario = json.loads(scenario_json.Value) if scenario_json.Value else {}
            first, detail = st.start(batch.Value, attempt.Value, scenario)
        except (Refused, ValueError) as exc:
            reason = str(exc)
            log.warning('unit %s: start of batch %s attempt %s refused: %s',
                        self.tags['Unit'].nodeid, batch.Value, attempt.Value, reason)
            return self._start_answer(False, reason)
        self.got_input.clear()
        await self._publish(first, ('START', detail))
        self.task = asyncio.create_task(self._run())
        return self._start_answer(True, '')

    def _start_answer(self, accepted: bool, reason: str) -> list[ua.Variant]:
        return [ua.Variant(accepted, ua.VariantType.Boolean),
                ua.Variant(reason, ua.VariantType.String),
                ua.Variant(self.stepper.K, ua.VariantType.UInt32),
                ua.Variant(self.stepper.dt, ua.VariantType.Double)]

    def request(self, dv: ua.DataValue) -> ua.StatusCode | None:
        """An MV_Request write (the role is checked before): None takes it, else the
        status code it is refused with."""
        named = self.stamps.get(dv.SourceTimestamp)
        st = self.stepper
        try:
            if named is None or named[:2] != (st.batch, st.attempt):
                raise Refused('BadInvalidTimestamp', 'SourceTimestamp names no sample of '
                              'the running batch')
            st.request(named[2], dv.Value.Value if dv.Value is not None else None)
        except Refused as exc:
            self.refused += 1
            asyncio.ensure_future(self._write('RefusedRequests', self.refused,
                                              ua.VariantType.UInt32, dv.SourceTimestamp))
            return ua.StatusCode(getattr(ua.StatusCodes, exc.code))
        self.got_input.set()
        return None

    # --- stepping -------------------------------------------------------------------------
    async def _run(self) -> None:
        st = self.stepper
        period = st.dt * 60.0 / self.rate_factor
        tick = time.monotonic()
        while st.running:
            if self.timing == 'lockstep':
                try:
                    await asyncio.wait_for(self.got_input.wait(), self.input_timeout_s)
                except asyncio.TimeoutError:
                    log.warning('batch %d sample %d: no input within %.1f s; safe input',
                                st.batch, st.k, self.input_timeout_s)
            else:
                tick += period
                await asyncio.sleep(max(0.0, tick - time.monotonic()))
            self.got_input.clear()
            s = st.advance()
            await self._publish(s, None if st.running else ('END', st.end_detail()))

    async def abort(self, reason: str) -> None:
        """Stop a running batch with the safe input (the server is stopping)."""
        if self.stepper.running:
            detail = self.stepper.abort(reason)
            await self._event('ABORTED', detail, self._next_stamp())
