"""The input checks of every graph subscription (auv_ppsmc.ros.validate), message by message,
and in a node: a bad message is dropped, counted by reason and named in a WARN status."""

import math
import random
import struct

from geometry_msgs.msg import PoseStamped, TwistStamped
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.config import load_settings
from auv_ppsmc.core.frames import quaternion_of_angles
from auv_ppsmc.ros import validate, wire
from auv_ppsmc.ros.convert import eta_to_pose, vec6_to_twist, vec6_to_wrench
from auv_ppsmc.ros.validate import InputValidator

S = 1_000_000_000
NOW = 100 * S
ETA = np.array([2.0, 4.0, 1.0, 0.1, 0.2, 0.3])


@pytest.fixture
def checker():
    return InputValidator(load_settings([]))


def test_good_messages_pass_and_stamps_must_increase(checker):
    assert checker.check('pose', eta_to_pose(ETA, 10 * S), NOW) is None
    assert checker.check('twist', vec6_to_twist(np.ones(6), 10 * S), NOW) is None  # own topic
    assert checker.check('pose', eta_to_pose(ETA, 10 * S), NOW) == validate.DUPLICATE
    assert checker.check('pose', eta_to_pose(ETA, 9 * S), NOW) == validate.OUT_OF_ORDER
    assert checker.check('pose', eta_to_pose(ETA, 11 * S), NOW) is None
    assert checker.check('thrust', Float64MultiArray(data=[1.0] * 8), NOW) is None


@pytest.mark.parametrize('field, value, reason', [
    ('x', math.nan, validate.NON_FINITE),
    ('x', math.inf, validate.NON_FINITE),
    ('x', -2e6, validate.MAGNITUDE),
])
def test_bad_numbers(checker, field, value, reason):
    pose = eta_to_pose(ETA, 10 * S)
    setattr(pose.pose.position, field, value)
    assert checker.check('pose', pose, NOW) == reason
    wrench = vec6_to_wrench(np.ones(6), 10 * S)
    wrench.wrench.torque.z = value
    assert checker.check('wrench_command', wrench, NOW) == reason
    array = Float64MultiArray(data=[0.0] * 7 + [value])
    assert checker.check('thrust', array, NOW) == reason
    assert checker.last_stamp == {}                     # nothing accepted, nothing remembered


NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-3e6, 3e6),
                   st.floats(-1.5, 1.5), st.sampled_from([1e308, -1e308, 0.5, 1.0]))
MESSAGE = st.tuples(st.booleans(), st.lists(NUMBER, min_size=7, max_size=7),
                    st.integers(-2, 150), st.integers(0, 2 * S))


def _message(is_pose, values, sec, nanosec):
    if is_pose:
        msg = PoseStamped()
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = values
    else:
        msg = TwistStamped()
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = values[:6]
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


@settings(max_examples=300, deadline=None)
@given(st.lists(MESSAGE, min_size=1, max_size=5))
def test_check_sample_of_the_bytes_gives_what_check_gives_of_the_message(messages):
    """The per-message path (decoded CDR, GraphNode.subscribe) drops exactly what the check of
    the message object drops, for the same reason, in a sequence (stamps remembered)."""
    settings_ = load_settings([])
    on_objects, on_samples = InputValidator(settings_), InputValidator(settings_)
    for is_pose, values, sec, nanosec in messages:
        msg = _message(is_pose, values, sec, nanosec)
        key = 'pose' if is_pose else 'twist'
        sample = wire.decode_stamped(serialize_message(msg), 7 if is_pose else 6)
        assert (on_samples.check_sample(key, sample, NOW, is_pose)
                == on_objects.check(key, msg, NOW))
    assert on_samples.last_stamp == on_objects.last_stamp


def test_quaternion_and_pitch(checker):
    pose = eta_to_pose(ETA, 10 * S)
    pose.pose.orientation.w *= 1.01
    assert checker.check('pose', pose, NOW) == validate.QUATERNION
    slightly = eta_to_pose(ETA, 10 * S)
    slightly.pose.orientation.w += 1e-5                 # within the tolerance: accepted
    assert checker.check('pose', slightly, NOW) is None
    for pitch in (math.pi / 2, -math.pi / 2, math.pi / 2 - 0.05):
        assert checker.check('pose', eta_to_pose([0, 0, 0, 0.3, pitch, 1.0], 20 * S),
                             NOW) == validate.PITCH
    assert checker.check('pose', eta_to_pose([0, 0, 0, 0.3, math.pi / 2 - 0.15, 1.0], 20 * S),
                         NOW) is None


def test_stamps_invalid_and_future(checker):
    pose = eta_to_pose(ETA, 10 * S)
    pose.header.stamp.nanosec = S
    assert checker.check('pose', pose, NOW) == validate.INVALID_STAMP
    pose.header.stamp.sec, pose.header.stamp.nanosec = -1, 0
    assert checker.check('pose', pose, NOW) == validate.INVALID_STAMP
    assert checker.check('pose', eta_to_pose(ETA, NOW + S), NOW) == validate.FUTURE
    assert checker.check('pose', eta_to_pose(ETA, NOW + S // 4), NOW) is None
    assert checker.check('twist', vec6_to_twist(np.ones(6), NOW + S), 0) is None  # no clock yet


def test_bounds_follow_the_settings(checker):
    big = vec6_to_twist(np.full(6, 5e3), 10 * S)
    assert checker.check('twist', big, NOW) is None
    checker.configure(load_settings([], ['input.max_abs=1000.0', 'input.max_future_s=0.0']))
    assert checker.check('twist', vec6_to_twist(np.full(6, 5e3), 11 * S), NOW) == \
        validate.MAGNITUDE
    assert checker.check('twist', vec6_to_twist(np.ones(6), NOW + 100 * S), NOW) is None


def test_node_drops_and_names_each_kind(ros_context):
    """In a node: the callback never sees a bad message; counters by topic and reason; the
    WARN message names what was dropped and how often."""
    import rclpy
    from auv_ppsmc.nodes.reference import ReferenceNode
    from auv_ppsmc.ros import topics
    from auv_ppsmc.ros.node_util import create_executor
    context, _ = ros_context
    node = ReferenceNode(context=context)
    probe = rclpy.create_node('probe', context=context)
    executor = create_executor(context)
    for n in (node, probe):
        executor.add_node(n)
    pub = probe.create_publisher(PoseStamped, topics.name('pose'), topics.data_qos())
    answers = []
    probe.create_subscription(PoseStamped, topics.name('reference_pose'), answers.append,
                              topics.data_qos())
    try:
        end = 100
        while pub.get_subscription_count() < 1 or probe.count_publishers(
                topics.name('reference_pose')) < 1:
            executor.spin_once(timeout_sec=0.05)
            end -= 1
            assert end > 0, 'no match'
        now = probe.get_clock().now().nanoseconds
        bad_q = eta_to_pose(ETA, now - 3 * S)
        bad_q.pose.orientation.x += 0.5
        sent = [eta_to_pose(ETA, now - 5 * S), bad_q, eta_to_pose(ETA, now - 5 * S),
                eta_to_pose(ETA, now - 6 * S), eta_to_pose(ETA, now + 60 * S),
                eta_to_pose([0, 0, 0, 0, 1.55, 0], now - 2 * S), eta_to_pose(ETA, now - S)]
        for msg in sent:
            pub.publish(msg)
        for _ in range(200):
            executor.spin_once(timeout_sec=0.01)
            if node.diag.value('received.pose', 0) == len(sent) and len(answers) == 2:
                break
        d = node.diag
        assert d.value('received.pose') == 7 and d.value('dropped.pose') == 5
        assert len(answers) == 2                        # the two good poses only
        for slug in ('quaternion', 'duplicate', 'out_of_order', 'future', 'pitch'):
            assert d.value(f'dropped.{slug}') == 1, slug
        assert d.level[0] == 1
        assert 'dropped non-unit quaternion /auv/pose (x1)' in d.message
        assert 'dropped pitch near +-90 deg /auv/pose (x1)' in d.message
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def _stream(rng, count):
    """``count`` stamped messages as a subscription may get them, drawn with ``rng``: mostly
    good ones with the frame before, and now and then a bad number, a non-unit quaternion or a
    pitch near 90 deg, a repeated, older or future stamp, another frame, big endian, cut short.
    Yields (is_pose, CDR bytes)."""
    stamp, frame = NOW - S // 2, 'map_ned'
    for _ in range(count):
        is_pose = rng.random() < 0.5
        values = [rng.uniform(-1.5, 1.5) for _ in range(3)] + list(quaternion_of_angles(
            rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3.0, 3.0)))
        bad = rng.random()
        if bad < 0.04:
            values[rng.randrange(7)] = rng.choice([math.nan, math.inf, -math.inf])
        elif bad < 0.08:
            values[rng.randrange(7)] = rng.choice([2.5, -3e6, 1e300])
        elif bad < 0.11:
            values[3 + rng.randrange(4)] *= 1.01
        elif bad < 0.13:
            values[3:] = quaternion_of_angles(0.1, math.pi / 2 - 0.01, 0.2)
        step = rng.random()
        stamp += (0 if step < 0.06 else -S // 100 if step < 0.1 else
                  80 * S if step < 0.12 else S // 100)
        if rng.random() < 0.05:
            frame = rng.choice(['map_ned', 'map_enu', 'base_link_frd', '', 'm'])
        sec, nanosec = divmod(stamp, S)
        if rng.random() < 0.03:
            sec, nanosec = rng.choice([(-1, 0), (sec, S + 5)])
        n = 7 if is_pose else 6
        if rng.random() < 0.05:
            body = struct.pack(f'>iII{len(frame) + 1}s', sec, nanosec, len(frame) + 1,
                               frame.encode() + b'\x00')
            data = b'\x00\x00\x00\x00' + body + b'\x00' * ((-len(body)) % 8) + struct.pack(
                f'>{n}d', *values[:n])
        else:
            msg = _message(is_pose, values, sec, nanosec)
            msg.header.frame_id = frame
            data = serialize_message(msg)
        if rng.random() < 0.04:
            data = data[:rng.randrange(len(data))]
        if stamp > NOW + 40 * S:
            stamp = NOW - S // 2 + rng.randrange(S)     # back to stamps in the past
        yield is_pose, data


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([1e6, 2.0]))
def test_a_subscription_passes_and_drops_what_decode_and_check_sample_do(
        stream_node, seed, max_abs):
    """A GraphNode's stamped subscription (its one-function path for the common message)
    hands the callback exactly the samples, and drops exactly the messages for the same
    reasons, as decoding each with wire.decode_stamped and checking it with check_sample,
    over a stream of 300 whose frames, byte order, numbers and stamps change."""
    node, seen = stream_node
    overrides = [f'input.max_abs={max_abs}']
    node.validator.configure(load_settings([], overrides))
    node.validator.last_stamp.clear()
    oracle = InputValidator(load_settings([], overrides))
    outcomes = set()
    for is_pose, data in _stream(random.Random(seed), 300):
        key, n = ('pose', 7) if is_pose else ('twist', 6)
        try:
            sample = wire.decode_stamped(data, n)
            expected = oracle.check_sample(key, sample, NOW, is_pose) or sample
        except wire.WireError:
            expected = validate.MALFORMED
        seen.clear()
        node.callbacks[key](data)
        assert seen == [expected]
        outcomes.add(expected if isinstance(expected, str) else 'passed')
    assert node.validator.last_stamp == oracle.last_stamp
    assert len(outcomes) >= 8                       # the stream met most of the cases


@pytest.fixture
def stream_node(ros_context):
    """A GraphNode with a pose and a twist subscription whose callbacks and drops land in a
    list, its clock fixed at NOW."""
    from auv_ppsmc.ros.graph_node import GraphNode
    seen = []

    class StreamNode(GraphNode):
        def __init__(self, **kwargs):
            super().__init__('stream_probe', ['rate_hz'], **kwargs)
            self.now_ns = lambda: NOW
            for key, msg_type in (('pose', PoseStamped), ('twist', TwistStamped)):
                self.subscribe(key, msg_type, seen.append)
            self.callbacks = {s.topic_name.rsplit('/', 1)[-1]: s.callback
                              for s in self.subscriptions}

        def drop(self, key, why):
            seen.append(why)

    node = StreamNode(context=ros_context[0])
    try:
        yield node, seen
    finally:
        node.destroy_node()
