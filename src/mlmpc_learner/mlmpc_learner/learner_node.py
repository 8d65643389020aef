"""`learner_node`: the live learner (live_node.py), or with `-p supervise:=false` the
passive one (passive_node.py, also its own executable `passive_learner_node`)."""
from __future__ import annotations

import sys

from mlmpc_learner.live_node import LiveLearnerNode
from mlmpc_learner.passive_node import PassiveLearnerNode
from mlmpc_ros.spin import run_node


def learner(**node_options):
    """The learner the parameters ask for. rclpy has no public reading of a node's
    parameter overrides before the node exists, so the live one is built, asked, and
    replaced by the passive one if `supervise` is false."""
    node = LiveLearnerNode(**node_options)
    if node.get_parameter('supervise').value is not False:
        return node
    node.destroy_node()
    return PassiveLearnerNode(**node_options)


def main(args=None):
    return run_node(learner, args)


if __name__ == '__main__':
    sys.exit(main())
