#!/usr/bin/env python3
"""A foreign node for the fault tests: it sends the graph stray messages and calls, in its
own OS process, without the campaign key.

    stray_peer.py --out DIR --report FILE [--samples 40] [--at-sample 5]

It reads the campaign id from DIR/campaign.json (a foreign node on the domain can learn it:
every message carries it) and listens to the graph, keeping copies of the authentic
messages it hears (measurements, inputs, the models the learner pushes). Once it has been
wired to every reader for a while (discovery done both ways), it strikes twice:

- gap:  at the plant's END of the next batch P, between two batches;
- mid:  at sample `at-sample` of batch P + 1, mid-batch.

Each stray has a name (the test holds what each node must count for it); the report (JSON,
written once both strikes are out and every call is answered) lists the strays sent, the
answers of the service calls, the batches P and P + 1, and what was captured. The forgeries
are unsigned, signed with a wrong key, or for another campaign; the replays are authentic
messages (captured here) sent again where they no longer fit. The peer then stays on the
graph (a reader the plant may count) until SIGINT or SIGTERM: exit 0 if it did its job, 1
if not (the report says why).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import rclpy
import rclpy.signals
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from mlmpc_interfaces.msg import BatchEvent, ControlInput, Measurement, ModelUpdate
from mlmpc_interfaces.srv import StartBatch, UpdateModel
from mlmpc_ros import names, qos
from mlmpc_ros.auth import CampaignAuth

INTRUDER = 'intruder'


def copy(msg):
    return deserialize_message(serialize_message(msg), type(msg))


class StrayPeer(Node):
    SETTLE_S = 1.0  # wired this long before striking: the readers know this peer too

    def __init__(self, cid: str, K: int, at_sample: int):
        super().__init__('stray_peer')
        self.cid, self.K = cid, K
        self.past = self.burst = None  # batch P (its END: gap strike) and P + 1 (mid strike)
        self.at_sample = at_sample
        self.wired_since = None
        self.wiring = None
        self.struck_at = None
        self.unsigned = CampaignAuth(cid, None)                     # right id, no MAC
        self.wrong_key = CampaignAuth(cid, os.urandom(32))          # right id, wrong key
        self.intruder = CampaignAuth(INTRUDER, os.urandom(32))      # another campaign
        self.meas: dict = {}    # (batch, sample) -> authentic Measurement
        self.inputs: dict = {}  # (batch, sample) -> authentic ControlInput
        self.models: dict = {}  # batch -> authentic ModelUpdate pushed for it
        self.sent: list[dict] = []
        self.calls: list[tuple[dict, object]] = []  # (record, future)
        self.done = {'gap': False, 'mid': False}
        self.struck_wall: dict = {}  # strike -> time.time() it began
        self.error = ''
        self.pub_meas = self.create_publisher(Measurement, names.MEASUREMENT, qos.SAMPLE)
        self.pub_input = self.create_publisher(ControlInput, names.CONTROL_INPUT, qos.SAMPLE)
        self.start = self.create_client(StartBatch, names.START_BATCH)
        self.update = self.create_client(UpdateModel, names.UPDATE_MODEL)
        self.create_subscription(Measurement, names.MEASUREMENT, self.on_measurement,
                                 qos.SAMPLE)
        self.create_subscription(ControlInput, names.CONTROL_INPUT, self.on_input, qos.SAMPLE)
        self.create_subscription(ModelUpdate, names.MODEL, self.on_model, qos.EVENT)
        self.create_subscription(BatchEvent, names.BATCH_EVENT, self.on_event, qos.EVENT)
        self.create_timer(0.05, self.on_tick)

    def on_tick(self) -> None:
        why = self._ready()
        if why != self.wiring:  # the peer's log says when it was wired
            self.wiring = why
            print(f'{time.monotonic():.2f} wiring: {why or "complete"}', flush=True)
        if why:
            self.wired_since = None
        elif self.wired_since is None:
            self.wired_since = time.monotonic()

    def _settled(self) -> bool:
        return self.wired_since is not None and \
            time.monotonic() - self.wired_since >= self.SETTLE_S

    # --- listening -----------------------------------------------------------------------
    def _authentic(self, msg) -> bool:
        # only the campaign's nodes publish with its id and a MAC (this peer has no key)
        return msg.campaign == self.cid and bool(msg.mac) and not self._ours(msg)

    def _ours(self, msg) -> bool:
        return any(s.get('mac') == msg.mac for s in self.sent)

    def on_measurement(self, msg: Measurement) -> None:
        if not self._authentic(msg):
            return
        self.meas.setdefault((msg.batch, msg.sample), copy(msg))
        if self.burst is not None and (msg.batch, msg.sample) == (self.burst, self.at_sample) \
                and not self.done['mid']:
            self.strike_mid(msg)

    def on_input(self, msg: ControlInput) -> None:
        if self._authentic(msg):
            self.inputs.setdefault((msg.batch, msg.sample), copy(msg))

    def on_model(self, msg: ModelUpdate) -> None:
        if self._authentic(msg):
            self.models.setdefault(int(msg.batch), copy(msg))

    def on_event(self, ev: BatchEvent) -> None:
        # the first END after the peer settled, of a batch it heard from its sample 0
        if self._authentic(ev) and ev.event == BatchEvent.END and self.past is None \
                and self._settled() and (ev.batch, 0) in self.meas \
                and int(ev.batch) in self.models:
            self.past, self.burst = int(ev.batch), int(ev.batch) + 1
            self.strike_gap()

    # --- sending ---------------------------------------------------------------------------
    def _ready(self) -> str:
        """Why the peer cannot be sure its strays reach their readers ('' = it can)."""
        if self.pub_meas.get_subscription_count() < 2:
            return f'{names.MEASUREMENT}: {self.pub_meas.get_subscription_count()} readers'
        if self.pub_input.get_subscription_count() < 2:
            return f'{names.CONTROL_INPUT}: {self.pub_input.get_subscription_count()} readers'
        if not (self.start.service_is_ready() and self.update.service_is_ready()):
            return 'the plant or MPC service is not ready'
        return ''

    def _record(self, name: str, phase: str, kind: str, msg) -> dict:
        rec = {'name': name, 'phase': phase, 'kind': kind, 'campaign': msg.campaign,
               'mac': getattr(msg, 'mac', ''), 'batch': int(msg.batch),
               'attempt': int(msg.attempt)}
        if hasattr(msg, 'sample'):
            rec['sample'] = int(msg.sample)
        self.sent.append(rec)
        return rec

    def send_measurement(self, name, phase, msg) -> None:
        self._record(name, phase, 'measurement', msg)
        self.pub_meas.publish(msg)

    def send_input(self, name, phase, msg) -> None:
        self._record(name, phase, 'control_input', msg)
        self.pub_input.publish(msg)

    def call_start(self, name, phase, req) -> None:
        rec = self._record(name, phase, 'start_batch', req)
        self.calls.append((rec, self.start.call_async(req)))

    def call_update(self, name, phase, model) -> None:
        rec = self._record(name, phase, 'update_model', model)
        self.calls.append((rec, self.update.call_async(UpdateModel.Request(model=model))))

    def _need(self, what: dict) -> bool:
        missing = [k for k, v in what.items() if v is None]
        if missing:
            self.error = f'could not capture {missing} before striking'
        return not missing

    def _strike_begins(self, name: str) -> bool:
        """Marks strike `name` done now; False (and the error said) if the peer is not
        wired to the graph yet."""
        self.done[name] = True
        self.struck_wall[name] = time.time()
        why = self._ready()
        if why:
            self.error = f'{name}: not wired: {why}'
        return not why

    def strike_gap(self) -> None:
        """Between batch `past` and the next: starts for the next batch before the learner
        asks for it, forged samples of its first sample, a forged model."""
        if not self._strike_begins('gap'):
            return
        nxt = self.past + 1
        self.call_start('gap: unsigned start of the next batch (early)', 'gap',
                        self.unsigned.sign(StartBatch.Request(batch=nxt, attempt=1)))
        self.call_start('gap: unsigned start of batch 99', 'gap',
                        self.unsigned.sign(StartBatch.Request(batch=99, attempt=1)))
        self.call_start('gap: start of the next batch, wrong key', 'gap',
                        self.wrong_key.sign(StartBatch.Request(batch=nxt, attempt=1)))
        self.call_start('gap: start of the next batch, another campaign', 'gap',
                        self.intruder.sign(StartBatch.Request(batch=nxt, attempt=1)))
        self.send_measurement('gap: unsigned (next batch, sample 0)', 'gap',
                              self.unsigned.sign(self._forged_meas(nxt, 0, [20.0])))
        self.send_input('gap: unsigned input for (next batch, sample 0)', 'gap',
                        self.unsigned.sign(ControlInput(batch=nxt, attempt=1, sample=0,
                                                        u=[40.0], status='solved')))
        model = self.models.get(self.past)
        if self._need({'model': model}):
            forged = copy(model)
            forged.batch, forged.mac = nxt, ''
            self.call_update('gap: unsigned model for the next batch', 'gap',
                             self.unsigned.sign(forged))

    def _forged_meas(self, batch, sample, y, x=None, u_applied=(30.0,)) -> Measurement:
        x = list(y) + [0.5] if x is None else x
        return Measurement(batch=batch, attempt=1, sample=sample, t=0.2 * sample, y=list(y),
                           x=list(x), u_applied=list(u_applied) if sample else [],
                           input_status=Measurement.INPUT_FRESH if sample else
                           Measurement.INPUT_NONE)

    def strike_mid(self, heard: Measurement) -> None:
        """Mid-batch `burst`, as its sample `at_sample` is heard."""
        if not self._strike_begins('mid'):
            return
        b, k, K = self.burst, int(heard.sample), self.K
        nxt = k + 1
        past = self.past
        need = {'past meas 0': self.meas.get((past, 0)), 'past meas 5': self.meas.get((past, 5)),
                f'past meas {nxt}': self.meas.get((past, nxt)),
                f'past meas {K}': self.meas.get((past, K)),
                'past input 5': self.inputs.get((past, 5)),
                'past model': self.models.get(past), 'this model': self.models.get(b)}
        latest_input = max((s for (bb, s) in self.inputs if bb == b), default=None)
        need['this input'] = None if latest_input is None else self.inputs[(b, latest_input)]
        if not self._need(need):
            return
        nan = float('nan')
        # Measurements: forged (no MAC, a wrong key, another campaign) ...
        U, W = self.unsigned, self.wrong_key
        self.send_measurement('unsigned: NaN y at the next sample', 'mid',
                              U.sign(self._forged_meas(b, nxt, [nan], [nan, nan])))
        self.send_measurement('unsigned: empty y at the next sample', 'mid',
                              U.sign(self._forged_meas(b, nxt, [], [])))
        self.send_measurement('unsigned: 3-value y at the next sample', 'mid',
                              U.sign(self._forged_meas(b, nxt, [20.0, 21.0, 22.0])))
        self.send_measurement('unsigned: sample K', 'mid',
                              U.sign(self._forged_meas(b, K, [20.0])))
        self.send_measurement('unsigned: sample K + 5', 'mid',
                              U.sign(self._forged_meas(b, K + 5, [20.0])))
        self.send_measurement('unsigned: (next batch, sample 0)', 'mid',
                              U.sign(self._forged_meas(b + 1, 0, [20.0])))
        well_formed = copy(heard)
        well_formed.sample, well_formed.mac = nxt, ''
        self.send_measurement('unsigned: well-formed next sample', 'mid', U.sign(well_formed))
        bare = self._forged_meas(b, nxt, [20.0])  # a naive node: no campaign id, no MAC
        self.send_measurement('no campaign id, unsigned', 'mid', bare)
        self.send_measurement('wrong key: (next batch, sample 0)', 'mid',
                              W.sign(self._forged_meas(b + 1, 0, [20.0])))
        self.send_measurement('wrong key: sample K', 'mid', W.sign(self._forged_meas(b, K, [20.0])))
        self.send_measurement('wrong key: NaN y at the next sample', 'mid',
                              W.sign(self._forged_meas(b, nxt, [nan], [nan, nan])))
        self.send_measurement('another campaign: the next sample', 'mid',
                              self.intruder.sign(self._forged_meas(b, nxt, [20.0])))
        tampered = copy(heard)
        tampered.y = [v + 1.0 for v in tampered.y]  # MAC kept: it no longer matches
        self.send_measurement('tampered replay of the sample just heard', 'mid', tampered)
        # ... and authentic ones played back where they no longer fit
        self.send_measurement('replay: the sample just heard (duplicate)', 'mid', copy(heard))
        self.send_measurement('replay: past batch, sample 0', 'mid', copy(need['past meas 0']))
        self.send_measurement('replay: past batch, sample 5', 'mid', copy(need['past meas 5']))
        self.send_measurement('replay: past batch, the next sample index', 'mid',
                              copy(need[f'past meas {nxt}']))
        self.send_measurement('replay: past batch, sample K', 'mid', copy(need[f'past meas {K}']))
        # Inputs to the plant (and the learner's record)
        self.send_input('unsigned: input for the next sample', 'mid', U.sign(ControlInput(
            batch=b, attempt=1, sample=nxt, u=[60.0], status='solved')))
        self.send_input('unsigned: NaN input', 'mid', U.sign(ControlInput(
            batch=b, attempt=1, sample=nxt, u=[nan], status='solved')))
        self.send_input('unsigned: 2-value input', 'mid', U.sign(ControlInput(
            batch=b, attempt=1, sample=nxt, u=[30.0, 31.0], status='solved')))
        self.send_input('unsigned: input for sample K + 3', 'mid', U.sign(ControlInput(
            batch=b, attempt=1, sample=K + 3, u=[30.0], status='solved')))
        self.send_input('wrong key: input for the next sample', 'mid', W.sign(ControlInput(
            batch=b, attempt=1, sample=nxt, u=[60.0], status='solved')))
        self.send_input('another campaign: input for the next sample', 'mid',
                        self.intruder.sign(ControlInput(batch=b, attempt=1, sample=nxt,
                                                        u=[60.0], status='solved')))
        tampered_input = copy(need['this input'])
        tampered_input.u = [v + 5.0 for v in tampered_input.u]
        self.send_input('tampered replay of the latest input', 'mid', tampered_input)
        self.send_input('replay: past batch, input for sample 5', 'mid',
                        copy(need['past input 5']))
        self.send_input('replay: the latest input (duplicate)', 'mid',
                        copy(need['this input']))
        # Commands
        self.call_start('unsigned: start of the next batch (early)', 'mid',
                        U.sign(StartBatch.Request(batch=b + 1, attempt=1)))
        self.call_start('unsigned: start of batch 99', 'mid',
                        U.sign(StartBatch.Request(batch=99, attempt=1)))
        forged = copy(need['this model'])
        forged.batch, forged.mac = b + 1, ''
        self.call_update('unsigned: model for the next batch', 'mid', U.sign(copy(forged)))
        self.call_update('wrong key: model for the next batch', 'mid', W.sign(copy(forged)))
        broken = copy(forged)
        broken.theta_hat = [nan] * (len(broken.theta_hat) - 1)
        self.call_update('unsigned: malformed model (NaN, wrong length)', 'mid', U.sign(broken))
        self.call_update('replay: the past batch\'s model', 'mid', copy(need['past model']))
        self.call_update('replay: the running batch\'s model', 'mid', copy(need['this model']))

    ANSWER_S = 10.0  # how long the calls' answers are waited for

    def finished(self) -> bool:
        if not (all(self.done.values()) or self.error):
            return False
        if self.struck_at is None:
            self.struck_at = time.monotonic()
        return all(f.done() for _, f in self.calls) or \
            time.monotonic() - self.struck_at > self.ANSWER_S

    def report(self) -> dict:
        for rec, future in self.calls:
            res = future.result() if future.done() else None
            rec['answer'] = None if res is None else {'accepted': bool(res.accepted),
                                                      'reason': res.reason}
        return {'campaign': self.cid, 'error': self.error, 'done': self.done,
                'past': self.past, 'burst': self.burst, 'struck_wall': self.struck_wall,
                'sent': self.sent,
                'captured': {'measurements': len(self.meas), 'inputs': len(self.inputs),
                             'models': sorted(self.models)}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', required=True, help="the campaign's run folder")
    ap.add_argument('--report', required=True, help='where to write the JSON report')
    ap.add_argument('--samples', type=int, default=40, help='K, samples per batch')
    ap.add_argument('--at-sample', type=int, default=5)
    ap.add_argument('--timeout', type=float, default=120.0)
    args = ap.parse_args()
    campaign = Path(args.out) / 'campaign.json'
    deadline = time.monotonic() + args.timeout
    while not campaign.is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    cid = json.loads(campaign.read_text())['campaign_id']
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stop.append(signum))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    peer = StrayPeer(cid, args.samples, args.at_sample)
    print(f'stray peer on campaign {cid}', flush=True)
    reported = False
    try:
        while not stop and rclpy.ok():
            rclpy.spin_once(peer, timeout_sec=0.05)
            if not reported and (peer.finished() or time.monotonic() > deadline):
                if not peer.finished() and not peer.error:
                    peer.error = f'not done within {args.timeout:g} s: {peer.done}'
                write_report(args.report, peer)
                reported = True
                print(f'report written: {peer.error or "done"}', flush=True)
        if not reported:
            peer.error = peer.error or f'stopped before it was done: {peer.done}'
            write_report(args.report, peer)
    finally:
        peer.destroy_node()
        rclpy.try_shutdown()
    return 0 if not peer.error else 1


def write_report(path, peer: StrayPeer) -> None:
    tmp = Path(f'{path}.tmp')
    tmp.write_text(json.dumps(peer.report(), indent=1, default=str))
    os.replace(tmp, path)


if __name__ == '__main__':
    sys.exit(main())
