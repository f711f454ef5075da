"""Checks of every message a graph node receives, in one place (used by ``GraphNode.subscribe``).

A message is dropped, with one of the reasons below, when

* ``non-finite``: any of its numbers is NaN or infinite;
* ``beyond input.max_abs``: any of its numbers is larger in magnitude than ``input.max_abs``
  (one bound for positions, angles, velocities, forces: it catches absurd values, not merely
  large ones; the allocator limits thrust on its own);
* ``non-unit quaternion``: an orientation with ``|norm(q) - 1| > input.quaternion_tolerance``
  (a slightly off one is accepted and normalised by the conversion);
* ``pitch near +-90 deg``: a pose whose pitch lies within ``input.pitch_margin_rad`` of
  +-pi/2, where J(eta) (paper eq. 1) is singular;
* ``invalid stamp``: a negative stamp or ``nanosec >= 1e9``;
* ``duplicate stamp`` / ``stamp out of order``: a stamp equal to / older than the last one
  accepted on the same topic (per topic: pose and twist share stamps, that is fine);
* ``stamp from the future``: more than ``input.max_future_s`` ahead of the node's clock (0 turns
  the check off; skipped while a sim-time clock still reads 0, i.e. before the first
  ``/clock``). In lock-step the clock follows ``/clock``, which plant_sim publishes before the
  state of the same tick, so a node's clock lags its inputs by at most a tick or so.

Nothing here evaluates a message: numbers are read from known fields; a type without a fast
path is only checked for finiteness (:func:`auv_ppsmc.ros.convert.msg_is_finite`).
"""

import math

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
from std_msgs.msg import Float64, Float64MultiArray

from auv_ppsmc.ros.convert import msg_is_finite

NON_FINITE = 'non-finite'
MAGNITUDE = 'beyond input.max_abs'
QUATERNION = 'non-unit quaternion'
PITCH = 'pitch near +-90 deg'
INVALID_STAMP = 'invalid stamp'
DUPLICATE = 'duplicate stamp'
OUT_OF_ORDER = 'stamp out of order'
FUTURE = 'stamp from the future'
#: Reasons a node adds for its own inputs (plant_sim's thrust arrays).
LENGTH = 'wrong length'
THRUST_LIMIT = 'beyond thrusters.max_thrust'
#: Bytes that do not decode as a message of the topic's type (:mod:`auv_ppsmc.ros.wire`).
MALFORMED = 'malformed'

#: Short names of the reasons, for diagnostic counters (``dropped.<slug>``).
SLUGS = {NON_FINITE: 'non_finite', MAGNITUDE: 'magnitude', QUATERNION: 'quaternion',
         PITCH: 'pitch', INVALID_STAMP: 'invalid_stamp', DUPLICATE: 'duplicate',
         OUT_OF_ORDER: 'out_of_order', FUTURE: 'future', LENGTH: 'length',
         THRUST_LIMIT: 'thrust_limit', MALFORMED: 'malformed'}

_NS = 1_000_000_000


def _pair(a, b):
    return (a.x, a.y, a.z, b.x, b.y, b.z)


def _pose_numbers(m):
    p, o = m.pose.position, m.pose.orientation
    return (p.x, p.y, p.z, o.x, o.y, o.z, o.w)


_NUMBERS = {
    PoseStamped: _pose_numbers,
    TwistStamped: lambda m: _pair(m.twist.linear, m.twist.angular),
    AccelStamped: lambda m: _pair(m.accel.linear, m.accel.angular),
    WrenchStamped: lambda m: _pair(m.wrench.force, m.wrench.torque),
    Float64: lambda m: (m.data,),
}


def peak_of(values):
    """max |x| over a sequence of numbers (NaN if one is NaN, inf if one is infinite)."""
    if not values:
        return 0.0
    total = sum(values)          # finite exactly when every value is (barring an overflow,
    if math.isfinite(total):     # which takes the loop below)
        return max(map(abs, values))
    peak = 0.0
    for v in values:
        a = abs(v)
        if not a <= peak:                       # NaN and larger values both land here
            if a != a:
                return math.nan
            peak = a
    return peak


def peak_magnitude(msg):
    """max |x| over the numbers of a graph message (NaN if one is NaN, inf if infinite);
    None for a type without a fast path."""
    numbers = _NUMBERS.get(type(msg))
    if numbers is not None:
        return peak_of(numbers(msg))
    if isinstance(msg, Float64MultiArray):
        if not len(msg.data):
            return 0.0
        data = np.frombuffer(msg.data, float)
        if not np.all(np.isfinite(data)):
            return math.nan if np.any(np.isnan(data)) else math.inf
        return float(np.max(np.abs(data)))
    return None


def quaternion_problem(x, y, z, w, tolerance, sin_limit):
    """QUATERNION, PITCH or None for a (finite) orientation quaternion."""
    n2 = x * x + y * y + z * z + w * w
    if not abs(math.sqrt(n2) - 1.0) <= tolerance:
        return QUATERNION
    sin_pitch = 2.0 * (w * y - z * x) / n2
    if abs(sin_pitch) >= sin_limit:
        return PITCH
    return None


def pose_problem(pose, tolerance, sin_limit):
    """QUATERNION, PITCH or None for the orientation of a (finite) Pose."""
    o = pose.orientation
    return quaternion_problem(o.x, o.y, o.z, o.w, tolerance, sin_limit)


class InputValidator:
    """The checks of one node's inputs, configured from the ``input.*`` settings.

    :meth:`check` returns the reason to drop a message, or None (and then remembers its stamp
    as the last one accepted on that topic).
    """

    def __init__(self, settings):
        self.last_stamp = {}
        self.configure(settings)

    def configure(self, settings):
        """Take (new) bounds from ``settings``; the stamps already seen are kept."""
        self.max_abs = float(settings['input.max_abs'])
        self.tolerance = float(settings['input.quaternion_tolerance'])
        self.max_future_ns = int(round(float(settings['input.max_future_s']) * 1e9))
        self.sin_limit = math.cos(float(settings['input.pitch_margin_rad']))

    def check(self, key, msg, now_ns):
        """Reason to drop ``msg`` received on topic ``key`` at node time ``now_ns``, or None."""
        peak = peak_magnitude(msg)
        if peak is None:
            if not msg_is_finite(msg):
                return NON_FINITE
            peak = 0.0
        why = self._numbers(peak)
        if why is None and isinstance(msg, PoseStamped):
            why = pose_problem(msg.pose, self.tolerance, self.sin_limit)
        if why is not None:
            return why
        header = getattr(msg, 'header', None)
        if header is None:
            return None
        return self._stamp(key, header.stamp.sec, header.stamp.nanosec, now_ns)

    def check_sample(self, key, sample, now_ns, pose=False):
        """The same for a decoded stamped message (:class:`auv_ppsmc.ros.wire.Sample`); a pose's
        values end with its quaternion (x, y, z, w)."""
        values = sample.values
        if math.isfinite(sum(values)):        # every value finite (else peak_of decides)
            peak = max(map(abs, values)) if values else 0.0
        else:
            peak = peak_of(values)
            if not math.isfinite(peak):
                return NON_FINITE
        if peak > self.max_abs:
            return MAGNITUDE
        if pose:
            why = quaternion_problem(*values[3:7], self.tolerance, self.sin_limit)
            if why is not None:
                return why
        return self._stamp(key, sample.sec, sample.nanosec, now_ns)

    def check_values(self, values):
        """The same for the numbers of a message without a header (an array, a Float64)."""
        return self._numbers(peak_of(values))

    def _numbers(self, peak):
        if not math.isfinite(peak):
            return NON_FINITE
        if peak > self.max_abs:
            return MAGNITUDE
        return None

    def _stamp(self, key, sec, nanosec, now_ns):
        if sec < 0 or nanosec >= _NS:
            return INVALID_STAMP
        stamp_ns = sec * _NS + nanosec
        last = self.last_stamp.get(key)
        if last is not None and stamp_ns <= last:
            return DUPLICATE if stamp_ns == last else OUT_OF_ORDER
        if self.max_future_ns > 0 and now_ns > 0 and stamp_ns - now_ns > self.max_future_ns:
            return FUTURE
        self.last_stamp[key] = stamp_ns
        return None
