"""Who may do what on the plant server (ROS-free): each user has one role."""
from __future__ import annotations

ROLES = ('controller', 'operator', 'viewer')
# the tags a role may write or call; every role may read and browse
# (the controller also starts batches: the graph's gateway does so as the learner asks)
WRITES = {'controller': frozenset({'MV_Request', 'StartBatch'}),
          'operator': frozenset({'StartBatch'}),
          'viewer': frozenset()}


def may_write(role: str | None, tag: str) -> bool:
    """Whether `role` may write (or call) the unit's tag `tag`."""
    return tag in WRITES.get(role or '', frozenset())
