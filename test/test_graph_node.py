"""nodes/common.GraphNode: no default QoS-event handlers, and the one warning that stays.

rclpy's default handlers (two per publisher and per subscription) are walked on every executor
wake-up; GraphNode drops them and keeps one incompatible-QoS handler on each subscription that a
publisher can refuse. The first test counts what a node carries (in this process, no DDS traffic
needed); the second runs servo_controller as users run it and offers its reliable ``tendons/state``
from a best-effort publisher: the node must say so in its log.
"""
import pytest
import rclpy
from rclpy.qos import qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from rosgraph import NodeProcess, Observer, claim_domain
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from origami_arm_vs.nodes.common import LATCHED_QOS, RELIABLE_QOS, GraphNode

pytestmark = pytest.mark.ros

DOMAIN = claim_domain()


@pytest.fixture
def context():
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_only_subscriptions_that_can_be_refused_carry_an_event_handler(context):
    node = GraphNode("graph_node_probe", context=context)
    try:
        before = len(list(node.waitables))      # rclpy's own (rosout, parameter events), not ours
        for k in range(3):
            node.create_publisher(Float64MultiArray, f"out{k}", RELIABLE_QOS)
        node.create_subscription(Float64MultiArray, "sensor_in", lambda m: None, qos_profile_sensor_data)
        assert len(list(node.waitables)) == before, "publishers and a best-effort reader need no handler"
        node.create_subscription(Float64MultiArray, "reliable_in", lambda m: None, RELIABLE_QOS)
        node.create_subscription(Float64MultiArray, "latched_in", lambda m: None, LATCHED_QOS)
        assert len(list(node.waitables)) == before + 2, "one incompatible-QoS handler per refusable reader"
        plain = rclpy.create_node("plain_probe", context=context)
        plain.create_publisher(Float64MultiArray, "out", RELIABLE_QOS)
        assert len(list(plain.waitables)) > before, "rclpy's default gives a publisher handlers"
        plain.destroy_node()
    finally:
        node.destroy_node()


def test_a_best_effort_publisher_of_a_reliable_input_is_reported(tmp_path):
    proc = NodeProcess("servo_controller", DOMAIN, tmp_path)
    obs = Observer(DOMAIN, "incompatible_probe")
    try:
        pub = obs.node.create_publisher(JointState, "tendons/state", qos_profile_sensor_data)
        seen = obs.spin_until(lambda: "offers QoS this subscription cannot accept" in proc.log()
                              or not proc.alive(), 20.0)
        log = proc.log()
        assert proc.alive(), f"servo_controller exited:\n{log[-3000:]}"
        assert seen, f"no incompatible-QoS warning within 20 s:\n{log[-3000:]}"
        assert "'tendons/state'" in log and "RELIABILITY" in log.upper(), log[-3000:]
        del pub
    finally:
        obs.close()
        assert proc.stop() == 0, proc.log()[-3000:]
