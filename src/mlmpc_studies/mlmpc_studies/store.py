"""The results store: Parquet datasets under the study folder, partitioned by cell.

    OUT/store/batches/cell=KEY/part-0.parquet        one row per batch
    OUT/store/trajectories/cell=KEY/part-0.parquet   one row per sample (on request)
    OUT/store/sources/cell=KEY/part-0.parquet        one row per batch of a source cell

A batch row holds every summary.json field of the batch, flattened with `_`
(`error_norm`, `qp_solve_us_median`, `theta_hat_mean`, ...), `cell`, `batch`, and one
column per axis named by its dotted key (`learner.method`, `seed`); in a study with
sources, `source_cell` too (the key of the source a cell started warm from). A source
cell's rows have `source` (its name) in place of the axes. A cell's partition is
written in a hidden folder and renamed into place: a killed worker leaves no half cell,
and a cell that is already there is never written again.
"""
from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

BATCHES = 'batches'
TRAJECTORIES = 'trajectories'
SOURCES = 'sources'
PREFIX = 'cell='
PART = 'part-0.parquet'   # a partition's one file
# measured on the wall clock: they differ between any two runs of the same cell
TIMING = ('qp_solve_us', 'solve_us')
ARROW_TYPES = {'bool': pa.bool_(), 'int': pa.int64(), 'float': pa.float64(),
               'str': pa.string(), 'json': pa.string()}


def store_dir(out) -> Path:
    return Path(out) / 'store'


def partition(out, key: str, table: str = BATCHES) -> Path:
    return store_dir(out) / table / f'{PREFIX}{key}'


def is_stored(out, key: str, table: str = BATCHES) -> bool:
    return (partition(out, key, table) / PART).is_file()


def finished(out, table: str = BATCHES) -> set:
    """The keys of the cells (of the source cells: table SOURCES) whose batches are
    stored."""
    root = store_dir(out) / table
    if not root.is_dir():
        return set()
    return {p.name[len(PREFIX):] for p in root.iterdir()
            if p.name.startswith(PREFIX) and (p / PART).is_file()}


def flatten(entry: dict, prefix: str = '') -> dict:
    """A summary entry as flat columns: nested mappings joined with `_`, lists as JSON."""
    out = {}
    for key, value in entry.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '_'))
        elif isinstance(value, (list, tuple)):
            out[name] = json.dumps(value, sort_keys=True)
        else:
            out[name] = value
    return out


def axis_value(value, kind: str):
    if kind == 'json':
        return json.dumps(value, sort_keys=True)
    if kind == 'float':
        return float(value)
    return value


def batch_table(entries: list[dict], key: str, values: dict, types: dict) -> pa.Table:
    """The cell's rows: its summary entries with `cell` and its axis values."""
    rows = []
    for entry in entries:
        row = flatten(entry)
        clash = (set(values) | {'cell'}) & set(row)
        if clash:
            raise ValueError(f'summary field {sorted(clash)[0]!r} has the name of an axis')
        row['cell'] = key
        row.update({name: axis_value(v, types[name]) for name, v in values.items()})
        rows.append(row)
    table = pa.Table.from_pylist(rows)
    fields = []
    for f in table.schema:
        if f.name in types:
            fields.append(pa.field(f.name, ARROW_TYPES[types[f.name]]))
        elif pa.types.is_null(f.type):  # a field no batch of this cell reported
            fields.append(pa.field(f.name, pa.float64()))
        else:
            fields.append(f)
    return table.cast(pa.schema(fields))


def trajectory_table(npz_files: list[Path], key: str) -> pa.Table:
    """Per-sample rows of a cell's trajectories/batch_NNN.npz: k = 0..K, arrays of K
    samples (inputs, theta_hat, ...) null at k = K; a 2-D array gives name_0, name_1..."""
    parts = []
    for path in npz_files:
        with np.load(path) as npz:
            arrays = {name: npz[name] for name in npz.files}
        n = len(arrays['t'])
        cols = {'cell': [key] * n, 'batch': [int(arrays['batch'])] * n,
                'k': list(range(n))}
        for name, arr in arrays.items():
            if arr.ndim == 0:
                continue
            arr = arr.reshape(len(arr), -1).astype(float)
            if len(arr) < n:
                arr = np.vstack([arr, np.full((n - len(arr), arr.shape[1]), np.nan)])
            for j in range(arr.shape[1]):
                cols[name if arr.shape[1] == 1 else f'{name}_{j}'] = arr[:, j]
        parts.append(pa.table(cols))
    return pa.concat_tables(parts)


def _publish(table: pa.Table, final: Path) -> bool:
    """Write table as final/PART through a hidden sibling renamed into place;
    False when final was already there (then nothing changes)."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f'.{final.name}.{uuid.uuid4().hex}'
    tmp.mkdir()
    try:
        pq.write_table(table, tmp / PART)
        with open(tmp / PART, 'rb') as fh:
            os.fsync(fh.fileno())
        try:
            os.rename(tmp, final)  # refused when final exists and holds the file
        except OSError:
            if (final / PART).is_file():
                return False
            shutil.rmtree(final, ignore_errors=True)
            os.rename(tmp, final)
        return True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_cell(out, key: str, batches: pa.Table, trajectories: pa.Table | None = None,
               table: str = BATCHES) -> bool:
    """Store one cell; its batches last, as they mark the cell done. False: it was
    stored already. table: SOURCES for a source cell."""
    if trajectories is not None:
        _publish(trajectories, partition(out, key, TRAJECTORIES))
    return _publish(batches, partition(out, key, table))


__all__ = ['BATCHES', 'PART', 'SOURCES', 'TRAJECTORIES', 'TIMING', 'batch_table', 'finished',
           'flatten', 'is_stored', 'partition', 'store_dir', 'trajectory_table', 'write_cell']
