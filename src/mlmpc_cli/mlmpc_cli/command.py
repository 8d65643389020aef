"""mlmpc-command: send an ISA-88 phase command (HOLD, RESTART, STOP, ABORT, RESET) to a
unit's plant of a running campaign, signed with the campaign's key.

    mlmpc-command --out out/m1 HOLD [--unit unit_01] [--who alice]

Prints the answer (status, state before and after, reason); the exit code is 0 when the
command was accepted, 1 when refused or not answered."""
from __future__ import annotations

import argparse
import getpass
import json
import sys
import time

SETTLE_S = 1.0  # after the services are seen, before the first request

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='mlmpc-command', description=__doc__.split('\n\n')[0])
    ap.add_argument('command', help='HOLD, RESTART, STOP, ABORT or RESET')
    ap.add_argument('--out', required=True, help='the campaign folder (campaign.json, key)')
    ap.add_argument('--unit', default='', help="a fleet's unit, e.g. unit_01")
    ap.add_argument('--who', default=getpass.getuser(), help='who sends it (the record)')
    ap.add_argument('--timeout', type=float, default=5.0, help='seconds to wait for the plant, and for each answer')
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.node import Node

    from mlmpc_bringup.run_folder import load_campaign_identity
    from mlmpc_core.answers import AnswerStatus
    from mlmpc_ros.auth import CampaignAuth
    from mlmpc_ros.plant_command import PlantCommander

    ident = load_campaign_identity(args.out)
    if ident is None:
        print(f'mlmpc-command: {args.out} has no campaign.json', file=sys.stderr)
        return 2
    rclpy.init()
    node = Node('mlmpc_command')
    try:
        commander = PlantCommander(node, CampaignAuth.from_files(ident.campaign_id,
                                                                  str(ident.key_file)),
                                   args.unit)
        deadline = time.monotonic() + args.timeout
        while not commander.ready() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        # a request sent while discovery is still settling can lose its answer
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.05)

        def wait(future):
            rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
            return future.result() if future.done() else None
        res = commander.send(args.command, args.who, wait)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if res is None:
        print('mlmpc-command: no answer from the plant', file=sys.stderr)
        return 1
    print(json.dumps({'status': AnswerStatus(res.status).name,
                      'state_before': res.state_before, 'state': res.state,
                      'batch': res.batch, 'attempt': res.attempt, 'sample': res.sample,
                      'reason': res.reason}))
    return 0 if res.status == res.ACCEPTED else 1


if __name__ == '__main__':
    sys.exit(main())
