"""numpy <-> standard ROS 2 messages, stamps, and checks of incoming messages.

Topic contract (frames: ``map_ned`` = NED earth frame, ``base_link_frd`` = FRD body frame):

* ``/auv/pose`` (PoseStamped, ``map_ned``): eta; position NED, orientation the quaternion of the
  ZYX Euler angles (body -> NED).
* ``/auv/twist`` (TwistStamped, ``base_link_frd``): nu, body-frame linear and angular velocity.
* ``/auv/reference/pose|twist|accel`` (PoseStamped, TwistStamped, AccelStamped, ``map_ned``):
  eta_d, eta_d_dot, eta_d_ddot. Here the ``angular`` fields hold the Euler-angle rates
  (phi_dot, theta_dot, psi_dot) and their derivatives, not body rates.
* Wrenches (tau, Theta_hat): WrenchStamped, force then torque.
* Other vectors: Float64MultiArray with one labelled dimension, e.g. thrusts labelled
  ``thrusters:h1,h2,h3,h4,v1,v2,v3,v4`` (see :func:`array_label`).

Two forms of each conversion: message objects (``eta_to_pose``, ``pose_to_eta``, ...; tests,
tools, the bag reader) and the per-tick fast path of the nodes, CDR bytes out (``pose_bytes``,
``vec6_bytes``, ``array_bytes``) and decoded samples in (``eta_of``, ``eta_floats_of``,
``vec6_of``), through :mod:`auv_ppsmc.ros.wire`. Both give the same message on the wire.

Rotations come from :mod:`auv_ppsmc.core.frames`; nothing here re-implements them.
"""

import array
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import (AccelStamped, PoseStamped, Quaternion, TwistStamped,
                               WrenchStamped)
import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from auv_ppsmc.core.frames import (_quaternion, angles_of_quaternion, euler_from_quaternion,
                                   quaternion_from_euler)
from auv_ppsmc.ros import wire

EARTH_FRAME = 'map_ned'
BODY_FRAME = 'base_link_frd'

_NS = 1_000_000_000

# --- stamps ----------------------------------------------------------------------------------


def ns_to_stamp(ns):
    """builtin_interfaces/Time of an integer time in nanoseconds (negative times too)."""
    ns = int(ns)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def stamp_to_ns(stamp):
    """Integer nanoseconds of a builtin_interfaces/Time (or a Header's stamp)."""
    return stamp.sec * _NS + stamp.nanosec


def clock_msg(ns):
    """rosgraph_msgs/Clock for ``/clock`` at ``ns`` nanoseconds."""
    return Clock(clock=ns_to_stamp(ns))


def _stamp_header(msg, stamp_ns, frame_id):
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    return msg

# --- pose ------------------------------------------------------------------------------------


def eta_to_pose(eta, stamp_ns, frame_id=EARTH_FRAME):
    """PoseStamped of eta = (x, y, z, phi, theta, psi) (NED position, ZYX Euler angles)."""
    eta = np.asarray(eta, dtype=float)
    q = quaternion_from_euler(eta[3], eta[4], eta[5])
    msg = PoseStamped()
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = float(eta[0]), float(eta[1]), float(eta[2])
    o.x, o.y, o.z, o.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return _stamp_header(msg, stamp_ns, frame_id)


def _pose_of(msg):
    return msg.pose if isinstance(msg, PoseStamped) else msg


def pose_to_eta(msg, psi_hint=None):
    """eta (6,) of a PoseStamped or Pose.

    A quaternion gives yaw only modulo 2 pi; with ``psi_hint`` (e.g. the last yaw) the yaw
    returned is the one nearest to it, so an unbounded yaw survives the message.
    """
    pose = _pose_of(msg)
    p, o = pose.position, pose.orientation
    angles = euler_from_quaternion((o.x, o.y, o.z, o.w), psi_hint)
    return np.array([p.x, p.y, p.z, angles[0], angles[1], angles[2]])

# --- 6-vectors -------------------------------------------------------------------------------


_FLOAT = {float}


def _vec6(values):
    """Six floats of an array or sequence (ValueError otherwise)."""
    if type(values) in (list, tuple) and len(values) == 6 and {*map(type, values)} == _FLOAT:
        return values                       # the per-message path: no numpy, no Python loop
    if isinstance(values, np.ndarray) and values.shape == (6,):
        return values.astype(float, copy=False).tolist()
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.shape != (6,):
        raise ValueError(f'expected 6 values, got {v.size}')
    return v.tolist()


def _set_pair(first, second, values):
    v = _vec6(values)
    first.x, first.y, first.z = v[0], v[1], v[2]
    second.x, second.y, second.z = v[3], v[4], v[5]


def _get_pair(first, second):
    return np.array([first.x, first.y, first.z, second.x, second.y, second.z])


def vec6_to_twist(values, stamp_ns, frame_id=BODY_FRAME):
    """TwistStamped of (linear, angular); nu in the body frame or eta_d_dot in ``map_ned``."""
    msg = TwistStamped()
    _set_pair(msg.twist.linear, msg.twist.angular, values)
    return _stamp_header(msg, stamp_ns, frame_id)


def twist_to_vec6(msg):
    """(6,) array of a TwistStamped or Twist: linear then angular."""
    t = msg.twist if isinstance(msg, TwistStamped) else msg
    return _get_pair(t.linear, t.angular)


def vec6_to_accel(values, stamp_ns, frame_id=EARTH_FRAME):
    """AccelStamped of (linear, angular); eta_d_ddot in ``map_ned`` by default."""
    msg = AccelStamped()
    _set_pair(msg.accel.linear, msg.accel.angular, values)
    return _stamp_header(msg, stamp_ns, frame_id)


def accel_to_vec6(msg):
    """(6,) array of an AccelStamped or Accel: linear then angular."""
    a = msg.accel if isinstance(msg, AccelStamped) else msg
    return _get_pair(a.linear, a.angular)


def vec6_to_wrench(values, stamp_ns, frame_id=BODY_FRAME):
    """WrenchStamped of (force, torque); a body-frame wrench by default."""
    msg = WrenchStamped()
    _set_pair(msg.wrench.force, msg.wrench.torque, values)
    return _stamp_header(msg, stamp_ns, frame_id)


def wrench_to_vec6(msg):
    """(6,) array of a WrenchStamped or Wrench: force then torque."""
    w = msg.wrench if isinstance(msg, WrenchStamped) else msg
    return _get_pair(w.force, w.torque)

# --- the fast path: bytes out, samples in ----------------------------------------------------


def pose_bytes(eta, stamp_ns, frame_id=EARTH_FRAME):
    """The CDR bytes of :func:`eta_to_pose` (PoseStamped)."""
    e = _vec6(eta)                          # floats: the quaternion without float() of each
    return wire.encode_pose(stamp_ns, frame_id, e[:3], _quaternion(*e[3:], math.cos, math.sin))


def vec6_bytes(values, stamp_ns, frame_id=BODY_FRAME):
    """The CDR bytes of a TwistStamped, AccelStamped or WrenchStamped (one layout)."""
    return wire.encode_vector6(stamp_ns, frame_id, _vec6(values))


def array_bytes(values, label):
    """The CDR bytes of :func:`array_msg` (Float64MultiArray, one labelled dimension)."""
    if type(values) in (list, tuple):       # the per-message path: no numpy
        return wire.encode_array(values, label)
    return wire.encode_array(np.asarray(values, dtype=float).reshape(-1).tolist(), label)


def eta_of(sample, psi_hint=None):
    """eta (6,) of a decoded PoseStamped sample (as :func:`pose_to_eta`)."""
    return np.array(eta_floats_of(sample, psi_hint))


def eta_floats_of(sample, psi_hint=None):
    """:func:`eta_of` as a tuple of six floats (no numpy)."""
    v = sample.values
    return v[:3] + angles_of_quaternion(v[3], v[4], v[5], v[6], psi_hint)


def vec6_of(sample):
    """(6,) array of a decoded twist, accel or wrench sample."""
    return np.array(sample.values)

# --- labelled arrays -------------------------------------------------------------------------


def array_label(kind, names):
    """Dimension label naming the elements, e.g. ``array_label('thrusters', ['h1', 'h2'])``."""
    return f'{kind}:' + ','.join(names)


def parse_array_label(label):
    """(kind, [names]) of a label made by :func:`array_label`; ([] when it names none)."""
    kind, _, names = label.partition(':')
    return kind, [n for n in names.split(',') if n]


def array_msg(values, label):
    """Float64MultiArray of a 1-D vector with one dimension labelled ``label``."""
    data = np.asarray(values, dtype=float).reshape(-1)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=data.size, stride=data.size)]
    msg.layout.data_offset = 0
    msg.data = array.array('d', data.tobytes())
    return msg


def pwm_msg(values, label):
    """UInt16MultiArray of pulse widths (us), one dimension labelled ``label``."""
    from std_msgs.msg import UInt16MultiArray
    data = np.asarray(values, dtype=np.uint16).reshape(-1)
    msg = UInt16MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=data.size, stride=data.size)]
    msg.layout.data_offset = 0
    msg.data = array.array('H', data.tobytes())
    return msg


def array_from_msg(msg):
    """The data of a Float64MultiArray as a float array, honouring ``data_offset``."""
    data = np.frombuffer(msg.data, dtype=float) if len(msg.data) else np.zeros(0)
    offset = msg.layout.data_offset
    if msg.layout.dim:
        return data[offset:offset + msg.layout.dim[0].size].copy()
    return data[offset:].copy()

# --- checks of incoming messages -------------------------------------------------------------


_FLOAT_TYPES = frozenset(('double', 'float', 'float64', 'float32'))


def _element_type(ftype):
    """Element type of a field type: 'sequence<double, 3>' / 'double[36]' -> 'double'."""
    if ftype.startswith('sequence<'):
        return ftype[len('sequence<'):-1].split(',')[0].strip()
    return ftype.split('[')[0]


def _finite(msg):
    for field, ftype in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        if ftype in _FLOAT_TYPES:
            if not math.isfinite(value):
                return False
        elif _element_type(ftype) in _FLOAT_TYPES:
            if len(value) and not np.isfinite(np.asarray(value, dtype=float)).all():
                return False
        elif hasattr(value, 'get_fields_and_field_types'):
            if not _finite(value):
                return False
        elif ftype != _element_type(ftype) and '/' in ftype:
            if not all(_finite(item) for item in value):
                return False
    return True


def msg_is_finite(msg):
    """True if every float field of ``msg`` (any message type, nested and arrays) is finite."""
    return _finite(msg)


def _quaternion_of(msg):
    if isinstance(msg, Quaternion):
        return msg
    return _pose_of(msg).orientation


def quaternion_norm_error(msg):
    """abs(norm(q) - 1) of the orientation of a PoseStamped, Pose or Quaternion.

    inf or nan when the quaternion is not finite.
    """
    q = _quaternion_of(msg)
    return abs(math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) - 1.0)
