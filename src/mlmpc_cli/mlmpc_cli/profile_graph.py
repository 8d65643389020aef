"""Per-sample CPU cost of the node graph, per process (a benchmark, not a test).

Runs campaigns through `mlmpc-campaign` (launcher + plant, MPC, learner processes) and
samples every process's CPU time (user + sys, /proc/<pid>/stat) every --poll seconds. The
steady part of a campaign is the window from the moment the learner opens batch 1's log
(batch_001.mcap.tmp: the model push, just before the start) to the moment the last
batch's log is final (learned): CPU in that window / (batches x samples) is the cost per
sample, with what happens between batches (estimate, logs, pushes) spread over them.
Start-up (imports, discovery, lifecycle) and shutdown are reported apart. Needs
`source scripts/env.sh`.

    mlmpc-profile-graph                        # lockstep and realtime, 1 run each
    mlmpc-profile-graph --timing lockstep --runs 3
    mlmpc-profile-graph --profile /tmp/prof    # also cProfile each node
    mlmpc-profile-graph --before dae7a8d --runs 3   # against an older revision

--profile DIR: each node runs under cProfile (a sitecustomize hook put first on
PYTHONPATH, enabled by MLMPC_PROFILE_DIR; nothing in the nodes changes), its stats go to
DIR/<node>.<timing><run>.<pid>.prof and the top functions are printed; by default
cProfile times with the main thread's CPU clock (--profile-clock wall: wall time, which
counts waiting and preemption too); --profile-window: only the window (the nodes'
profilers are switched on and off with SIGUSR1 / SIGUSR2). cProfile slows the nodes
down: take the CPU numbers from a run without it.
--env KEY=VALUE: set in the campaign's environment (e.g. MLMPC_EXECUTOR=single).

Over 400 lines: one command, its profile runs and its report in one place.
"""
from __future__ import annotations

import argparse
import json
import os
import pstats
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import CAMPAIGN, checkout

TICK = os.sysconf('SC_CLK_TCK')
NODES = ('plant_node', 'mpc_node', 'learner_node')

HOOK = '''\
import os, sys
_dir = os.environ.get('MLMPC_PROFILE_DIR')
_exe = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else ''
if _dir and _exe in {nodes!r}:
    import atexit, cProfile, time
    # cpu: the main thread's CPU time (what the node costs); wall: includes waiting and
    # being preempted by the other processes on the machine
    _prof = (cProfile.Profile(time.thread_time)
             if os.environ.get('MLMPC_PROFILE_CLOCK', 'cpu') == 'cpu' else cProfile.Profile())
    def _dump():
        import signal
        _prof.disable()
        for _sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # the launcher's stop
            signal.signal(_sig, signal.SIG_IGN)                      # must not cut the dump
        _tag = os.environ.get('MLMPC_PROFILE_TAG', 'run')
        _prof.dump_stats(os.path.join(_dir, f'{{_exe}}.{{_tag}}.{{os.getpid()}}.prof'))
    atexit.register(_dump)
    if os.environ.get('MLMPC_PROFILE_WINDOW'):  # only between SIGUSR1 and SIGUSR2
        import signal
        signal.signal(signal.SIGUSR1, lambda *_: _prof.enable())
        signal.signal(signal.SIGUSR2, lambda *_: _prof.disable())
    else:
        _prof.enable()
'''.format(nodes=NODES)


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a live process (s), None if it is gone."""
    try:
        with open(f'/proc/{pid}/stat', 'rb') as fh:
            fields = fh.read().rsplit(b')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK  # fields 14, 15 of stat(5)


def thread_seconds(pid: int) -> dict[int, tuple[str, float]]:
    """tid -> (thread name, utime + stime in s) of a live process."""
    out = {}
    try:
        tids = os.listdir(f'/proc/{pid}/task')
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f'/proc/{pid}/task/{tid}/stat', 'rb') as fh:
                raw = fh.read()
        except OSError:
            continue
        head, tail = raw.rsplit(b')', 1)
        name = head.split(b'(', 1)[1].decode(errors='replace')
        fields = tail.split()
        out[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / TICK)
    return out


def thread_kind(name: str, is_main: bool) -> str:
    """Fast DDS names its threads dds.<kind>.<port>: the port goes."""
    if is_main:
        return 'main (Python)'
    return name.rstrip('0123456789').rstrip('.') or name


def children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f'/proc/{pid}/task'):
            with open(f'/proc/{pid}/task/{task}/children') as fh:
                out += [int(p) for p in fh.read().split()]
    except OSError:
        pass
    return out


def role_of(pid: int) -> str | None:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as fh:
            argv = fh.read().split(b'\0')
    except OSError:
        return None
    for arg in argv[:3]:
        name = os.path.basename(arg.decode(errors='replace'))
        if name in NODES:
            return name.removesuffix('_node')
    return None


class Sampler:
    """CPU seconds of the launcher and every node process it started, over time."""

    def __init__(self, launcher: int):
        self.launcher = launcher
        self.roles = {launcher: 'launcher'}
        self.last: dict[int, float] = {}  # pid -> last CPU seconds seen
        self.threads: dict[tuple, float] = {}  # (pid, tid, kind) -> last CPU seconds

    def sample(self) -> None:
        for pid in children(self.launcher):
            if pid not in self.roles:
                role = role_of(pid)
                if role is not None:
                    self.roles[pid] = role
        for pid in self.roles:
            cpu = cpu_seconds(pid)
            if cpu is not None:
                self.last[pid] = cpu
            if self.per_thread:
                for tid, (name, tcpu) in thread_seconds(pid).items():
                    self.threads[(pid, tid, thread_kind(name, tid == pid))] = tcpu

    per_thread = True

    def signal_nodes(self, signum, env) -> None:
        """--profile-window: start or stop the nodes' profilers."""
        if not env.get('MLMPC_PROFILE_WINDOW'):
            return
        for pid, role in self.roles.items():
            if role != 'launcher' and self.last.get(pid) is not None:
                try:
                    os.kill(pid, signum)
                except OSError:
                    pass

    def by_thread(self) -> dict[str, float]:
        """CPU seconds per 'role: thread kind' so far."""
        out: dict[str, float] = {}
        for (pid, _tid, kind), cpu in self.threads.items():
            key = f'{self.roles[pid]}: {kind}'
            out[key] = out.get(key, 0.0) + cpu
        return out

    def by_role(self) -> dict[str, float]:
        """CPU seconds per role so far (respawned processes added up)."""
        out = {'launcher': 0.0, 'plant': 0.0, 'mpc': 0.0, 'learner': 0.0}
        for pid, cpu in self.last.items():
            out[self.roles[pid]] += cpu
        return out


def run_one(args, timing: str, out: Path, env: dict, tag: str) -> dict:
    sets = ['output.figures=false', f'batches={args.batches}']
    options = []
    if timing == 'realtime':
        sets.append(f'plant.batch_minutes={args.rt_batch_minutes:g}')
        options += ['--timing', 'realtime', '--rate-factor', f'{args.rate_factor:g}']
    elif args.batch_minutes:
        sets.append(f'plant.batch_minutes={args.batch_minutes:g}')
    sets += args.set
    argv = [*CAMPAIGN, '--out', str(out),
            '--force', *[a for s in sets for a in ('--set', s)], *options]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env={**env, 'MLMPC_PROFILE_TAG': tag})
    sampler = Sampler(proc.pid)
    first = out / 'batch_001.mcap.tmp'
    last = out / f'batch_{args.batches:03d}.mcap'
    marks: dict[str, tuple[float, dict]] = {}
    while proc.poll() is None:
        sampler.sample()
        now = time.monotonic()
        if 'start' not in marks and (first.exists() or (out / 'batch_001.mcap').exists()):
            marks['start'] = (now, sampler.by_role(), sampler.by_thread())
            sampler.signal_nodes(signal.SIGUSR1, env)
        if 'start' in marks and 'end' not in marks and last.exists():
            marks['end'] = (now, sampler.by_role(), sampler.by_thread())
            sampler.signal_nodes(signal.SIGUSR2, env)
        time.sleep(args.poll)
    output = proc.stdout.read()
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0 or 'end' not in marks:
        raise SystemExit(f'campaign failed ({proc.returncode}):\n{output}')
    total = sampler.by_role()
    (ts, cs, ths), (te, ce, the) = marks['start'], marks['end']
    summary = json.loads((out / 'summary.json').read_text())
    entries = summary['batches'] if isinstance(summary, dict) else summary
    samples = sum(int(e['samples']) for e in entries)
    window = {role: ce[role] - cs[role] for role in ce}
    return {
        'timing': timing, 'samples': samples, 'wall_s': wall, 'window_s': te - ts,
        'startup': cs, 'window': window, 'total': total,
        'threads': {k: v - ths.get(k, 0.0) for k, v in the.items()},
        'rusage_all_s': (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
        'error_norms': [e['error_norm'] for e in entries],
        'missed': [e.get('missed_samples', 0) for e in entries],
    }


ROLES = ('plant', 'mpc', 'learner', 'launcher')


def per_sample(r: dict) -> dict:
    """CPU ms per sample of one run (or of a median row)."""
    per = {role: 1e3 * r['window'][role] / r['samples'] for role in ROLES}
    per['nodes'] = per['plant'] + per['mpc'] + per['learner']
    per['all'] = per['nodes'] + per['launcher']
    return per


def fmt_table(results: list[dict]) -> str:
    lines = ['| code | timing | run | samples | window s | '
             + ' | '.join(f'{r} ms/sample' for r in ROLES)
             + ' | nodes ms/sample | all ms/sample | nodes % core | start-up CPU s (nodes) |'
             + ' total CPU s (rusage) |',
             '| --- ' * (11 + len(ROLES)) + '|']
    for r in results:
        per = per_sample(r)
        share = 100 * sum(r['window'][x] for x in ('plant', 'mpc', 'learner')) / r['window_s']
        startup = sum(r['startup'][x] for x in ('plant', 'mpc', 'learner'))
        lines.append(f"| {r['code']} | {r['timing']} | {r['run']} | {r['samples']} | "
                     f"{r['window_s']:.1f} | "
                     + ' | '.join(f'{per[role]:.2f}' for role in ROLES)
                     + f" | {per['nodes']:.2f} | {per['all']:.2f} | {share:.1f} | "
                     f"{startup:.2f} | {r['rusage_all_s']:.2f} |")
    return '\n'.join(lines)


def groups(results: list[dict]) -> dict:
    out: dict = {}
    for r in results:
        out.setdefault((r['code'], r['timing']), []).append(r)
    return out


def medians(results: list[dict]) -> list[dict]:
    out = []
    for (code, timing), rs in groups(results).items():
        if len(rs) < 2:
            continue
        med = {'code': code, 'timing': timing, 'run': 'median', 'samples': rs[0]['samples'],
               'window_s': statistics.median(r['window_s'] for r in rs),
               'rusage_all_s': statistics.median(r['rusage_all_s'] for r in rs)}
        for key in ('window', 'startup', 'threads'):
            names = set().union(*(r[key] for r in rs))
            med[key] = {n: statistics.median(r[key].get(n, 0.0) for r in rs) for n in names}
        out.append(med)
    return out


def ratios(rows: list[dict]) -> list[str]:
    """before / after of the (median) rows, per timing and process."""
    by = {(r['code'], r['timing']): per_sample(r) for r in rows}
    lines = []
    for timing in dict.fromkeys(r['timing'] for r in rows):
        if ('before', timing) in by and ('after', timing) in by:
            b, a = by[('before', timing)], by[('after', timing)]
            lines.append(f'{timing}: before / after ' + ', '.join(
                f'{k} {b[k] / a[k]:.2f}' for k in (*ROLES, 'nodes', 'all') if a[k] > 0))
    return lines


def export_before(rev: str, dest: Path) -> str:
    """The node packages of git revision `rev` in `dest`; their PYTHONPATH entries."""
    pkgs = ('mlmpc_ros', 'mlmpc_plant', 'mlmpc_controller', 'mlmpc_learner')
    archive = subprocess.run(['git', '-C', str(checkout()), 'archive', rev,
                              *[f'src/{p}/{p}' for p in pkgs]],
                             check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(dest)], input=archive, check=True)
    return os.pathsep.join(str(dest / 'src' / p) for p in pkgs)


def print_profile(prof_dir: Path, tag: str, top: int) -> None:
    for path in sorted(prof_dir.glob(f'*.{tag}.*.prof')):
        print(f'\n=== {path.name}: top {top} by own time (tottime) ===')
        st = pstats.Stats(str(path))
        st.sort_stats('tottime').print_stats(top)
        print(f'=== {path.name}: top {top} by cumulative time ===')
        st.sort_stats('cumulative').print_stats(top)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--timing', choices=('lockstep', 'realtime', 'both'), default='both')
    ap.add_argument('--runs', type=int, default=1, help='runs per timing (default 1)')
    ap.add_argument('--batches', type=int, default=2, help='batches per campaign (default 2)')
    ap.add_argument('--batch-minutes', type=float, default=None,
                    help='lockstep: plant.batch_minutes (default: the config\'s, 80 = 400 samples)')
    ap.add_argument('--rt-batch-minutes', type=float, default=20.0,
                    help='realtime: plant.batch_minutes (default 20 = 100 samples, 25 s wall '
                         'per batch at rate factor 48)')
    ap.add_argument('--rate-factor', type=float, default=48.0)
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--env', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--poll', type=float, default=0.05, help='sampling period of /proc (s)')
    ap.add_argument('--profile', metavar='DIR', help='cProfile every node into DIR')
    ap.add_argument('--profile-clock', choices=('cpu', 'wall'), default='cpu',
                    help="cProfile's timer: the node's main-thread CPU time (default) or "
                         'wall time')
    ap.add_argument('--profile-window', action='store_true',
                    help='profile only the window (batch 1 pushed .. last batch learned), '
                         'not start-up and shutdown')
    ap.add_argument('--top', type=int, default=30)
    ap.add_argument('--json', metavar='FILE', help='write the raw numbers here')
    ap.add_argument('--before', metavar='REV',
                    help='also run the nodes as of git revision REV (its mlmpc_ros, '
                         'mlmpc_plant, mlmpc_controller and mlmpc_learner first on '
                         'PYTHONPATH), interleaved with this tree, and print the ratios')
    args = ap.parse_args(argv)

    env = dict(os.environ)
    for item in args.env:
        key, _, value = item.partition('=')
        env[key] = value
    if args.profile:
        prof_dir = Path(args.profile).resolve()
        hook = prof_dir / 'hook'
        hook.mkdir(parents=True, exist_ok=True)
        (hook / 'sitecustomize.py').write_text(HOOK)
        env['PYTHONPATH'] = str(hook) + os.pathsep + env.get('PYTHONPATH', '')
        env['MLMPC_PROFILE_DIR'] = str(prof_dir)
        env['MLMPC_PROFILE_CLOCK'] = args.profile_clock
        if args.profile_window:
            env['MLMPC_PROFILE_WINDOW'] = '1'
    timings = ('lockstep', 'realtime') if args.timing == 'both' else (args.timing,)
    results = []
    with tempfile.TemporaryDirectory(prefix='profile_graph_') as tmp:
        codes = {'after': env}
        if args.before:
            # the nodes as of that revision: its packages first on PYTHONPATH
            before = dict(env)
            before['PYTHONPATH'] = (export_before(args.before, Path(tmp))
                                    + os.pathsep + env.get('PYTHONPATH', ''))
            codes = {'before': before, 'after': env}
        for timing in timings:
            for run in range(args.runs):
                for code, code_env in codes.items():  # interleaved: the load drifts
                    r = run_one(args, timing, Path(tmp) / f'{code}_{timing}_{run}', code_env,
                                f'{timing}{run}' + ('' if code == 'after' else '.before'))
                    r['run'], r['code'] = run + 1, code if args.before else 'this tree'
                    results.append(r)
                    print(fmt_table([r]).splitlines()[-1], flush=True)
    rows = results + medians(results)
    print()
    print(fmt_table(rows))
    summary = [r for r in rows if r['run'] == 'median'] or results
    for line in ratios(summary):
        print(line)
    for r in summary:
        print(f"\n{r['code']} {r['timing']} run {r['run']}: CPU ms per sample by thread "
              '(window)')
        for key, cpu in sorted(r['threads'].items(), key=lambda kv: -kv[1]):
            if 1e3 * cpu / r['samples'] >= 0.01:
                print(f"  {key:40s} {1e3 * cpu / r['samples']:7.3f}")
    for r in results:
        print(f"{r['code']} {r['timing']} run {r['run']}: error_norms {r['error_norms']} "
              f"missed {r['missed']} wall {r['wall_s']:.1f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    if args.profile:
        for timing in timings:
            print_profile(Path(args.profile), f'{timing}0', args.top)
    return 0


if __name__ == '__main__':
    sys.exit(main())
