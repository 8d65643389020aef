"""One unit on the plant server: its stepper (the plant and the input rule) wired to its
tags. Every sample is written as one set of values sharing a SourceTimestamp (the sample
time, strictly increasing per unit), PV last; an MV_Request names its sample by that
timestamp. Lockstep: sample k+1 follows the request for k (or the safe input after
input_timeout_s; while an operator holds the unit, every held_sample_s); real time: a wall
tick every dt / rate_factor.

The unit's phase commands are methods on its object (tags.PHASE_METHODS, StartBatch for
START): each answers with a status code, Good or why not (BadInvalidState: the state does
not allow it), and as outputs the state before and after and the reason. Every change of
the state is a PHASE event and rewrites PhaseState with the current sample's timestamp."""
from __future__ import annotations

import asyncio
import datetime as dt
import json
import logging
import time

from asyncua import Server, ua

from mlmpc_opcua.history import TagHistory
from mlmpc_opcua.stepping import INPUT_STATUS_NAMES, Refused, Sample, UnitStepper
from mlmpc_opcua.tags import PHASE_METHODS

log = logging.getLogger('mlmpc_opcua.unit')
EPOCH = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)  # lockstep sample time origin
RECENT = 64  # sample stamps remembered, to name a passed sample


def _strings(*values) -> list[ua.Variant]:
    return [ua.Variant(str(v), ua.VariantType.String) for v in values]


def _result(code: str, outputs: list[ua.Variant]) -> ua.CallMethodResult:
    return ua.CallMethodResult(StatusCode=ua.StatusCode(getattr(ua.StatusCodes, code)),
                               OutputArguments=outputs)


class Written(ua.DataValue):
    """A value the unit wrote, never changed after: so its copy is itself. asyncua
    deep-copies a written value for each monitored item of the node (against a writer
    that changes it later), most of a write's cost."""
    __slots__ = ()

    def __deepcopy__(self, memo):
        return self


def _dv(value, vtype, stamp) -> Written:
    return Written(ua.Variant(value, vtype), SourceTimestamp=stamp,
                   ServerTimestamp=dt.datetime.now(dt.timezone.utc))


class UnitRuntime:
    def __init__(self, server: Server, stepper: UnitStepper, tags: dict, timing: str,
                 rate_factor: float, input_timeout_s: float, held_sample_s: float = 0.5,
                 history: TagHistory | None = None):
        self.server, self.stepper, self.tags = server, stepper, tags
        self.history = history if history is not None else TagHistory()
        self.timing, self.rate_factor, self.input_timeout_s = timing, rate_factor, \
            input_timeout_s
        self.held_sample_s = held_sample_s
        self.seq = 0
        self.last_stamp = EPOCH
        self.stamps: dict = {}  # SourceTimestamp -> (batch, attempt, k) of recent samples
        self.current = None  # stamp of the sample now waiting for its input
        self.refused = 0
        self.got_input = asyncio.Event()
        self.task: asyncio.Task | None = None
        server.link_method(tags['StartBatch'], self.on_start_batch)
        for name, cmd in PHASE_METHODS.items():
            if name in tags:
                server.link_method(tags[name], self._command_method(cmd))

    async def stamp_initial_values(self, tags) -> None:
        """The values a unit begins with carry EPOCH, before any sample's timestamp, so
        no reader takes them for a sample newer than the ones to come."""
        for tag in tags:
            dv = await self.tags[tag].read_data_value()
            await self._write_value(tag, Written(dv.Value, SourceTimestamp=EPOCH,
                                                 ServerTimestamp=EPOCH))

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
        await self._write_value(tag, _dv(value, vtype, stamp))

    async def _write_value(self, tag: str, dv: Written) -> None:
        nodeid = self.tags[tag].nodeid
        await self.server.write_attribute_value(nodeid, dv)
        await self.history.record(nodeid, dv)

    # --- what the unit publishes ----------------------------------------------------------
    async def _publish(self, s: Sample, event: tuple | None = None) -> None:
        """The sample's values, PV last; an event (kind, detail) of this sample first."""
        stamp = self._next_stamp()
        D, U32, S = ua.VariantType.Double, ua.VariantType.UInt32, ua.VariantType.String
        await self._phase_events(stamp)
        if event is not None and event[0] == 'START':
            await self._event(*event, stamp)
        await self._write('States', [float(v) for v in s.x], D, stamp)
        await self._write('SampleIndex', s.k, U32, stamp)
        await self._write('MV_Applied', [] if s.u_applied is None
                          else [float(v) for v in s.u_applied], D, stamp)
        await self._write('InputStatus', INPUT_STATUS_NAMES[s.input_status], S, stamp)
        await self._write('Batch', s.batch, U32, stamp)
        await self._write('Attempt', s.attempt, U32, stamp)
        await self._write('PhaseState', self.stepper.phase.state.value, S, stamp)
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

    async def _phase_events(self, stamp) -> None:
        """A PHASE event per change the stepper made since the last."""
        for change in self.stepper.take_changes():
            await self._event('PHASE', change.to_json(), stamp)

    # --- commands -----------------------------------------------------------------------
    async def on_start_batch(self, _parent, batch, attempt, scenario_json):
        st = self.stepper
        try:
            try:
                scenario = json.loads(scenario_json.Value) if scenario_json.Value else {}
            except ValueError as exc:
                raise Refused('BadInvalidArgument', f'scenario_json: {exc}') from None
            first, detail = st.start(batch.Value, attempt.Value, scenario)
        except Refused as exc:
            log.warning('unit %s: start of batch %s attempt %s refused: %s',
                        self.tags['Unit'].nodeid, batch.Value, attempt.Value, exc)
            return _result(exc.code, self._start_answer(False, str(exc)))
        self.got_input.clear()
        await self._publish(first, ('START', detail))
        self.task = asyncio.create_task(self._run())
        return _result('Good', self._start_answer(True, ''))

    def _start_answer(self, accepted: bool, reason: str) -> list[ua.Variant]:
        return [ua.Variant(accepted, ua.VariantType.Boolean),
                ua.Variant(reason, ua.VariantType.String),
                ua.Variant(self.stepper.K, ua.VariantType.UInt32),
                ua.Variant(self.stepper.dt, ua.VariantType.Double)]

    def _command_method(self, cmd):
        async def method(_parent, who=None):
            return await self.on_command(cmd, (who.Value if who is not None else '') or '?')
        return method

    async def on_command(self, cmd, who: str) -> ua.CallMethodResult:
        """A phase command (the role is checked before): Good, or the status code of the
        refusal; outputs (state_before, state, reason)."""
        st = self.stepper
        before = st.phase.state.value
        try:
            cut = st.command(cmd, str(who))
        except Refused as exc:
            return _result(exc.code, _strings(before, before, exc))
        log.warning('unit %s: %s by %s at batch %d sample %d: %s -> %s',
                    self.tags['Unit'].nodeid, cmd.value, who, st.batch, st.k, before,
                    st.phase.state.value)
        stamp = self.current or EPOCH
        await self._phase_events(stamp)
        await self._write('PhaseState', st.phase.state.value, ua.VariantType.String, stamp)
        if cut is not None:
            await self._event(*cut, stamp)
        self.got_input.set()  # the stepping loop waits no more for an input
        return _result('Good', _strings(before, st.phase.state.value, ''))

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
        run = (st.batch, st.attempt)
        while st.running:
            if self.timing == 'lockstep':
                await self._input_or_timeout()
            else:
                tick += period
                await asyncio.sleep(max(0.0, tick - time.monotonic()))
            self.got_input.clear()
            if not st.running or (st.batch, st.attempt) != run:  # stopped or aborted
                return
            s = st.advance()
            await self._publish(s, None if st.running else ('END', st.end_detail()))

    async def _input_or_timeout(self) -> None:
        """Lockstep: until sample k's input came or input_timeout_s passed; while an
        operator holds the unit, held_sample_s (the plant paces the held samples)."""
        st = self.stepper
        if not st.held_by_operator:
            try:
                await asyncio.wait_for(self.got_input.wait(), self.input_timeout_s)
            except asyncio.TimeoutError:
                log.warning('batch %d sample %d: no input within %.1f s; safe input',
                            st.batch, st.k, self.input_timeout_s)
        if st.held_by_operator:
            await asyncio.sleep(self.held_sample_s)

    async def abort(self, reason: str) -> None:
        """Stop a running batch with the safe input (the server is stopping)."""
        cut = self.stepper.abort('plant server', reason)
        if cut is not None:
            stamp = self._next_stamp()
            await self._phase_events(stamp)
            await self._event(*cut, stamp)
