"""The learner's BatchEvent on /learner/events, as the live and the passive learner send it."""
from __future__ import annotations

import json

from mlmpc_interfaces.msg import BatchEvent


def learner_event(node, kind: int, run, n_samples: int, detail: dict, out_dir,
                  frame_id: str = '') -> BatchEvent:
    """Signed, stamped now; out_dir names the campaign, so a launcher follows only its
    own learner."""
    detail = {**detail, 'out_dir': str(out_dir)}
    ev = BatchEvent(batch=run[0], attempt=run[1], event=kind, n_samples=n_samples,
                    detail_json=json.dumps(detail, default=float))
    ev.header.stamp = node.get_clock().now().to_msg()
    ev.header.frame_id = frame_id
    return node.auth.sign(ev)
