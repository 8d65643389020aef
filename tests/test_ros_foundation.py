"""The foundation on the real middleware: two OS processes exchange the project's own
message over a topic and call the project's own service, on this run's domain id."""
import os
import time
from pathlib import Path

import pytest

import rclpy  # noqa: E402  (no skip: a suite without ROS must fail, not pass)
from rclpy.node import Node  # noqa: E402

from mlmpc_interfaces.msg import ControlInput, Measurement  # noqa: E402
from mlmpc_interfaces.srv import StartBatch  # noqa: E402
from support.echo_peer import QOS  # noqa: E402
from mlmpc_bringup.processes import Children  # noqa: E402

PEER = str(Path(__file__).parent / 'support' / 'echo_peer.py')


def spin_until(node, predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if predicate():
            return True
    return False


@pytest.fixture
def ros_node():
    rclpy.init()
    node = Node('foundation_test')
    yield node
    node.destroy_node()
    rclpy.shutdown()


def test_domain_is_reserved_and_local():
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 101
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_topic_and_service_across_processes(ros_node, tmp_path):
    received = []
    with Children(tmp_path) as procs:
        peer = procs.start_python('echo_peer', PEER)
        pub = ros_node.create_publisher(Measurement, 'echo/measurement', QOS)
        ros_node.create_subscription(ControlInput, 'echo/input', received.append, QOS)
        client = ros_node.create_client(StartBatch, 'echo/start_batch')

        assert client.wait_for_service(timeout_sec=20.0), procs.log('echo_peer')
        assert spin_until(ros_node, lambda: pub.get_subscription_count() > 0, 20.0)
        assert spin_until(ros_node, lambda: ros_node.count_publishers('echo/input') > 0, 20.0)

        n = 50
        for k in range(n):
            msg = Measurement(batch=3, sample=k, t=0.2 * k, y=[20.0 + k], x=[20.0 + k, 0.9])
            msg.header.stamp = ros_node.get_clock().now().to_msg()
            pub.publish(msg)
            spin_until(ros_node, lambda: len(received) > k, 5.0)
        assert spin_until(ros_node, lambda: len(received) >= n, 10.0), procs.log('echo_peer')
        assert [m.sample for m in received] == list(range(n))
        assert all(m.batch == 3 and m.u[0] == 2.0 * (20.0 + m.sample) + m.sample for m in received)

        for batch, accepted in ((2, True), (0, False)):
            future = client.call_async(StartBatch.Request(batch=batch, scenario_json='{}'))
            assert spin_until(ros_node, future.done, 10.0)
            res = future.result()
            assert res.accepted is accepted
            assert res.n_samples == 400 * batch
            assert (res.reason == '') is accepted
        assert peer.poll() is None, 'peer died: ' + procs.log('echo_peer')
    assert peer.poll() is not None, 'peer process was not ended'
