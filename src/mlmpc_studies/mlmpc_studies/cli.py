"""mlmpc-study: run a study on Dask, query its store, write its report, tune a method.

    mlmpc-study run STUDY.yaml --out DIR [--scheduler tcp://HOST:8786] [--retry-failed]
    mlmpc-study query DIR "SELECT ... FROM batches ..."
    mlmpc-study report DIR
    mlmpc-study tune STUDY.yaml --out DIR [--scheduler ...] [--trials N]

Exit codes: 0 done, 1 a cell failed, 2 a study file or option refused (nothing ran),
3 the scheduler was lost (the same command resumes).
"""
from __future__ import annotations

import argparse
import sys


def _cluster_args(ap) -> None:
    ap.add_argument('--scheduler', metavar='tcp://HOST:8786',
                    help='an existing Dask cluster (default: a LocalCluster on this machine)')
    ap.add_argument('--workers', type=int, metavar='N',
                    help='LocalCluster: worker processes (default: one per core)')
    ap.add_argument('--no-progress', action='store_true', help='no progress bar')


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='mlmpc-study', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run the cells of a study not yet in its store')
    run.add_argument('study')
    run.add_argument('--out', required=True, help='the study folder')
    run.add_argument('--retry-failed', action='store_true',
                     help='run the cells that failed before again')
    _cluster_args(run)
    q = sub.add_parser('query', help='run SQL (DuckDB) over the store: views batches, '
                                     'trajectories')
    q.add_argument('out')
    q.add_argument('sql')
    q.add_argument('--csv', action='store_true', help='CSV instead of a Markdown table')
    rep = sub.add_parser('report', help='figures and Markdown tables of the store')
    rep.add_argument('out')
    tune = sub.add_parser('tune', help="search the study's tune.space with Optuna")
    tune.add_argument('study')
    tune.add_argument('--out', required=True, help='the study folder')
    tune.add_argument('--trials', type=int, help='total trials (default: tune.trials)')
    _cluster_args(tune)
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    from .runner import ClusterLost
    from .study_file import StudyError, load_study
    try:
        if args.command == 'query':
            import csv

            import duckdb

            from .query import markdown, query
            try:
                columns, rows = query(args.out, args.sql)
            except duckdb.Error as exc:
                print(f'query error: {exc}', file=sys.stderr)
                return 2
            if args.csv:
                writer = csv.writer(sys.stdout)
                writer.writerow(columns)
                writer.writerows(rows)
            else:
                print(markdown(columns, rows))
            return 0
        if args.command == 'report':
            from .report import write_report
            for path in write_report(args.out):
                print(f'wrote {path}')
            return 0
        study = load_study(args.study)
        if args.command == 'run':
            from .runner import run_study
            counts = run_study(study, args.out, scheduler=args.scheduler,
                               workers=args.workers, retry_failed=args.retry_failed,
                               progress=not args.no_progress)
            return 1 if counts['failed'] else 0
        from .tune import tune
        result = tune(study, args.out, scheduler=args.scheduler, workers=args.workers,
                      trials=args.trials, progress=not args.no_progress)
        return 0 if result is not None else 1
    except (StudyError, FileNotFoundError, ClusterLost) as exc:
        label = 'study error' if isinstance(exc, StudyError) else 'error'
        print(f'{label}: {exc}', file=sys.stderr)
        return 3 if isinstance(exc, ClusterLost) else 2


if __name__ == '__main__':
    sys.exit(main())
