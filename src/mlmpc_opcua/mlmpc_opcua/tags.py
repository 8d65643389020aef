"""The project's names for a unit's tags, and where they are on a server: by browse path
on the project's own server (Objects/Site/Unit_NN/<tag>), or by a tag map for a server
with a layout of its own.

A tag map (YAML): each unit (by its index) maps every tag to a node id:

    units:
      1: {Unit: "ns=2;i=100", PV: "ns=2;i=101", States: "ns=2;i=102", ...}

The phase methods (PHASE_METHODS) may be left out of a map: they are then looked up by
browse name on the unit's object, and a unit without them takes no phase commands.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from mlmpc_core.phase import Command

NAMESPACE_URI = 'urn:mlmpc:plant'
SITE = 'Site'

# tag -> what it is (docs/OPCUA.md has the table)
TAGS = {
    'PV': 'measured outputs y; SourceTimestamp = the sample time',
    'States': 'measured states x, same timestamp',
    'SampleIndex': 'sample k of the batch, same timestamp',
    'MV_Request': "requested input for the sample named by the write's SourceTimestamp",
    'MV_Applied': 'input the plant held over the interval ending at the sample',
    'InputStatus': 'none | fresh | held | rejected | operator_hold: that interval',
    'Batch': 'batch index i (1-based)',
    'Attempt': 'run of the batch (1-based)',
    'TimingMode': 'lockstep | realtime',
    'PhaseState': "the unit's ISA-88 phase state from the sample of its timestamp on",
    'BatchEvent': 'last START / END / STOPPED / ABORTED / PHASE as JSON (as the ROS plant '
                  'gives their detail)',
    'RefusedRequests': 'MV_Request writes refused: for a passed or future sample',
    'StartBatch': 'method (batch, attempt, scenario_json) -> (accepted, reason, n_samples, dt)',
}
# the unit's phase commands as methods (who) -> (state_before, state, reason); START is
# StartBatch
PHASE_METHODS = {'Hold': Command.HOLD, 'Restart': Command.RESTART, 'Stop': Command.STOP,
                 'Abort': Command.ABORT, 'Reset': Command.RESET}
METHOD_OF = {cmd: name for name, cmd in PHASE_METHODS.items()}
# what the gateway joins into one Measurement, by the SourceTimestamp they share
SAMPLE_TAGS = ('PV', 'States', 'SampleIndex', 'MV_Applied', 'InputStatus', 'Batch', 'Attempt')
# and the phase state from the sample on: the Measurement's phase (the MPC pauses on it)
JOINED = (*SAMPLE_TAGS, 'PhaseState')
# kept in the server's history (the running and the last batch): what a site reads back,
# and what a gateway reads after a cut
HISTORIZED = (*JOINED, 'BatchEvent')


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
