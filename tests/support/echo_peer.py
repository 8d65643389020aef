"""A peer node for the foundation test: answers each Measurement with a ControlInput
(u = 2 y + sample) and serves StartBatch. Runs in its own OS process."""
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mlmpc_interfaces.msg import ControlInput, Measurement
from mlmpc_interfaces.srv import StartBatch
from mlmpc_ros.qos import SAMPLE as QOS  # the graph's own sample QoS


class EchoPeer(Node):
    def __init__(self):
        super().__init__('echo_peer')
        self.pub = self.create_publisher(ControlInput, 'echo/input', QOS)
        self.create_subscription(Measurement, 'echo/measurement', self.on_measurement, QOS)
        self.create_service(StartBatch, 'echo/start_batch', self.on_start)
        self.get_logger().info('echo peer ready')

    def on_measurement(self, msg):
        out = ControlInput()
        out.header.stamp = msg.header.stamp
        out.batch, out.sample = msg.batch, msg.sample
        out.u = [2.0 * v + msg.sample for v in msg.y]
        out.status = 'echo'
        out.measurement_stamp = msg.header.stamp
        self.pub.publish(out)

    def on_start(self, request, response):
        response.accepted = request.batch >= 1
        response.reason = '' if response.accepted else 'batch must be >= 1'
        response.n_samples = 400 * request.batch
        response.dt = 0.2
        return response


def main():
    rclpy.init()
    node = EchoPeer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
