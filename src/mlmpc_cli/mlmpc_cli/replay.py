"""Re-publish batch logs onto the graph (recorded types, QoS and /clock).

    mlmpc-replay out/m1/batch_001.mcap out/m1/batch_002.mcap --rate 4
    mlmpc-replay out/m1 --fast --wait-learner 30 --remap /plant/measurement:=/replay/meas

--rate R: the recorded pace times R (log times, as rosbag2 plays); --fast: as fast as the
subscribers acknowledge, nothing dropped (reliable, keep-all, acked every --window
messages). --wait-learner S: after each log, wait up to S s for a passive learner's END of
that batch (learner_node with supervise:=false), so its estimate is done before the next.
Logic: mlmpc_learner.replay.
"""
import argparse
import sys
import tempfile
import time

import rclpy
from rclpy.node import Node

from mlmpc_interfaces.msg import BatchEvent
from mlmpc_learner.bag import BatchLogError
from mlmpc_learner.log_tools import PASSIVE_FRAME, log_paths
from mlmpc_learner.replay import ReplayError, Replayer, load_messages, parse_remaps, \
    use_fast_heartbeat
from mlmpc_ros import names, qos


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('logs', nargs='+', help='batch logs (.mcap) or campaign folders')
    pace = ap.add_mutually_exclusive_group()
    pace.add_argument('--rate', type=float, default=1.0, help='pace factor (default 1.0)')
    pace.add_argument('--fast', action='store_true',
                      help='as fast as subscribers take it, nothing dropped')
    ap.add_argument('--topics', nargs='+', metavar='TOPIC', help='replay only these')
    ap.add_argument('--exclude', nargs='+', default=[], metavar='TOPIC', help='skip these')
    ap.add_argument('--remap', action='append', default=[], metavar='/FROM:=/TO')
    ap.add_argument('--subscribers', type=int, default=1, metavar='N',
                    help='wait until every replayed topic has N subscribers (0: do not wait)')
    ap.add_argument('--match-timeout', type=float, default=15.0, metavar='S')
    ap.add_argument('--window', type=int, default=8, help='--fast: messages per ack wait')
    ap.add_argument('--ack-timeout', type=float, default=10.0, metavar='S')
    ap.add_argument('--wait-learner', type=float, default=0.0, metavar='S',
                    help="after each log, wait for a passive learner's END of its batch")
    args = ap.parse_args(argv)
    if not args.fast and args.rate <= 0:
        print('replay: --rate must be > 0 (or use --fast)', file=sys.stderr)
        return 2
    paths = log_paths(args.logs, finished_only=True)
    try:
        remap = parse_remaps(args.remap)
        plan, files = load_messages(paths, args.topics, args.exclude, remap)
    except (BatchLogError, ReplayError) as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 1
    tmpdir = tempfile.TemporaryDirectory(prefix='mlmpc_replay_')
    use_fast_heartbeat(tmpdir.name)
    rclpy.init()
    node = Node('log_replay')
    ends = set()

    def on_event(ev):
        if ev.header.frame_id == PASSIVE_FRAME and ev.event == BatchEvent.END:
            ends.add(int(ev.batch))
    if args.wait_learner > 0:
        node.create_subscription(BatchEvent, names.LEARNER_EVENT, on_event, qos.EVENT)

    def spin(dt):
        rclpy.spin_once(node, timeout_sec=dt)
    try:
        player = Replayer(node, plan, fast=args.fast, window=args.window,
                          ack_timeout_s=args.ack_timeout)
        if args.subscribers > 0:
            short = player.wait_for_subscribers(args.subscribers, args.match_timeout, spin)
            if short:
                msg = (f'fewer than {args.subscribers} subscriber(s) after '
                       f'{args.match_timeout:.0f} s on: {", ".join(short)} (select topics '
                       'with --topics, or --subscribers 0)')
                if args.fast:
                    raise ReplayError(msg)
                print(f'replay: warning: {msg}', file=sys.stderr)
        total, t_start = 0, time.monotonic()
        clock0 = None
        for path, messages in files:
            if messages and clock0 is None:
                clock0 = (messages[0][0], time.monotonic())
            res = player.play(messages, None if args.fast else args.rate, clock0)
            total += res['messages']
            print(f'{path.name}: {res["messages"]} messages in {res["wall_s"]:.2f} s', flush=True)
            if args.wait_learner > 0:
                batch, waited = _batch_of_messages(path), time.monotonic()
                deadline = waited + args.wait_learner
                while batch not in ends and time.monotonic() < deadline:
                    spin(0.02)
                if batch not in ends:
                    raise ReplayError(f'no passive learner END for batch {batch} within '
                                      f'{args.wait_learner:.0f} s')
                if clock0 is not None:   # the wait is not part of the recorded pace
                    clock0 = (clock0[0], clock0[1] + time.monotonic() - waited)
        wall = time.monotonic() - t_start
        print(f'replayed {total} messages of {len(files)} log(s) on {len(plan)} topic(s) in '
              f'{wall:.2f} s ({total / wall if wall > 0 else 0:.0f} msg/s)')
        return 0
    except ReplayError as exc:
        print(f'replay: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('replay: interrupted', file=sys.stderr)
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        tmpdir.cleanup()


def _batch_of_messages(path):
    from mlmpc_learner.bag import read_batch_log
    from mlmpc_learner.log_tools import log_batch
    return log_batch(read_batch_log(path), path)


if __name__ == '__main__':
    sys.exit(main())
