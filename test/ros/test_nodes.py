"""Each graph node on its own, in-process, on an isolated context and domain.

A probe node in the same context plays the rest of the graph: it publishes the node's inputs
(NaN ones too), collects its outputs and its ``/diagnostics`` statuses, and sets parameters
through the standard services with ``AsyncParameterClient``. The nodes run in real-time mode
(``use_sim_time`` false) unless a test says otherwise.
"""

import math
import time

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.nodes.allocator import AllocatorNode
from auv_ppsmc.nodes.controller import ControllerNode
from auv_ppsmc.nodes.observer import ObserverNode
from auv_ppsmc.nodes.plant_sim import PlantSimNode
from auv_ppsmc.nodes.reference import ReferenceNode
from auv_ppsmc.ros import topics
from auv_ppsmc.ros.convert import (array_from_msg, eta_to_pose, stamp_to_ns, vec6_to_accel,
                                   vec6_to_twist, vec6_to_wrench, wrench_to_vec6)
from auv_ppsmc.ros.joins import StampJoin
from auv_ppsmc.ros.validate import peak_magnitude

pytestmark = pytest.mark.timeout(90)

OK, WARN, ERROR = 0, 1, 2
PERIOD = 0.01
ETA = np.array([2.0, 4.0, 1.0, 0.1, 0.2, 0.3])
NU = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.05])
NAN6 = np.full(6, np.nan)


def now_ns(h):
    return h.probe.get_clock().now().nanoseconds


def state_msgs(stamp, eta=ETA, nu=NU):
    return eta_to_pose(eta, stamp), vec6_to_twist(nu, stamp)


def nan_pose(stamp):
    msg = eta_to_pose(ETA, stamp)
    msg.pose.position.y = math.nan
    return msg


def all_finite(h, key):
    return all(math.isfinite(peak_magnitude(m)) for m in h.messages(key))

# --- reference -------------------------------------------------------------------------------


def test_reference_answers_each_pose_and_drops_nan(harness):
    h = harness(ReferenceNode)
    for key, t in (('reference_pose', PoseStamped), ('reference_twist', TwistStamped),
                   ('reference_accel', AccelStamped)):
        h.listen(key, t)
    h.publish('pose', eta_to_pose(ETA, 1))
    h.wait_matched()
    h.received['reference_pose'].clear()
    h.publish('pose', nan_pose(5_000_000_000))
    assert h.spin_until(lambda: h.node.diag.value('dropped.pose', 0) == 1)
    assert h.level == WARN
    h.publish('pose', eta_to_pose(ETA, 6_000_000_000))
    assert h.spin_until(lambda: len(h.received['reference_accel']) >= 1)
    h.spin_for(0.1)
    stamps = [stamp_to_ns(m.header.stamp) for m in h.messages('reference_pose')]
    assert 5_000_000_000 not in stamps and 6_000_000_000 in stamps
    assert all(all_finite(h, k) for k in h.received)


def test_reference_live_change_takes_effect(harness):
    h = harness(ReferenceNode, reference__helix__z0=3.0)
    h.listen('reference_pose', PoseStamped)
    h.publish('pose', eta_to_pose(ETA, 1_000_000_000))
    h.wait_matched()
    results = h.set_parameters(Parameter('reference.helix.z0', value=7.0))
    assert results[0].successful, results[0].reason
    refused = h.set_parameters(Parameter('reference.helix.radius', value=-1.0))
    assert not refused[0].successful and 'radius' in refused[0].reason
    h.received['reference_pose'].clear()
    h.publish('pose', eta_to_pose(ETA, 2_000_000_000))      # a new stamp, not a duplicate
    assert h.spin_until(lambda: h.received['reference_pose'])
    t = (2_000_000_000 - h.node.origin_ns) * 1e-9       # origin: the first pose delivered
    z_rate = h.node.settings['reference.helix.z_rate']
    assert h.messages('reference_pose')[0].pose.position.z == pytest.approx(7.0 + z_rate * t)
    assert h.node.settings['reference.helix.radius'] == 2.0

# --- observer --------------------------------------------------------------------------------


def match_observer(h):
    """A first state and wrench (stamp 1 ns) until the observer's topics are matched."""
    pose, twist = state_msgs(1)
    h.publish('pose', pose)
    h.publish('twist', twist)
    h.publish('wrench_achieved', vec6_to_wrench(np.zeros(6), 1))
    h.wait_matched()


def test_observer_drops_nan_and_estimates_on_each_state(harness):
    h = harness(ObserverNode)
    h.listen('estimate', WrenchStamped)
    h.listen('observer_state', Float64MultiArray)
    match_observer(h)
    pose, twist = state_msgs(2)                      # a new stamp: a repeated one is dropped
    h.publish('pose', pose)
    h.publish('twist', twist)
    assert h.spin_until(lambda: h.received['estimate'])
    h.spin_for(0.05)
    h.received['estimate'].clear()
    t0 = now_ns(h)
    for k in range(20):
        stamp = t0 + int(k * PERIOD * 1e9)
        pose, twist = state_msgs(stamp, ETA + 0.001 * k, NU)
        if k == 10:
            twist = vec6_to_twist(NAN6, stamp)
        h.publish('wrench_achieved', vec6_to_wrench(np.full(6, 5.0), stamp - 1000))
        h.publish('pose', pose)
        h.publish('twist', twist)
        h.spin_for(PERIOD)
    assert h.spin_until(lambda: h.node.diag.value('dropped.twist', 0) == 1)
    assert h.level == WARN
    assert h.spin_until(lambda: len(h.received['estimate']) >= 19)
    assert len(h.received['estimate']) == 19       # the state with the NaN twist: no estimate
    assert all_finite(h, 'estimate') and all_finite(h, 'observer_state')
    assert len(array_from_msg(h.messages('observer_state')[-1])) == 48


def test_observer_with_the_estimator_publishes_the_state_and_the_estimate_per_state(harness):
    """estimator.enabled: each measured state gives an estimated pose and twist and an
    estimate, all stamped like it and finite."""
    h = harness(ObserverNode, **{'estimator.enabled': True})
    for key, cls in (('state_pose', PoseStamped), ('state_twist', TwistStamped),
                     ('estimate', WrenchStamped)):
        h.listen(key, cls)
    match_observer(h)
    assert h.spin_until(lambda: h.received['state_twist'] and h.received['estimate'])
    h.spin_for(0.05)
    for key in ('state_pose', 'state_twist', 'estimate'):
        h.received[key].clear()
    t0 = now_ns(h) - int(0.3e9)
    stamps = [t0 + int(k * PERIOD * 1e9) for k in range(10)]
    for k, stamp in enumerate(stamps):
        pose, twist = state_msgs(stamp, ETA + 0.001 * k, NU)
        h.publish('wrench_achieved', vec6_to_wrench(np.full(6, 5.0), stamp - 1000))
        h.publish('pose', pose)
        h.publish('twist', twist)
        h.spin_for(PERIOD)
    assert h.spin_until(lambda: all(len(h.received[k]) >= 10 for k in (
        'state_pose', 'state_twist', 'estimate')))
    for key in ('state_pose', 'state_twist', 'estimate'):
        assert [stamp_to_ns(m.header.stamp) for m in h.messages(key)] == stamps, key
        assert all_finite(h, key)


def test_observer_with_the_estimator_one_kernel_call_publishes_the_general_paths_bytes(harness):
    """Real time with the estimator: a state one period after the last takes one kernel call
    (Aftsmdo.step_measured, rows ESTIMATED); the state estimate and the estimate it publishes
    are the bytes of the general path (numpy conversions, Aftsmdo.step), tick for tick, over
    a stream with a reset and a three-period gap (which both take the general path)."""
    nodes = [harness(ObserverNode, **{'estimator.enabled': True}).node for _ in range(2)]
    calls = [0, 0]
    for i, node in enumerate(nodes):
        node.sent = []
        node.send = lambda key, pub, data, node=node: node.sent.append((key, data))
        one_call = node._one_call

        def counted(stamp, tau, i=i, one_call=one_call):
            dt = one_call(stamp, tau)
            calls[i] += bool(dt)
            return dt if i == 0 else None      # node 1: the general path throughout
        node._one_call = counted
    rng = np.random.default_rng(3)
    ticks = list(range(40)) + list(range(43, 80))
    eta, nu = ETA.copy(), NU.copy()
    for k in ticks:
        stamp = 10**9 + int(k * PERIOD * 1e9)
        eta, nu = eta + PERIOD * nu, nu + rng.normal(0, 0.01, 6)
        tau = None if k == 20 else tuple(20 * np.sin(0.1 * k + np.arange(6)))
        for node in nodes:
            node._process((stamp, tuple(eta), tuple(nu)), tau)
    assert calls[0] == len(ticks) - 3            # all but the first, the reset and the gap
    assert calls[1] == calls[0]
    keys = [key for key, _ in nodes[0].sent]
    assert keys.count('estimate') == len(ticks) and keys.count('state_pose') == len(ticks)
    assert nodes[0].sent == nodes[1].sent


def test_observer_bridges_a_short_gap_and_resets_after_a_long_one(harness):
    """Real time: a gap of 6 periods in the states (a stalled process, within the grace time)
    is integrated in one-period steps (bridged_gaps, no reset, the estimate carries on); a gap
    15 periods past the grace time restarts the observer (resets)."""
    h = harness(ObserverNode)
    h.listen('estimate', WrenchStamped)
    match_observer(h)
    grace = int(h.node.stale_timeout_periods)
    t0 = now_ns(h) - int(0.7e9)                 # stamps in the past: none from the future
    ticks = list(range(10)) + [16, 17] + [17 + grace + 15, 18 + grace + 15]
    counts = []
    for k in ticks:
        stamp = t0 + int(k * PERIOD * 1e9)
        pose, twist = state_msgs(stamp, ETA + 0.001 * k, NU)
        h.publish('wrench_achieved', vec6_to_wrench(np.full(6, 5.0), stamp - 1000))
        h.publish('pose', pose)
        h.publish('twist', twist)
        n = len(h.received['estimate'])
        assert h.spin_until(lambda: len(h.received['estimate']) > n)
        counts.append((h.node.diag.value('bridged_gaps', 0), h.node.diag.value('resets', 0)))
    assert counts[10][0] == 1 and counts[10][1] == counts[9][1]       # 6 periods: bridged
    assert counts[12][0] == 1 and counts[12][1] == counts[11][1] + 1  # 40 periods: reset
    assert all_finite(h, 'estimate')


def test_observer_live_gain_change_keeps_state(harness):
    h = harness(ObserverNode)
    h.listen('estimate', WrenchStamped)
    state = h.node.observer.state
    results = h.set_parameters(Parameter('observer.lambda3', value=3.0))
    assert results[0].successful, results[0].reason
    assert h.node.observer.gains.lambda3 == 3.0 and h.node.observer.state is state
    bad = h.set_parameters(Parameter('observer.l1', value=1.5))
    assert not bad[0].successful and 'l1' in bad[0].reason
    assert h.node.settings['observer.l1'] == 0.9

# --- controller ------------------------------------------------------------------------------


def feed_controller(h, stamp, eta=ETA, nu=NU, estimate=True):
    h.publish('reference_pose', eta_to_pose(np.zeros(6), stamp))
    h.publish('reference_twist', vec6_to_twist(np.zeros(6), stamp, 'map_ned'))
    h.publish('reference_accel', vec6_to_accel(np.zeros(6), stamp))
    if estimate:
        h.publish('estimate', vec6_to_wrench(np.zeros(6), stamp))
    pose, twist = state_msgs(stamp, eta, nu)
    h.publish('pose', pose)
    h.publish('twist', twist)


def run_controller(h, seconds, **kw):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        feed_controller(h, now_ns(h), **kw)
        h.spin_for(PERIOD)


def test_controller_stops_when_the_state_is_stale_and_resumes(harness):
    h = harness(ControllerNode)
    h.listen('wrench_command', WrenchStamped)
    feed_controller(h, now_ns(h))
    h.wait_matched()
    run_controller(h, 0.5)
    assert len(h.received['wrench_command']) > 20
    assert h.level == OK, h.node.diag.message
    resets = h.node.diag.value('resets')
    assert resets == 0                                        # the first start is no reset
    stops = h.node.diag.value('stop_commands', 0)
    assert h.spin_until(lambda: h.level == ERROR, 5.0), h.node.diag.message
    assert 'state stale' in h.node.diag.message
    assert h.spin_until(lambda: h.node.diag.value('stop_commands', 0) == stops + 1
                        and not np.any(wrench_to_vec6(h.messages('wrench_command')[-1])), 1.0)
    count = len(h.received['wrench_command'])                # ... the last one: a zero stop
    h.spin_for(0.2)
    assert len(h.received['wrench_command']) == count        # no command while stale
    run_controller(h, 0.3)
    assert len(h.received['wrench_command']) > count + 10
    assert h.level == OK
    assert h.node.diag.value('resets') == resets + 1            # PP-SMC funnels restarted
    assert all_finite(h, 'wrench_command')


def test_controller_bridges_a_gap_within_the_grace_time(harness):
    """A gap in the states shorter than the grace time (an overrun) is no outage: no stop,
    no ERROR, no transient restart; the commands go on with the next state."""
    h = harness(ControllerNode, stale_timeout_periods=30.0)
    h.listen('wrench_command', WrenchStamped)
    feed_controller(h, now_ns(h))
    h.wait_matched()
    run_controller(h, 0.3)
    count = len(h.received['wrench_command'])
    h.spin_for(0.05)                          # 5 periods without a state (grace: 30)
    run_controller(h, 0.2)
    assert len(h.received['wrench_command']) > count
    assert h.node.diag.value('resets') == 0 and h.node.diag.value('stop_commands', 0) == 0
    assert h.node.diag.value('stale_events', 0) == 0 and h.level == OK


def test_controller_drops_nan_state_and_never_outputs_nan(harness):
    h = harness(ControllerNode)
    h.listen('wrench_command', WrenchStamped)
    h.listen('sliding', Float64MultiArray)
    feed_controller(h, now_ns(h))
    h.wait_matched()
    run_controller(h, 0.2)
    run_controller(h, 0.1, eta=np.full(6, np.nan))
    assert h.node.diag.value('dropped.pose', 0) > 0
    assert h.node.has_fault('dropped') and h.level >= WARN     # (and ERROR: no valid state)
    assert 'dropped non-finite /auv/pose' in h.node.diag.message
    run_controller(h, 0.1)
    assert all_finite(h, 'wrench_command') and all_finite(h, 'sliding')
    label = h.messages('sliding')[-1].layout.dim[0].label
    assert label.startswith('sliding:s1.x,s1.y')


def test_controller_refuses_an_unstable_gain_under_policy_refuse(harness):
    h = harness(ControllerNode, stability__policy='refuse')
    before = list(h.node.settings['ppsmc.k1'])
    ok = h.set_parameters(Parameter('ppsmc.k2', value=[0.2] * 6))
    assert ok[0].successful, ok[0].reason
    assert list(h.node.law.gains.k2) == [0.2] * 6
    bad = h.set_parameters(Parameter('ppsmc.k1', value=[1.0] * 6))
    assert not bad[0].successful
    assert 'UNSTABLE' in bad[0].reason and 'refuse' in bad[0].reason
    assert list(h.node.settings['ppsmc.k1']) == before
    assert list(h.node.law.gains.k1) == before
    assert list(h.node.get_parameter('ppsmc.k1').value) == before


def test_controller_warns_on_an_unstable_gain_under_policy_warn(harness):
    h = harness(ControllerNode)
    ok = h.set_parameters(Parameter('ppsmc.k1', value=[1.0] * 6))
    assert ok[0].successful
    assert h.level == WARN and 'UNSTABLE' in h.node.diag.message

# --- allocator -------------------------------------------------------------------------------


def test_allocator_zero_thrust_when_stale_and_recovery(harness):
    h = harness(AllocatorNode)
    h.listen('thrust', Float64MultiArray)
    h.publish('wrench_command', vec6_to_wrench(np.zeros(6), 1))
    h.wait_matched()
    assert h.spin_until(lambda: len(h.received['thrust']) > 3)    # zero thrust before commands
    assert not np.any(array_from_msg(h.messages('thrust')[-1]))
    tau = np.array([50.0, 0, 0, 0, 0, 0])
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        h.publish('wrench_command', vec6_to_wrench(tau, now_ns(h)))
        h.spin_for(PERIOD)
    assert h.level == OK
    assert np.any(array_from_msg(h.messages('thrust')[-1]))
    count = len(h.received['thrust'])
    events = h.node.diag.value('stale_events', 0)
    assert h.spin_until(lambda: h.level == ERROR, 5.0)
    assert 'stale' in h.node.diag.message
    h.spin_for(0.1)
    after = [array_from_msg(m) for m in h.messages('thrust')[count:]]
    assert after and not any(np.any(u) for u in after)       # past the grace time: only zero
    assert h.node.diag.value('stale_events') == events + 1
    h.publish('wrench_command', vec6_to_wrench(tau, now_ns(h)))
    assert h.spin_until(lambda: h.level == OK, 1.0)
    assert all_finite(h, 'thrust')


def test_allocator_drops_nan_command(harness):
    h = harness(AllocatorNode, lockstep=True)      # no watchdog: only answers to commands
    h.listen('thrust', Float64MultiArray)
    h.listen('wrench_achieved', WrenchStamped)
    h.publish('wrench_command', vec6_to_wrench(np.ones(6), 1))
    h.wait_matched()
    h.spin_until(lambda: h.received['thrust'])
    count = len(h.received['thrust'])
    h.publish('wrench_command', vec6_to_wrench(NAN6, 2))
    assert h.spin_until(lambda: h.node.diag.value('dropped.wrench_command', 0) == 1)
    h.spin_for(0.1)
    assert len(h.received['thrust']) == count and h.level == WARN
    assert all_finite(h, 'thrust') and all_finite(h, 'wrench_achieved')


def test_allocator_failed_thruster_live(harness):
    h = harness(AllocatorNode, lockstep=True)
    h.listen('thrust', Float64MultiArray)
    h.publish('wrench_command', vec6_to_wrench(np.ones(6), 1))
    h.wait_matched()
    failed = [False] * 8
    failed[2] = True
    results = h.set_parameters(Parameter('thrusters.failed', value=failed))
    assert results[0].successful, results[0].reason
    bad = h.set_parameters(Parameter('thrusters.failed', value=[True] * 3))
    assert not bad[0].successful and 'failed' in bad[0].reason
    h.received['thrust'].clear()
    h.publish('wrench_command', vec6_to_wrench(np.array([30.0, 20, 10, 1, 2, 3]), 2))
    assert h.spin_until(lambda: h.received['thrust'])
    u = array_from_msg(h.messages('thrust')[0])
    assert u[2] == 0.0 and np.count_nonzero(u) == 7

# --- plant_sim -------------------------------------------------------------------------------


def test_plant_sim_real_time_publishes_and_applies_failures(harness):
    h = harness(PlantSimNode, duration_s=100.0)
    h.listen('pose', PoseStamped)
    h.listen('twist', TwistStamped)
    h.publish('thrust', Float64MultiArray())
    h.wait_matched()
    assert h.spin_until(lambda: len(h.received['pose']) > 20)
    pose_stamps = {stamp_to_ns(m.header.stamp) for m in h.messages('pose')}
    assert all(stamp_to_ns(m.header.stamp) in pose_stamps for m in h.messages('twist')[-5:])
    h.publish('thrust', Float64MultiArray(data=[math.nan] * 8))
    assert h.spin_until(lambda: h.node.diag.value('dropped.thrust', 0) == 1)
    assert h.level == WARN
    results = h.set_parameters(Parameter('thrusters.failed', value=[True] + [False] * 7))
    assert results[0].successful
    assert h.node.failed[0]
    u = np.full(8, 10.0)
    assert h.node.applied_wrench(u)[0] == pytest.approx(h.node.applied_wrench(
        np.r_[0.0, u[1:]])[0])
    refused = h.set_parameters(Parameter('rate_hz', value=50.0))
    assert not refused[0].successful and 'rate_hz' in refused[0].reason
    assert all_finite(h, 'pose') and all_finite(h, 'twist')
    h.node.update_statistics()                 # the timer's periods, as /diagnostics has them
    values = {k: float(h.node.diag.value(k)) for k in (
        'period_ms_p50', 'period_ms_p99', 'period_ms_max', 'jitter_ms_p99', 'jitter_ms_max')}
    assert all(math.isfinite(v) and v >= 0 for v in values.values())
    assert values['period_ms_p50'] <= values['period_ms_p99'] <= values['period_ms_max'] + 0.01
    # more than 20 poses: at least 21 ticks, of which every one but the first ends a period
    assert h.node.diag.value('period_samples') == len(h.node.period) >= 20


def test_stamp_join_completes_in_order_and_retargets():
    join = StampJoin(('a', 'b', 'c'))
    assert join.add('a', 2, 'a2') == [] and join.add('a', 1, 'a1') == []
    assert join.add('b', 1, 'b1') == []
    assert join.add('c', 1, 'c1') == [(1, {'a': 'a1', 'b': 'b1', 'c': 'c1'})]
    assert join.add('b', 2, 'b2') == []
    assert join.retarget(('a', 'b')) == [(2, {'a': 'a2', 'b': 'b2'})]
    assert join.pending == {} and join.dropped == 0


def test_scenario_time_is_exact_on_the_tick_grid():
    dt = 0.01
    for k in (0, 1, 7, 100, 4500):
        stamp = topics.tick_stamp_ns(1_000_000_000, k, dt)
        assert topics.scenario_time(stamp, 1_000_000_000, dt) == k * dt
    assert topics.scenario_time(1_000_000_000 + 12_345, 1_000_000_000, dt) == 12_345 * 1e-9


def test_controller_lockstep_join_survives_a_live_observer_switch(harness):
    h = harness(ControllerNode, lockstep=True)
    h.listen('wrench_command', WrenchStamped)
    feed_controller(h, 1_000_000_000)
    h.wait_matched()
    assert h.spin_until(lambda: h.received['wrench_command'])
    stamp = 1_010_000_000
    feed_controller(h, stamp, estimate=False)       # the estimate of this tick never comes
    h.spin_for(0.2)
    assert len(h.received['wrench_command']) == 1
    results = h.set_parameters(Parameter('observer.enabled', value=False))
    assert results[0].successful, results[0].reason
    assert h.spin_until(lambda: len(h.received['wrench_command']) == 2)
    assert stamp_to_ns(h.messages('wrench_command')[-1].header.stamp) == stamp


def test_controller_carries_an_earlier_reference_to_the_state_stamp():
    """Real time: a reference stamped h = 10 ms before the state is moved along its own two
    derivatives (exact for a quadratic eta_d); h = 0 leaves it as it is; the PP-SMC's one-call
    path (``step_packed``) applies the same carry."""
    from auv_ppsmc import config
    from auv_ppsmc.core.controllers import make_controller
    from auv_ppsmc.core.vehicle import Vehicle
    from auv_ppsmc.nodes.controller import _reference_at
    eta_d, rate, accel = np.array([1.0, 2, 3, 0.1, 0.2, 0.3]), np.arange(6.0), np.full(6, 2.0)
    h = 0.01
    moved = _reference_at(h, eta_d, rate, accel)
    np.testing.assert_allclose(moved[0], eta_d + rate * h + accel * h * h / 2, rtol=1e-15)
    np.testing.assert_allclose(moved[1], rate + accel * h, rtol=1e-15)
    np.testing.assert_array_equal(moved[2], accel)
    same = _reference_at(0.0, eta_d, rate, accel)
    assert same[0] is eta_d and same[1] is rate
    settings = config.load_settings()
    packed_law, law = (make_controller(settings, Vehicle.nominal(settings)) for _ in range(2))
    eta, nu = eta_d + 0.05, np.full(6, 0.1)
    packed_law.reset(0.0)
    law.reset(0.0)
    tau, _ = packed_law.step_packed(1.0, h, np.array([eta, nu, eta_d, rate, accel,
                                                      np.zeros(6)]), False)
    expected, _ = law.step(1.0, eta, nu, moved, np.zeros(6))
    assert tau.tobytes() == expected.tobytes()


def test_a_publish_racing_the_shutdown_is_dropped_quietly(ros_context):
    """A watchdog firing after a signal shut the context down (the executor still running a
    callback): nothing sent, nothing raised (rclpy's error would be logged as FATAL)."""
    import rclpy
    context = ros_context[0]
    node = AllocatorNode(context=context)
    try:
        sent = node.diag.value('published.thrust', 0)
        rclpy.shutdown(context=context)
        node.command_stale()
        assert node.diag.value('published.thrust', 0) == sent
    finally:
        node.destroy_node()


def test_sliding_vector_is_six_floats_per_entry_with_nonfinite_as_zero():
    from auv_ppsmc.config import AXES
    from auv_ppsmc.nodes.controller import sliding_vector
    info = {'s1': np.array([1.0, np.nan, 2.0, np.inf, 4.0, 5.0]), 'lam': np.float64(0.5),
            'violation': np.array([False, True] * 3), 'restarts': np.arange(6)}
    label, values = sliding_vector(info)
    assert all(type(v) is float for v in values)
    assert values == [1.0, 0.0, 2.0, 0.0, 4.0, 5.0] + [0.5] * 6 + [0.0, 1.0] * 3 + \
        [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    names = label.split(':', 1)[1].split(',')
    assert names[:6] == [f's1.{a}' for a in AXES] and names[6] == f'lam.{AXES[0]}'
    assert len(names) == len(values)
