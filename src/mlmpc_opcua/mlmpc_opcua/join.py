"""The gateway's join (no ROS): the server writes each sample as several tags sharing one
SourceTimestamp; data-change notifications come per tag, in no order across tags. This
puts them back into whole samples, in the order the server wrote them, with the batch
events where the ROS plant publishes them (START before sample 0, END after sample K).
`tags`: the tags a whole sample has (the gateway's: the measurement and the phase state)."""
from __future__ import annotations

import bisect
import json
from collections import OrderedDict

from mlmpc_opcua.tags import SAMPLE_TAGS

KEEP = 256  # stamps kept per tag: more than the notifications of one publishing interval


class SampleJoin:
    def __init__(self, tags=SAMPLE_TAGS):
        self.tags = tuple(tags)
        self.values: dict[str, OrderedDict] = {tag: OrderedDict() for tag in self.tags}
        self.pending: list = []  # PV stamps not yet emitted, in stamp order
        self.last = None  # stamp of the last sample out
        self.ends: dict = {}  # stamp -> END event waiting for its sample
        self.emitted: OrderedDict = OrderedDict()  # stamp -> (batch, attempt, k)
        self.started: set = set()  # runs whose START went out
        self.incomplete = 0  # PV values passed over: a newer sample was whole first

    def feed(self, tag: str, value, stamp) -> list[tuple[str, dict]]:
        """One notification; returns what is now complete: ('event', ev) and
        ('sample', s), in the order they go out."""
        out: list = []
        if tag == 'BatchEvent':
            if not value:
                return out
            ev = json.loads(value)
            run = (ev['batch'], ev['attempt'])
            if ev['event'] == 'START':
                self.started.add(run)
                out.append(('event', ev))
            elif ev['event'] == 'END' and stamp not in self.emitted:
                self.ends[stamp] = ev
            else:
                out.append(('event', ev))
        elif tag in self.values:
            values = self.values[tag]
            values[stamp] = value
            while len(values) > KEEP:
                values.popitem(last=False)
            # in stamp order; one already out (a new session re-sends it) never again
            if tag == 'PV' and stamp not in self.emitted and \
                    (self.last is None or stamp > self.last) and stamp not in self.pending:
                bisect.insort(self.pending, stamp)
        return out + self._flush()

    def _complete(self, stamp) -> bool:
        return all(stamp in self.values[t] for t in self.tags)

    def _flush(self) -> list:
        out = []
        while self.pending:
            stamp = self.pending[0]
            if not self._complete(stamp):
                if any(self._complete(later) for later in self.pending[1:]):
                    self.pending.pop(0)  # never whole (the values the server began with)
                    self.incomplete += 1
                    continue
                break
            s = {t: self.values[t][stamp] for t in self.tags}
            s['stamp'] = stamp
            run = (s['Batch'], s['Attempt'])
            if s['Batch'] == 0:  # the values a unit begins with: no sample
                self.pending.pop(0)
                continue
            if s['SampleIndex'] == 0 and run not in self.started:
                break  # sample 0 waits for its START
            self.pending.pop(0)
            self.last = stamp
            self.emitted[stamp] = (*run, s['SampleIndex'])
            while len(self.emitted) > KEEP:
                self.emitted.popitem(last=False)
            out.append(('sample', s))
            if stamp in self.ends:
                out.append(('event', self.ends.pop(stamp)))
        return out

    def stamp_of(self, batch: int, attempt: int, k: int):
        """The SourceTimestamp of an emitted sample (what an MV_Request names), or None."""
        for stamp, key in reversed(self.emitted.items()):
            if key == (batch, attempt, k):
                return stamp
        return None
