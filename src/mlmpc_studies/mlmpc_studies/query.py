"""DuckDB over a study's store: the view `batches` (one row per batch of every stored
cell), `sources` (one row per batch of a source cell) when the study has sources, and,
when the study kept them, `trajectories` (one row per sample).

    SELECT "learner.method", batch, median(error_norm) FROM batches GROUP BY ALL
"""
from __future__ import annotations

from pathlib import Path

import duckdb

from . import store


def connect(out) -> duckdb.DuckDBPyConnection:
    """An in-memory DuckDB with the study's views; cells may differ in their columns
    (a method's own controller fields), so files are read by column name."""
    con = duckdb.connect()
    for table in (store.BATCHES, store.SOURCES, store.TRAJECTORIES):
        root = store.store_dir(out) / table
        if any(root.glob(f'{store.PREFIX}*/{store.PART}')):
            pattern = str(root / f'{store.PREFIX}*' / store.PART).replace("'", "''")
            con.execute(f"CREATE VIEW {table} AS SELECT * FROM read_parquet('{pattern}', "
                        'union_by_name = true, hive_partitioning = false)')
    return con


def query(out, sql: str):
    """(column names, rows) of `sql` over the study in `out`."""
    if not (Path(out) / 'store').is_dir():
        raise FileNotFoundError(f'{out}: no study store (store/) here')
    rel = connect(out).execute(sql)
    return [d[0] for d in rel.description], rel.fetchall()


def markdown(columns, rows, digits: int = 4) -> str:
    def cell(v):
        return f'{v:.{digits}g}' if isinstance(v, float) else str(v)
    lines = ['| ' + ' | '.join(columns) + ' |', '|' + ' --- |' * len(columns)]
    lines += ['| ' + ' | '.join(cell(v) for v in row) + ' |' for row in rows]
    return '\n'.join(lines)


__all__ = ['connect', 'markdown', 'query']
