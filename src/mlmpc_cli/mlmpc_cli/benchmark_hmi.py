"""How soon the operator screen shows a command's new state: click -> HELD, click -> RUNNING.

    mlmpc-benchmark-hmi [--cycles 10] [--rate-factor 60] [--keep DIR]

A realtime campaign with the screen and a users file (as tests/test_hmi.py starts it:
batches of 120 samples), headless chromium through selenium (Debian's chromium and
chromium-driver, scripts/test_deps.sh), an operator logged in; then `--cycles` times:
click HOLD, time until the page's phase badge says HELD; click RESTART, time until it says
RUNNING (and RESTARTING, the state the RESTART's answer shows on the way). Times are
taken in the page (performance.now() at the click, a MutationObserver
on the badge's data-phase), so the WebDriver round trip is not in them. A HOLD is clicked
only early enough in a batch (not in its last 30 samples) that the cycle ends within it.
Prints every cycle, then median, p95 and max of each with the command, the CPU model and
the load average. Needs `source scripts/env.sh`; not a test. The campaign runs on a
ROS_DOMAIN_ID of its own (domain_coordinator) unless one is set.
"""
from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .common import test_module

BATCHES = 20  # more than the cycles need: the campaign is stopped when they are done
LATE = 30  # samples before a batch's end after which no HOLD is clicked
# click a command button and note, in the page, when the badge first shows each phase
# after it, up to `target`
CLICK = """
const [command, target] = arguments;
const badge = document.getElementById('phase');
window.benchSeen = {};
const t0 = performance.now();
const obs = new MutationObserver(() => {
  const p = badge.dataset.phase;
  if (!(p in window.benchSeen)) window.benchSeen[p] = performance.now() - t0;
  if (p === target) obs.disconnect();
});
obs.observe(badge, {attributes: true, attributeFilter: ['data-phase']});
document.getElementById('cmd-' + command).click();
"""
TREND = ('const d = document.getElementById("trend");'
         'return [Number(d.dataset.batch), d.data ? d.data[0].x.length : 0];')


def cpu_model() -> str:
    out = subprocess.run(['lscpu'], capture_output=True, text=True).stdout
    for line in out.splitlines():
        key, _, value = line.partition(':')
        if key.strip() == 'Model name':
            return f'{value.strip()}, {os.cpu_count()} CPUs'
    return f'unknown CPU, {os.cpu_count()} CPUs'


def click_and_time(hmi, browser, command: str, target: str, launcher, log) -> dict:
    """ms from the click of `command` to the badge showing each phase, up to `target`."""
    browser.execute_script(CLICK, command, target)
    return hmi.wait_until(f'{target} after {command}', 15, lambda: (
        lambda seen: seen if target in seen else None)(browser.execute_script(
            'return window.benchSeen;')), launcher, log)


def hold_offered_early(hmi, browser, k: int) -> bool:
    batch, n = browser.execute_script(TREND)
    return batch >= 1 and n < k - LATE and hmi._phase(browser) == 'RUNNING' and \
        hmi._buttons(browser).get('HOLD', False)


def figures(name: str, ms: list[float]) -> str:
    return (f'click -> {name}: median {np.median(ms):.0f} ms, p95 '
            f'{np.percentile(ms, 95):.0f} ms, max {max(ms):.0f} ms (n={len(ms)})')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--cycles', type=int, default=10, help='HOLD + RESTART cycles')
    ap.add_argument('--rate-factor', type=float, default=60.0,
                    help='sim seconds per wall second (the test uses 60)')
    ap.add_argument('--keep', metavar='DIR', help='keep the run folder and logs here')
    args = ap.parse_args(argv)
    command = shlex.join(['mlmpc-benchmark-hmi', *(sys.argv[1:] if argv is None else argv)])
    if 'ROS_DOMAIN_ID' not in os.environ:
        from domain_coordinator import domain_id
        ctx = domain_id()
        os.environ['ROS_DOMAIN_ID'] = str(ctx.__enter__())
    test_module('support/faults.py', 'support.faults')  # test_hmi imports it by that name
    hmi = test_module('test_hmi.py', 'test_hmi')
    if args.keep:
        Path(args.keep).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix='hmi_bench_') as tmp:
        return measure(hmi, Path(args.keep or tmp), args, command)


def measure(hmi, work: Path, args, command: str) -> int:
    port, log = hmi.free_port(), work / 'launcher.txt'
    print(f'benchmark_hmi: {args.cycles} cycles, batches of {hmi.K} samples, realtime at '
          f'rate factor {args.rate_factor:g}; ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}; '
          f'folder {work}{"" if args.keep else " (removed at the end)"}', flush=True)
    held, restarting, running = [], [], []
    launcher = hmi.operator_campaign(work, work / 'run', port, log, BATCHES, args.rate_factor)
    try:
        with hmi.chromium(work) as browser:
            hmi.log_in_at(browser, f'http://127.0.0.1:{port}/', 'olga', launcher, log)
            load = os.getloadavg()
            for i in range(args.cycles):
                hmi.wait_until('HOLD offered early in a batch', 120,
                               lambda: hold_offered_early(hmi, browser, hmi.K), launcher, log)
                held.append(click_and_time(hmi, browser, 'HOLD', 'HELD', launcher,
                                           log)['HELD'])
                time.sleep(0.5)  # held for a moment, as an operator would be
                seen = click_and_time(hmi, browser, 'RESTART', 'RUNNING', launcher, log)
                restarting.append(seen.get('RESTARTING', float('nan')))
                running.append(seen['RUNNING'])
                print(f'cycle {i + 1:2d}: click -> HELD {held[-1]:6.0f} ms   click -> '
                      f'RESTARTING {restarting[-1]:6.0f} ms, RUNNING {running[-1]:6.0f} ms',
                      flush=True)
    finally:
        hmi.stop_by_pid(launcher)
    load_end = os.getloadavg()
    print(f'{figures("HELD", held)}; {figures("RESTARTING", restarting)}; '
          f'{figures("RUNNING", running)} | {command} | '
          f'{cpu_model()} | load average (1/5/15 min) {load[0]:.2f} {load[1]:.2f} '
          f'{load[2]:.2f} at start, {load_end[0]:.2f} at end')
    return 0


if __name__ == '__main__':
    sys.exit(main())
