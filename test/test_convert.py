"""Round trips numpy <-> messages of auv_ppsmc.ros.convert, in both forms: message objects and
the CDR fast path (no ROS context needed)."""

import math

from geometry_msgs.msg import (AccelStamped, Pose, PoseStamped, PoseWithCovarianceStamped,
                               Quaternion, Twist, TwistStamped, WrenchStamped)
from hypothesis import example, given, strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from auv_ppsmc.core import frames
from auv_ppsmc.ros import convert, wire

#: ROS time as builtin_interfaces/Time holds it: int32 seconds, nanoseconds below 1e9.
STAMPS = st.integers(-2 ** 31 * 1_000_000_000, 2 ** 31 * 1_000_000_000 - 1)
#: Poses with the pitch away from +-pi/2 (J(eta) singular; the nodes drop those), yaw over
#: many turns.
ETA = st.tuples(*[st.floats(-1e6, 1e6)] * 3, st.floats(-math.pi + 1e-3, math.pi - 1e-3),
                st.floats(-1.5, 1.5), st.floats(-1e3, 1e3)).map(np.array)
FRAMES = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=20)
VEC6 = st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=6, max_size=6)


@given(ns=STAMPS)
@example(ns=0)
@example(ns=-1)
@example(ns=999_999_999)
@example(ns=-1_500_000_000)
def test_stamp_round_trip(ns):
    stamp = convert.ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert convert.stamp_to_ns(stamp) == ns


def test_clock_msg_carries_the_time():
    assert convert.stamp_to_ns(convert.clock_msg(3_000_000_123).clock) == 3_000_000_123


@given(eta=ETA, stamp=STAMPS)
def test_pose_round_trip_and_header(eta, stamp):
    msg = convert.eta_to_pose(eta, stamp)
    assert msg.header.frame_id == 'map_ned'
    assert convert.stamp_to_ns(msg.header.stamp) == stamp
    assert convert.quaternion_norm_error(msg) < 1e-12
    back = convert.pose_to_eta(msg, psi_hint=eta[5])
    np.testing.assert_array_equal(back[:3], eta[:3])
    np.testing.assert_allclose(back[3:], eta[3:], rtol=0, atol=1e-9)


@given(eta=ETA, stamp=STAMPS, frame=FRAMES)
def test_pose_bytes_are_the_pose_message(eta, stamp, frame):
    """The fast path (pose_bytes, eta_of) and the message path (eta_to_pose, pose_to_eta)
    give the same message and the same eta: rclpy reads our bytes as the message, we read
    rclpy's bytes as the pose."""
    ours = deserialize_message(convert.pose_bytes(eta, stamp, frame), PoseStamped)
    msg = convert.eta_to_pose(eta, stamp, frame)
    assert ours.header == msg.header and ours.pose.position == msg.pose.position
    q, r = ours.pose.orientation, msg.pose.orientation
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], [r.x, r.y, r.z, r.w], rtol=0, atol=1e-15)
    sample = wire.decode_stamped(serialize_message(msg), 7)
    assert (sample.stamp_ns, sample.frame) == (stamp, frame)
    np.testing.assert_allclose(convert.eta_of(sample, psi_hint=eta[5]),
                               convert.pose_to_eta(msg, psi_hint=eta[5]), rtol=0, atol=1e-12)


@given(cls=st.sampled_from([TwistStamped, AccelStamped, WrenchStamped]), values=VEC6,
       stamp=STAMPS, frame=FRAMES)
def test_vec6_bytes_are_the_vec6_message(cls, values, stamp, frame):
    to_msg, from_msg = {TwistStamped: (convert.vec6_to_twist, convert.twist_to_vec6),
                        AccelStamped: (convert.vec6_to_accel, convert.accel_to_vec6),
                        WrenchStamped: (convert.vec6_to_wrench, convert.wrench_to_vec6)}[cls]
    ours = deserialize_message(convert.vec6_bytes(values, stamp, frame), cls)
    assert ours.header == to_msg(values, stamp, frame).header
    np.testing.assert_array_equal(from_msg(ours), values)
    sample = wire.decode_stamped(serialize_message(to_msg(values, stamp, frame)), 6)
    np.testing.assert_array_equal(convert.vec6_of(sample), values)


@given(eta=ETA, values=VEC6, stamp=STAMPS, frame=FRAMES,
       form=st.sampled_from([list, tuple, np.array]))
def test_pose_and_vec6_bytes_of_any_form_are_the_encoders_bytes(eta, values, stamp, frame, form):
    """pose_bytes and vec6_bytes of six floats as a list, a tuple or an array, with an int or
    a numpy stamp, give the bytes of wire.encode_pose (with quaternion_of_angles) and
    wire.encode_vector6."""
    eta_f = [float(v) for v in eta]
    general_pose = wire.encode_pose(stamp, frame, eta_f[:3],
                                    frames.quaternion_of_angles(*eta_f[3:]))
    assert convert.pose_bytes(form(eta_f), stamp, frame) == general_pose
    assert convert.pose_bytes(form(eta_f), np.int64(stamp), frame) == general_pose
    general = wire.encode_vector6(stamp, frame, [float(v) for v in values])
    assert convert.vec6_bytes(form(values), stamp, frame) == general
    assert convert.vec6_bytes(form(values), np.int64(stamp), frame) == general


def test_pose_orientation_is_the_zyx_quaternion():
    # A pure yaw of 90 deg: q = (0, 0, sin 45, cos 45).
    msg = convert.eta_to_pose([1.0, 2.0, 3.0, 0.0, 0.0, math.pi / 2], 0)
    o = msg.pose.orientation
    np.testing.assert_allclose([o.x, o.y, o.z, o.w], [0, 0, math.sqrt(0.5), math.sqrt(0.5)],
                               atol=1e-12)
    assert (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) == (1.0, 2.0, 3.0)


def test_pose_to_eta_accepts_a_bare_pose_and_a_custom_frame():
    msg = convert.eta_to_pose([0, 0, 0, 0.1, 0.2, 0.3], 0, frame_id='other')
    assert msg.header.frame_id == 'other'
    np.testing.assert_allclose(convert.pose_to_eta(msg.pose)[3:], [0.1, 0.2, 0.3], atol=1e-12)


def test_unbounded_yaw_survives_with_psi_hint():
    # psi_d = 0.2 t over 400 s: about 12.7 turns, decoded sample by sample with the last yaw.
    t = np.arange(0.0, 400.0, 0.01)
    psi = 0.2 * t
    hint = 0.0
    decoded = np.empty_like(psi)
    for i, yaw in enumerate(psi):
        msg = convert.eta_to_pose([0, 0, 0, 0.05, -0.3, yaw], 0)
        hint = decoded[i] = convert.pose_to_eta(msg, psi_hint=hint)[5]
    np.testing.assert_allclose(decoded, psi, atol=1e-9)
    assert decoded[-1] > 12 * 2 * math.pi


def test_without_hint_yaw_is_wrapped():
    msg = convert.eta_to_pose([0, 0, 0, 0, 0, 7.0], 0)
    assert convert.pose_to_eta(msg)[5] == pytest.approx(7.0 - 2 * math.pi)
    assert convert.pose_to_eta(msg, psi_hint=6.0)[5] == pytest.approx(7.0)


@pytest.mark.parametrize('to_msg, from_msg, frame', [
    (convert.vec6_to_twist, convert.twist_to_vec6, 'base_link_frd'),
    (convert.vec6_to_accel, convert.accel_to_vec6, 'map_ned'),
    (convert.vec6_to_wrench, convert.wrench_to_vec6, 'base_link_frd'),
])
@given(v=VEC6.map(np.array))
def test_vec6_round_trips(to_msg, from_msg, frame, v):
    msg = to_msg(v, 5)
    assert msg.header.frame_id == frame
    assert convert.stamp_to_ns(msg.header.stamp) == 5
    np.testing.assert_array_equal(from_msg(msg), v)
    assert to_msg(v, 5, frame_id='x').header.frame_id == 'x'


def test_vec6_field_order():
    msg = convert.vec6_to_twist([1, 2, 3, 4, 5, 6], 0, frame_id='map_ned')
    assert (msg.twist.linear.x, msg.twist.linear.z) == (1.0, 3.0)
    assert (msg.twist.angular.x, msg.twist.angular.z) == (4.0, 6.0)
    w = convert.vec6_to_wrench([1, 2, 3, 4, 5, 6], 0)
    assert (w.wrench.force.y, w.wrench.torque.y) == (2.0, 5.0)
    twist = Twist()
    twist.angular.z = 0.5
    np.testing.assert_array_equal(convert.twist_to_vec6(twist), [0, 0, 0, 0, 0, 0.5])


def test_vec6_refuses_wrong_length():
    with pytest.raises(ValueError, match='6 values'):
        convert.vec6_to_wrench([1.0, 2.0], 0)


def test_labelled_array_label():
    names = ['h1', 'h2', 'h3', 'h4', 'v1', 'v2', 'v3', 'v4']
    assert convert.array_label('thrusters', names) == 'thrusters:h1,h2,h3,h4,v1,v2,v3,v4'


NAMES = st.text(st.characters(codec='utf-8', exclude_characters='\x00,'), min_size=1,
                max_size=8)


@given(kind=st.text(st.characters(codec='utf-8', exclude_characters='\x00:'), max_size=10),
       names=st.lists(NAMES, max_size=10),
       values=st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12))
def test_labelled_array_round_trip(kind, names, values):
    label = convert.array_label(kind, names)
    assert convert.parse_array_label(label) == (kind, names)
    msg = convert.array_msg(values, label)
    assert len(msg.layout.dim) == 1
    dim = msg.layout.dim[0]
    assert (dim.label, dim.size, dim.stride) == (label, len(values), len(values))
    np.testing.assert_array_equal(convert.array_from_msg(msg), values)
    back = deserialize_message(convert.array_bytes(values, label), type(msg))
    assert back.layout == msg.layout
    np.testing.assert_array_equal(back.data, values)
    assert wire.decode_array(serialize_message(msg))[0] == label
    np.testing.assert_array_equal(wire.decode_array(convert.array_bytes(values, label))[1],
                                  values)


def test_array_from_msg_honours_offset_and_size():
    msg = convert.array_msg([9.0, 1.0, 2.0, 9.0], 'x:a,b')
    msg.layout.data_offset = 1
    msg.layout.dim[0].size = 2
    np.testing.assert_array_equal(convert.array_from_msg(msg), [1.0, 2.0])
    assert convert.array_from_msg(convert.array_msg([], 'empty')).shape == (0,)


def test_finiteness_checks():
    good = convert.eta_to_pose([1, 2, 3, 0.1, 0.2, 0.3], 0)
    assert convert.msg_is_finite(good)
    bad = convert.eta_to_pose([1, 2, 3, 0.1, 0.2, 0.3], 0)
    bad.pose.orientation.w = math.nan
    assert not convert.msg_is_finite(bad)
    assert math.isnan(convert.quaternion_norm_error(bad))
    for make in (convert.vec6_to_twist, convert.vec6_to_accel, convert.vec6_to_wrench):
        assert convert.msg_is_finite(make(np.ones(6), 0))
        assert not convert.msg_is_finite(make([0, 0, 0, 0, 0, math.inf], 0))
    assert convert.msg_is_finite(convert.array_msg([1.0, 2.0], 'a'))
    assert not convert.msg_is_finite(convert.array_msg([1.0, -math.inf], 'a'))


def test_finiteness_of_fixed_arrays_in_other_messages():
    msg = PoseWithCovarianceStamped()          # covariance is a double[36]
    assert convert.msg_is_finite(msg)
    msg.pose.covariance[4] = math.nan
    assert not convert.msg_is_finite(msg)


def test_quaternion_norm_error():
    assert convert.quaternion_norm_error(Quaternion()) == 0.0          # (0, 0, 0, 1)
    assert convert.quaternion_norm_error(Quaternion(x=0.0, w=2.0)) == pytest.approx(1.0)
    pose = Pose()
    pose.orientation.w = 0.0
    assert convert.quaternion_norm_error(pose) == pytest.approx(1.0)
    assert convert.quaternion_norm_error(PoseStamped()) == 0.0
