"""The learner node: starts, logs and answers its status service (the graph comes in issue 4)."""
import json
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mlmpc_interfaces.srv import GetStatus


class LearnerNode(Node):
    def __init__(self):
        super().__init__('learner')
        self.create_service(GetStatus, '~/get_status', self._on_status)
        self.get_logger().info('learner node up')

    def _on_status(self, request, response):
        response.node = self.get_fully_qualified_name()
        response.state = 'idle'
        response.detail_json = json.dumps({})
        return response


def main(args=None):
    rclpy.init(args=args)
    node = LearnerNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
