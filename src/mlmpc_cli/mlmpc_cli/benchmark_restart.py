"""Time from a node's death to its replacement being back in the loop (docs/RELIABILITY.md).

    mlmpc-benchmark-restart [--runs 5] [--nodes mpc plant learner]
                            [--param plant.input_timeout_s=1.0 ...]

For each node, `--runs` short lockstep campaigns (8 min = 40 samples per batch) through
the real launcher (with respawn, its default policy); in each, the node is sent SIGKILL
once, at the first sample >= 5 of a batch >= 3 that this process hears (a run whose kill
fell at a batch's end, as this process may hear late on a busy machine, is run again; so
is a failed one, and the failures are listed). What is timed, from the kill (wall clock,
taken just before os.kill):

- mpc:     until the plant applies a fresh input again: the measurement that reports the
           new MPC's first input as FRESH (`mpc_joined` sample + 1);
- plant:   until the batch runs again: sample 0 of the hit batch's next attempt;
- learner: the same (the plant and MPC first finish the cut attempt on their own).

Times of messages are the learner's receive times in the batch log (log_time, wall clock);
the launcher's restarts.json gives the kill -> restart part (detection + backoff), the
node's own log the moment it was up again. Prints every run and the medians; not a test.
The campaigns run on a ROS_DOMAIN_ID of their own (domain_coordinator) unless one is set.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

from .common import test_module

BATCHES = 8
MIN_BATCH, MIN_SAMPLE = 3, 5  # early in the batch: what this process hears may lag
LOG_LINE = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] \[(\w+)\]: (.*)$')


def log_times(path: Path, pattern: str) -> list[float]:
    """Wall times (the ROS log stamp) of the lines of a node log that match `pattern`."""
    out = []
    for line in path.read_text(errors='replace').splitlines():
        m = LOG_LINE.match(line)
        if m and re.search(pattern, m.group(3)):
            out.append(float(m.group(1)))
    return out


def first_measurement_ns(log: dict, pred) -> int | None:
    from mlmpc_ros import names
    for log_ns, _, msg in log['topics'][names.MEASUREMENT]['messages']:
        if pred(msg):
            return log_ns
    return None


class CampaignFailure(RuntimeError):
    pass


def one_run(node: str, out: Path, params: dict, watcher) -> dict:
    from mlmpc_learner.bag import read_batch_log
    faults = test_module('support/faults.py', 'support.faults')
    Campaign, campaign_id, summary_entries = (faults.Campaign, faults.campaign_id,
                                              faults.summary_entries)
    run = Campaign(out, '--max-restarts', '3', batches=BATCHES, params=params)
    try:
        run.wait_for_nodes()
        cid = campaign_id(out)
        heard = watcher.wait_for(lambda s: s.campaign == cid and s.batch >= MIN_BATCH
                                 and s.sample >= MIN_SAMPLE, 120, run)
        pid = run.pids()[node]
        killed_at = time.time()
        os.kill(pid, signal.SIGKILL)
        code = run.wait(300)
    finally:
        run.end()
    if code != 0:  # counted and printed: a restart that did not bring the graph back
        raise CampaignFailure(run.output.strip().splitlines()[-1])
    entries = {e['batch']: e for e in summary_entries(out)}
    hit = entries[heard.batch]
    [restart] = json.loads((out / 'logs' / 'restarts.json').read_text())
    log = read_batch_log(out / hit['log'])
    row = {'node': node, 'batch': heard.batch, 'sample': heard.sample,
           'restart_s': restart['restarted_at_wall'] - killed_at}
    up = [t for t in log_times(out / 'logs' / f'{node}.log',
                               {'mpc': r'^joined batch', 'plant': r'^plant ',
                                'learner': r'^picked up the campaign'}[node])
          if t > killed_at]
    row['up_s'] = up[0] - killed_at if up else float('nan')
    if node == 'plant':  # when the learner gave the cut attempt up
        aborted = [t for t in log_times(out / 'logs' / 'learner.log', r'attempt \d+ aborted')
                   if t > killed_at]
        row['note'] = f'learner aborted the attempt at +{aborted[0] - killed_at:.2f} s' \
            if aborted else ''
    if node == 'mpc':
        joined = [f for f in hit['faults'] if f['kind'] == 'mpc_joined']
        if not joined:
            raise AssertionError(f'the kill fell after the last sample of batch {heard.batch}')
        if joined[0]['sample'] >= hit['samples']:
            raise AssertionError(f'the new MPC joined batch {heard.batch} at its last sample')
        ns = first_measurement_ns(log, lambda m: m.sample == joined[0]['sample'] + 1)
    else:
        if hit['attempt'] < 2:
            raise AssertionError(f'the kill fell after the last sample of batch {heard.batch}')
        ns = first_measurement_ns(log, lambda m: m.sample == 0 and m.attempt == hit['attempt'])
    row['back_s'] = ns / 1e9 - killed_at
    return row


def median(rows, key) -> float:
    return statistics.median(r[key] for r in rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--nodes', nargs='+', default=['mpc', 'plant', 'learner'],
                    choices=['mpc', 'plant', 'learner'])
    ap.add_argument('--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                    help='a node parameter for every run, e.g. plant.input_timeout_s=1.0')
    ap.add_argument('--keep', metavar='DIR', help='keep the run folders here')
    args = ap.parse_args(argv)
    params: dict = {}
    for spec in args.param:
        key, _, value = spec.partition('=')
        node, _, name = key.partition('.')
        params.setdefault(node, {})[name] = value
    if 'ROS_DOMAIN_ID' not in os.environ:
        from domain_coordinator import domain_id
        ctx = domain_id()
        os.environ['ROS_DOMAIN_ID'] = str(ctx.__enter__())
    Watcher = test_module('support/faults.py', 'support.faults').Watcher
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='restart_bench_'))
    print(f'benchmark_restart: {args.runs} runs per node, {BATCHES} batches of 40 samples, '
          f'lockstep; node params {params or "(defaults)"}; ROS_DOMAIN_ID '
          f'{os.environ["ROS_DOMAIN_ID"]}; folders in {base}', flush=True)
    print(f'{"node":8} {"run":>3} {"batch":>5} {"kill->restart s":>16} {"kill->up s":>11} '
          f'{"kill->back in loop s":>21}', flush=True)
    watcher = Watcher('restart_benchmark')
    results: dict[str, list[dict]] = {}
    failures: list[tuple[str, str]] = []
    try:
        for node in args.nodes:
            rows = results.setdefault(node, [])
            for i in range(args.runs):
                for attempt in range(4):  # a run not timed (or failed) is run again
                    try:
                        row = one_run(node, base / f'{node}_{i + 1}_{attempt + 1}', params,
                                      watcher)
                        break
                    except AssertionError as exc:
                        print(f'{node:8} {i + 1:>3} not timed ({str(exc)[:120]}); again',
                              flush=True)
                    except CampaignFailure as exc:
                        failures.append((node, str(exc)))
                        print(f'{node:8} {i + 1:>3} FAILED: {exc}; again', flush=True)
                else:
                    raise RuntimeError(f'{node}: run {i + 1} could not be timed')
                rows.append(row)
                print(f'{node:8} {i + 1:>3} {row["batch"]:>5} {row["restart_s"]:>16.2f} '
                      f'{row["up_s"]:>11.2f} {row["back_s"]:>21.2f}  {row.get("note", "")}',
                      flush=True)
    finally:
        watcher.close()
    print(f'\nmedians of {args.runs} ({datetime.now().isoformat(timespec="seconds")}):')
    what = {'mpc': 'SIGKILL -> first fresh input applied by the plant',
            'plant': 'SIGKILL -> the batch running again (sample 0 of the next attempt)',
            'learner': 'SIGKILL -> the batch running again (sample 0 of the next attempt)'}
    for node, rows in results.items():
        print(f'  {node:8} {median(rows, "back_s"):6.2f} s   {what[node]}  (restart '
              f'{median(rows, "restart_s"):.2f} s, node up {median(rows, "up_s"):.2f} s)')
    for node, why in failures:
        print(f'  campaign failed after a {node} restart: {why}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
