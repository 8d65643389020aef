"""Who may do what on the plant server (ROS-free): each user has one role."""
from __future__ import annotations

ROLES = ('controller', 'operator', 'viewer')
# the tags a role may write or call; every role may read and browse. The controller (the
# graph's gateway) starts batches as the learner asks, with the RESET that comes first;
# only an operator holds, restarts, stops or aborts a batch
WRITES = {'controller': frozenset({'MV_Request', 'StartBatch', 'Reset'}),
          'operator': frozenset({'StartBatch', 'Hold', 'Restart', 'Stop', 'Abort', 'Reset'}),
          'viewer': frozenset()}


def may_write(role: str | None, tag: str) -> bool:
    """Whether `role` may write (or call) the unit's tag `tag`."""
    return tag in WRITES.get(role or '', frozenset())
