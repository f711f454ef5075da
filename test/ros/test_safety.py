"""Safety reactions of the nodes: stale input to zero thrust (measured in periods), the
scheduled thruster failure in the allocator and the plant, thrust limits, saturation keeping the
wrench's direction. In-process on the test's isolated context (test/ros/conftest.py)."""

import json
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray

from auv_ppsmc.nodes.allocator import AllocatorNode
from auv_ppsmc.nodes.plant_sim import PlantSimNode
from auv_ppsmc.ros.convert import array_from_msg, array_msg, vec6_to_wrench, wrench_to_vec6

from tooling.drills import KINDS, stale_to_zero_thrust
from tooling.standin import StandIn

pytestmark = pytest.mark.timeout(90)

ORIGIN = 1_000_000_000
DT_NS = 10_000_000


@pytest.mark.parametrize('kind', KINDS)
def test_stale_input_leads_to_zero_thrust_that_stays_zero(ros_context, kind):
    """An input that stops (the state, the estimate, the reference, or the controller itself)
    leads, past the grace time, to zero thrust with an ERROR naming it; once zero the thrust
    stays zero (a backlog a starved process finds in its queues is late and skipped:
    ``late_timeout_periods``), and the subscriber sees the zero no sooner than the allocator
    published it. How soon (target: grace time + 2 periods) is measured, not asserted:
    ``python bench/safety_report.py --only stale`` (bench/results/safety_report.json)."""
    result = stale_to_zero_thrust(ros_context[0], kind)
    print(json.dumps(result))
    assert result['commands_before'] > 20
    assert result['nonzero_after_zero'] == 0                # zero thrust from then on
    if kind != 'command':          # (for a dead controller both count from their own last)
        assert result['after_stale_periods'] >= result['published_after_stale_periods']
    assert 'wrench command stale: zero thrust' in result['allocator_message']
    if kind != 'command':
        assert result['controller_level'] == 2 and 'stale' in result['controller_message']


def test_allocator_leaves_the_failed_thruster_out_after_the_detection_delay(ros_context):
    """h1 fails at 50 ms, detected 20 ms later: from the command of scenario time 70 ms on
    (stamps on the lock-step grid from the first command) thrust 0 is zero, the others carry
    the wrench (rank 6), WARN naming h1."""
    node = AllocatorNode(context=ros_context[0], parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('faults.thruster', value=0),
        Parameter('faults.time_s', value=0.05), Parameter('faults.detection_delay_s',
                                                          value=0.02)])
    p = StandIn(ros_context[0], node, probe_name='safety_probe')
    try:
        pub = p.publisher('wrench_command', WrenchStamped)
        p.listen('thrust', Float64MultiArray)
        p.listen('wrench_achieved', WrenchStamped)
        assert p.spin_until(p.matched)
        tau = np.array([40.0, 30.0, 20.0, 5.0, 4.0, 3.0])
        for k in range(12):
            pub.publish(vec6_to_wrench(tau, ORIGIN + k * DT_NS))
        assert p.spin_until(lambda: len(p.messages('wrench_achieved')) == 12)
        u = np.array([array_from_msg(m) for m in p.messages('thrust')])
        assert np.all(u[:7, 0] != 0.0) and np.all(u[7:, 0] == 0.0)
        achieved = np.array([wrench_to_vec6(m) for m in p.messages('wrench_achieved')])
        np.testing.assert_allclose(achieved, np.tile(tau, (12, 1)), atol=1e-9)
        assert node.diag.value('failed') == 'h1' and node.diag.value('fault_reallocations') == 1
        assert node.diag.level[0] == 1 and 'h1' in node.diag.message
    finally:
        p.close()


def test_allocator_saturation_scales_the_whole_wrench(ros_context):
    """A wrench far beyond the thrusters: every thrust within the limit, the achieved wrench
    parallel to the command, the ratio published."""
    node = AllocatorNode(context=ros_context[0], parameter_overrides=[
        Parameter('lockstep', value=True)])
    p = StandIn(ros_context[0], node, probe_name='safety_probe')
    try:
        pub = p.publisher('wrench_command', WrenchStamped)
        p.listen('thrust', Float64MultiArray)
        p.listen('wrench_achieved', WrenchStamped)
        p.listen('saturation', Float64)
        assert p.spin_until(p.matched)
        tau = np.array([5e4, -3e4, 2e4, 500.0, -400.0, 300.0])
        pub.publish(vec6_to_wrench(tau, ORIGIN))
        assert p.spin_until(lambda: p.messages('saturation'))
        u = array_from_msg(p.messages('thrust')[0])
        achieved = wrench_to_vec6(p.messages('wrench_achieved')[0])
        ratio = p.messages('saturation')[0].data
        assert np.max(np.abs(u)) <= 500.0 * (1 + 1e-12) and ratio > 10.0
        np.testing.assert_allclose(achieved * ratio, tau, rtol=1e-9)   # same direction
    finally:
        p.close()


def test_plant_loses_the_failed_thruster_and_drops_thrust_beyond_the_limit(ros_context):
    node = PlantSimNode(context=ros_context[0], parameter_overrides=[
        Parameter('duration_s', value=100.0), Parameter('faults.thruster', value=2),
        Parameter('faults.time_s', value=0.0)])
    p = StandIn(ros_context[0], node, probe_name='safety_probe')
    try:
        pub = p.publisher('thrust', Float64MultiArray)
        assert p.spin_until(p.matched)
        u = np.full(8, 100.0)
        without = u.copy()
        without[2] = 0.0
        np.testing.assert_array_equal(node.applied_wrench(u), without @ node.b.T)
        pub.publish(array_msg(np.full(8, 600.0), 'thrusters:x'))
        assert p.spin_until(lambda: node.diag.value('dropped.thrust_limit', 0) == 1)
        pub.publish(array_msg(np.full(8, 400.0), 'thrusters:x'))
        assert p.spin_until(lambda: node.held[1] is not None)
        assert np.all(node.held[0] == 400.0)                    # the good one is held
    finally:
        p.close()


def test_allocator_skips_a_late_command_but_never_a_stop(ros_context):
    """Real time: a non-zero command stamped 300 ms before the node's clock (it waited in a
    queue past the grace time: late_timeout_periods 20) gives no thrust, counted, WARN; a
    fresh one is allocated; a late zero wrench (the controller's stop command, stamped with its
    last state's stamp + 1) still gives zero thrust at once."""
    node = AllocatorNode(context=ros_context[0])
    p = StandIn(ros_context[0], node, probe_name='safety_probe')
    try:
        pub = p.publisher('wrench_command', WrenchStamped)
        p.listen('wrench_achieved', WrenchStamped)
        assert p.spin_until(p.matched)
        tau = np.array([40.0, 30.0, 20.0, 5.0, 4.0, 3.0])

        def now():
            return node.get_clock().now().nanoseconds

        def answers(n):
            return [m for m in p.messages('wrench_achieved') if np.any(wrench_to_vec6(m))][n:]

        before = len(answers(0))            # the watchdog's zeros before the first command
        pub.publish(vec6_to_wrench(tau, now() - 300_000_000))
        assert p.spin_until(lambda: node.diag.value('late_commands') == 1)
        assert len(answers(0)) == before and node.diag.value('commands') is None
        assert node.has_fault('late') and 'ms old' in node.diag.message
        for _ in range(20):         # a fresh command (one the VM holds up 200 ms is late too)
            fresh = now()
            pub.publish(vec6_to_wrench(tau, fresh))
            if p.spin_until(lambda: node.diag.value('commands') == 1, timeout=0.1):
                break
        assert node.diag.value('commands') == 1
        assert p.spin_until(lambda: len(answers(0)) == 1)
        np.testing.assert_allclose(wrench_to_vec6(answers(0)[0]), tau, atol=1e-9)
        assert not node.has_fault('late')
        count = len(p.messages('wrench_achieved'))
        time.sleep(0.25)               # the stop: stamped after the last command, 250 ms old
        pub.publish(vec6_to_wrench(np.zeros(6), fresh + 1))
        assert p.spin_until(lambda: node.diag.value('commands') == 2)
        assert p.spin_until(lambda: len(p.messages('wrench_achieved')) > count)
        assert not np.any(wrench_to_vec6(p.messages('wrench_achieved')[count]))
    finally:
        p.close()


def test_controller_skips_a_late_state(ros_context):
    """Real time: a state (pose + twist) stamped 300 ms before the controller's clock (past
    the grace time) gives no command (late_states counted, WARN 'ms old'); the same state
    stamped now does."""
    from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
    from auv_ppsmc.nodes.controller import ControllerNode
    from auv_ppsmc.ros.convert import eta_to_pose, vec6_to_accel, vec6_to_twist
    node = ControllerNode(context=ros_context[0])
    p = StandIn(ros_context[0], node, probe_name='safety_probe')
    try:
        keys = {'reference_pose': PoseStamped, 'reference_twist': TwistStamped,
                'reference_accel': AccelStamped, 'estimate': WrenchStamped,
                'pose': PoseStamped, 'twist': TwistStamped}
        pubs = {k: p.publisher(k, t) for k, t in keys.items()}
        p.listen('wrench_command', WrenchStamped)
        assert p.spin_until(p.matched)
        eta, zero = np.array([2.0, 4.0, 1.0, 0.1, 0.2, 0.3]), np.zeros(6)

        def send(stamp, keys):
            make = {'reference_pose': lambda: eta_to_pose(zero, stamp),
                    'reference_twist': lambda: vec6_to_twist(zero, stamp, 'map_ned'),
                    'reference_accel': lambda: vec6_to_accel(zero, stamp),
                    'estimate': lambda: vec6_to_wrench(zero, stamp),
                    'pose': lambda: eta_to_pose(eta, stamp),
                    'twist': lambda: vec6_to_twist(zero, stamp)}
            for key in keys:
                pubs[key].publish(make[key]())

        now = node.get_clock().now().nanoseconds
        send(now, ('reference_pose', 'reference_twist', 'reference_accel', 'estimate'))
        p.spin_until(lambda: False, timeout=0.2)
        assert node.latest == {}     # real time: they wake nobody, a complete state takes them
        assert p.spin_until(lambda: node.poll_inputs() or len(node.latest) == 4)
        send(now - 300_000_000, ('pose', 'twist'))
        assert p.spin_until(lambda: node.diag.value('late_states') == 2)
        p.spin_until(lambda: p.messages('wrench_command'), timeout=0.2)
        assert not p.messages('wrench_command')
        assert node.has_fault('late') and 'ms old' in node.diag.message
        for _ in range(20):         # fresh inputs again, then the state, as a stream (one
            send(node.get_clock().now().nanoseconds, keys)  # held up 200 ms is late)
            if p.spin_until(lambda: p.messages('wrench_command'), timeout=0.1):
                break
        assert p.messages('wrench_command')
        assert np.any(wrench_to_vec6(p.messages('wrench_command')[0]))
        assert not node.has_fault('late')
    finally:
        p.close()
