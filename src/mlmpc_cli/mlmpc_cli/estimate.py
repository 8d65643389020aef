"""Re-run an estimator on recorded batch logs; write theta_hat / d_hat; optionally push.

    mlmpc-estimate out/m1/batch_001.mcap out/m1/batch_002.mcap --method m2 --out m2.json
    mlmpc-estimate out/m1/batch_003.mcap --out next.npz --push

Config: config.yaml next to the logs (or --config), then --set overrides, then --method.
Each log's batch is estimated with the model it ran on, as recorded in it. The output
(.json or .npz) holds one row per log: batch (the model's), from_batch, method,
theta_hat, d_hat. --push sends the last row to a running MPC over /mpc/update_model and
prints its answer. Logic: mlmpc_learner.log_tools.
"""
import argparse
import sys

from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.methods import METHODS


def push(model, method: str, timeout_s: float) -> int:
    import rclpy
    from rclpy.node import Node
    from mlmpc_interfaces.srv import UpdateModel
    from mlmpc_ros import names
    from mlmpc_ros.convert import model_to_msg
    rclpy.init()
    node = Node('estimate_push')
    try:
        client = node.create_client(UpdateModel, names.UPDATE_MODEL)
        if not client.wait_for_service(timeout_sec=timeout_s):
            print(f'push: no {names.UPDATE_MODEL} service within {timeout_s:.0f} s '
                  '(is the MPC node running on this ROS_DOMAIN_ID?)', file=sys.stderr)
            return 1
        future = client.call_async(UpdateModel.Request(model=model_to_msg(model, method)))
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        res = future.result()
        if res is None:
            print('push: no answer from the MPC', file=sys.stderr)
            return 1
        print(f'push: model for batch {model.batch}: '
              + ('accepted' if res.accepted else f'rejected: {res.reason}')
              + f' (MPC pending batch {res.pending_batch})')
        return 0 if res.accepted else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('logs', nargs='+', help='finished batch logs (.mcap) or a campaign folder')
    ap.add_argument('--method', choices=[m for m in METHODS if m != 'nmpc'],
                    help='estimator (default: the config\'s learner.method)')
    ap.add_argument('--config', help='campaign config (default: config.yaml next to the logs)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--out', required=True, help='output file (.json or .npz)')
    ap.add_argument('--push', action='store_true', help='send the last estimate to the MPC')
    ap.add_argument('--timeout', type=float, default=10.0, help='--push: seconds to wait')
    args = ap.parse_args(argv)
    from mlmpc_learner.bag import BatchLogError, read_batch_log
    from mlmpc_learner.log_tools import (estimate_from_log, find_config, log_batch,
                                         log_paths, write_estimates)
    paths = log_paths(args.logs, finished_only=True)
    if not paths:
        print('estimate: no batch logs found', file=sys.stderr)
        return 1
    src = args.config or find_config(paths[0])
    overrides = list(args.set) + ([f'learner.method={args.method}'] if args.method else [])
    try:
        cfg = load_config(src, overrides)
        # in batch order, so a MODEL_KEPT batch can take the model of the batch before
        order = sorted(paths, key=lambda p: log_batch(read_batch_log(p), p))
        from mlmpc_core.methods import make_learner
        est = make_learner(cfg)
        rows, previous = [], None
        for path in order:
            model, batch, previous = estimate_from_log(path, cfg, est, previous)
            rows.append((model, batch, path.name))
            print(f'{path.name}: batch {batch} -> model for batch {model.batch} '
                  f'({cfg.learner.method}): theta_hat mean {model.theta_hat.mean():.6g}, '
                  f'd_hat mean {model.d_hat.mean():.6g}')
    except ConfigError as exc:
        print(f'estimate: config error: {exc}', file=sys.stderr)
        return 2
    except BatchLogError as exc:
        print(f'estimate: {exc}', file=sys.stderr)
        return 1
    except (ValueError, FloatingPointError, np_linalg_error()) as exc:
        print(f'estimate: estimator {cfg.learner.method} failed: '
              f'{type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    out = write_estimates(args.out, rows, cfg.learner.method)
    print(f'{len(rows)} estimate(s) -> {out}')
    if args.push:
        return push(rows[-1][0], cfg.learner.method, args.timeout)
    return 0


def np_linalg_error():
    import numpy as np
    return np.linalg.LinAlgError


if __name__ == '__main__':
    sys.exit(main())
