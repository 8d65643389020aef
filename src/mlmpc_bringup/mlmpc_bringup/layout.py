"""Which OS process hosts which nodes of the graph.

The single campaign runs each node as a process of its own (its own executable, at the
root namespace). A fleet runs its nodes in unit containers (container.py): per role,
`nodes_per_process` units share a process and its executor, so the MPCs of 16 units are
one process with nodes_per_process 16, two with 8.
"""
from __future__ import annotations

from dataclasses import dataclass

from mlmpc_ros.names import ROLES, node_id


@dataclass(frozen=True)
class GraphProcess:
    name: str  # the child's name (and log): 'plant', or 'mpc_2' in a fleet
    role: str
    units: tuple  # the units whose `role` node it hosts ('' : the single campaign)
    container: bool

    def node_ids(self) -> list[str]:
        return [node_id(self.role, unit) for unit in self.units]


def layout(units: list[str], nodes_per_process: int = 1) -> list[GraphProcess]:
    """The processes of the graph, in start order (plants, MPCs, learners)."""
    if not units or nodes_per_process < 1:
        raise ValueError('a graph needs at least one unit and nodes_per_process >= 1')
    if list(units) == ['']:
        return [GraphProcess(role, role, ('',), container=False) for role in ROLES]
    chunks = [tuple(units[i:i + nodes_per_process])
              for i in range(0, len(units), nodes_per_process)]
    return [GraphProcess(f'{role}_{j}', role, chunk, container=True)
            for role in ROLES for j, chunk in enumerate(chunks, start=1)]


def sample_phases(units: list[str], nodes_per_process: int = 1) -> dict[str, float]:
    """Where in the sample period each unit samples on the wall clock (the plant's
    `sample_phase`): evenly spread, and two samples in a row never from units of the same
    container where the fleet allows it. A container runs its nodes on one thread, so of
    two samples 1/N of a period apart in one container the second waits for the first,
    however idle the other cores are."""
    n_chunks = -(-len(units) // nodes_per_process)
    # unit j is node j % K of container j // K: slot in turn over the containers
    slots = sorted(range(len(units)), key=lambda j: (j % nodes_per_process) * n_chunks
                   + j // nodes_per_process)
    return {units[j]: rank / len(units) for rank, j in enumerate(slots)}
