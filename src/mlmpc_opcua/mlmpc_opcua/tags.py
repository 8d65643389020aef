"""The project's names for a unit's tags, and where they are on a server: by browse path
on the project's own server (Objects/Site/Unit_NN/<tag>), or by a tag map for a server
with a layout of its own.

A tag map (YAML): each unit (by its index) maps every tag to a node id:

    units:
      1: {Unit: "ns=2;i=100", PV: "ns=2;i=101", States: "ns=2;i=102", ...}
"""
from __future__ import annotations

from pathlib import Path

import yaml

NAMESPACE_URI = 'urn:mlmpc:plant'
SITE = 'Site'

# tag -> what it is (docs/OPCUA.md has the table)
TAGS = {
    'PV': 'measured outputs y; SourceTimestamp = the sample time',
    'States': 'measured states x, same timestamp',
    'SampleIndex': 'sample k of the batch, same timestamp',
    'MV_Request': "requested input for the sample named by the write's SourceTimestamp",
    'MV_Applied': 'input the plant held over the interval ending at the sample',
    'InputStatus': 'none | fresh | held | rejected: that interval',
    'Batch': 'batch index i (1-based)',
    'Attempt': 'run of the batch (1-based)',
    'TimingMode': 'lockstep | realtime',
    'PhaseState': 'IDLE | RUNNING | COMPLETE | ABORTED',
    'BatchEvent': 'last START / END / ABORTED as JSON (the END detail as the ROS plant gives)',
    'RefusedRequests': 'MV_Request writes refused: for a passed or future sample',
    'StartBatch': 'method (batch, attempt, scenario_json) -> (accepted, reason, n_samples, dt)',
}
# what the gateway joins into one Measurement, by the SourceTimestamp they share
SAMPLE_TAGS = ('PV', 'States', 'SampleIndex', 'MV_Applied', 'InputStatus', 'Batch', 'Attempt')
# kept in the server's history (the running and the last batch): what a site reads back,
# and what a gateway reads after a cut
HISTORIZED = (*SAMPLE_TAGS, 'BatchEvent')


def unit_name(index: int) -> str:
    return f'Unit_{index:02d}'


def browse_path(index: int, tag: str | None = None) -> list[str]:
    """The qualified names (namespace index 'n:' prefix added by the caller)."""
    path = [SITE, unit_name(index)]
    return path if tag is None else path + [tag]


def load_map(path: Path, unit: int) -> dict[str, str]:
    """tag -> node id string of `unit`, from a tag map file; refuses a map that lacks a
    tag the gateway needs."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    units = data.get('units') or {}
    tags = units.get(unit) or units.get(str(unit))
    if not isinstance(tags, dict):
        raise ValueError(f'{path}: no unit {unit} under units')
    needed = set(TAGS) | {'Unit'}
    missing = sorted(needed - set(tags))
    if missing:
        raise ValueError(f'{path}: unit {unit} lacks {", ".join(missing)}')
    return {str(k): str(v) for k, v in tags.items()}
