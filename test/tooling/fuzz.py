"""Message fuzzing of the graph nodes: random good and bad inputs, every output checked.

One node runs in-process on an isolated context with a probe node that plays the rest of the
graph through real publishers and subscriptions (so every message goes through serialisation
and the node's real callbacks). The probe sends *ticks*: one message per input topic of the
node, sharing a stamp (the probe's clock, increasing), each valid but random (states anywhere,
any orientation short of the singular pitch, large errors, large wrenches) or, with probability
``p_bad``, spoiled in one way (:data:`MUTATIONS`): NaN/inf, beyond ``input.max_abs``, large but
legal values, non-unit or zero quaternions, pitch at or near +-90 deg, duplicated / old / future
/ invalid stamps, random frame ids; thrust arrays get random lengths, layouts and offsets. It
waits until the node's ``received.<topic>`` counters show every message delivered, so the count
of fuzzed messages is exact.

Counted: *crashes* (an exception out of a node callback: in a process it would end the node),
*bad outputs* (a published number that is not finite, a thrust array of the wrong length or
beyond ``thrusters.max_thrust``, a saturation ratio below 1). Message types cannot be confused on
a topic (DDS matches by type), so "wrong but valid" inputs are the random layouts and values.

Parameters (:class:`ParameterFuzzer`): random changes, mostly of the node's own schema names
with values near and past their rules, also wrong types, unknown and read-only names and NOT_SET,
one to three at a time (atomically); a refusal must give a reason and leave every parameter, the
settings and the node's core objects as they were, an acceptance must store the value.

Used by test/ros/test_fuzz_nodes.py, test/ros/test_param_fuzz.py and bench/safety_report.py.
"""

from dataclasses import dataclass, field
import math
import time
import traceback

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from auv_ppsmc.ros.convert import (array_msg, eta_to_pose, ns_to_stamp, vec6_to_accel,
                                   vec6_to_twist, vec6_to_wrench)
from auv_ppsmc.ros.validate import peak_magnitude
from auv_ppsmc.nodes import node_class  # noqa: F401 (the tests import it from here)
from tooling.standin import StandIn

#: Input topics of each node (what the probe publishes), in the order of a tick: the state last,
#: so that a real-time node computes with the other inputs of the same tick.
INPUTS = {
    'reference': ('pose',),
    'observer': ('wrench_achieved', 'pose', 'twist'),
    'controller': ('reference_pose', 'reference_twist', 'reference_accel', 'estimate', 'pose',
                   'twist'),
    'allocator': ('wrench_command',),
    'plant_sim': ('thrust', 'wrench_achieved'),
}
#: Output topics of each node (what the probe checks).
OUTPUTS = {
    'reference': ('reference_pose', 'reference_twist', 'reference_accel'),
    'observer': ('estimate', 'observer_state'),
    'controller': ('wrench_command', 'sliding'),
    'allocator': ('thrust', 'wrench_achieved', 'saturation'),
    'plant_sim': ('pose', 'twist', 'state', 'true_disturbance'),
}
MSG_TYPES = {
    'pose': PoseStamped, 'twist': TwistStamped, 'reference_pose': PoseStamped,
    'reference_twist': TwistStamped, 'reference_accel': AccelStamped,
    'estimate': WrenchStamped, 'wrench_achieved': WrenchStamped,
    'wrench_command': WrenchStamped, 'thrust': Float64MultiArray,
    'observer_state': Float64MultiArray, 'sliding': Float64MultiArray,
    'saturation': Float64, 'state': Float64MultiArray, 'true_disturbance': WrenchStamped,
}
MUTATIONS = ('non_finite', 'huge', 'large', 'quaternion', 'pitch', 'stamp_duplicate',
             'stamp_old', 'stamp_future', 'stamp_invalid', 'frame')

_NS = 1_000_000_000
_UINT32 = 2 ** 32 - 1


@dataclass
class FuzzResult:
    """What one node made of its fuzzed inputs."""

    node: str
    mode: str
    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    crashes: int = 0
    bad_outputs: int = 0
    outputs: int = 0
    wall_s: float = 0.0
    mutations: dict = field(default_factory=dict)
    drop_reasons: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)
    alive_after: bool = True

    def as_dict(self):
        return dict(self.__dict__)


class MessageMaker:
    """Random messages of the graph's types, good or spoiled."""

    def __init__(self, rng, max_thrust=500.0, n_thrusters=8):
        self.rng = rng
        self.max_thrust = max_thrust
        self.n = n_thrusters

    # --- good values -----------------------------------------------------------------------

    def eta(self):
        r = self.rng
        scale = 10.0 ** r.uniform(-1, 3)
        return np.r_[r.uniform(-1, 1, 3) * scale, r.uniform(-math.pi, math.pi),
                     r.uniform(-1.4, 1.4), r.uniform(-20.0, 20.0)]

    def vec6(self, scale=None):
        scale = 10.0 ** self.rng.uniform(-3, 3) if scale is None else scale
        return self.rng.uniform(-1, 1, 6) * scale

    def good(self, key, stamp):
        msg_type = MSG_TYPES[key]
        if msg_type is PoseStamped:
            return eta_to_pose(self.eta(), stamp)
        if msg_type is TwistStamped:
            return vec6_to_twist(self.vec6(), stamp)
        if msg_type is AccelStamped:
            return vec6_to_accel(self.vec6(), stamp)
        if msg_type is WrenchStamped:
            return vec6_to_wrench(self.vec6(), stamp)
        u = self.rng.uniform(-1, 1, self.n) * self.max_thrust
        return array_msg(u, 'thrusters:' + ','.join(f't{i}' for i in range(self.n)))

    # --- spoiling --------------------------------------------------------------------------

    def spoil(self, key, msg, previous_stamp):
        """Spoil ``msg`` in one random way; returns the mutation's name."""
        r = self.rng
        if isinstance(msg, Float64MultiArray):
            return self._spoil_array(msg)
        choices = [m for m in MUTATIONS if m not in ('quaternion', 'pitch')
                   or isinstance(msg, PoseStamped)]
        kind = choices[r.integers(len(choices))]
        stamp = msg.header.stamp
        if kind in ('non_finite', 'huge', 'large'):
            value = {'non_finite': [math.nan, math.inf, -math.inf][r.integers(3)],
                     'huge': float(r.choice([-1, 1]) * 10.0 ** r.uniform(6.1, 308)),
                     'large': float(r.choice([-1, 1]) * 10.0 ** r.uniform(2, 5.9))}[kind]
            holder, name = self._random_field(msg)
            setattr(holder, name, value)
        elif kind == 'quaternion':
            o = msg.pose.orientation
            q = [r.uniform(-2, 2) for _ in range(4)] if r.random() < 0.5 else [0.0] * 4
            if r.random() < 0.5:
                k = r.uniform(0.0, 3.0)
                q = [o.x * k, o.y * k, o.z * k, o.w * k]
            o.x, o.y, o.z, o.w = (float(v) for v in q)
        elif kind == 'pitch':
            eta = self.eta()
            eta[4] = float(r.choice([-1, 1])) * (math.pi / 2 - r.uniform(0.0, 0.1))
            fresh = eta_to_pose(eta, 0)
            msg.pose.orientation = fresh.pose.orientation
        elif kind == 'stamp_duplicate' and previous_stamp is not None:
            msg.header.stamp = ns_to_stamp(previous_stamp)
        elif kind == 'stamp_old':
            msg.header.stamp = ns_to_stamp(max(0, _ns(stamp) - int(10 ** r.uniform(6, 13))))
        elif kind == 'stamp_future':
            msg.header.stamp = ns_to_stamp(_ns(stamp) + int(10 ** r.uniform(8.8, 15)))
        elif kind == 'stamp_invalid':
            if r.random() < 0.5:
                stamp.nanosec = int(r.integers(_NS, _UINT32))
            else:
                stamp.sec = int(r.integers(-2 ** 31, 0))
        elif kind == 'frame':
            msg.header.frame_id = ''.join(chr(int(c)) for c in r.integers(32, 0x2FF, 12))
        return kind

    def _random_field(self, msg):
        if isinstance(msg, PoseStamped):
            holders = [msg.pose.position, msg.pose.orientation]
            holder = holders[self.rng.integers(2)]
            names = ['x', 'y', 'z'] + (['w'] if holder is msg.pose.orientation else [])
        else:
            inner = getattr(msg, {TwistStamped: 'twist', AccelStamped: 'accel',
                                  WrenchStamped: 'wrench'}[type(msg)])
            holder = [getattr(inner, f) for f in inner.get_fields_and_field_types()][
                self.rng.integers(2)]
            names = ['x', 'y', 'z']
        return holder, names[self.rng.integers(len(names))]

    def _spoil_array(self, msg):
        r = self.rng
        kind = ['length', 'layout', 'non_finite', 'huge', 'beyond_limit'][r.integers(5)]
        data = np.frombuffer(msg.data, float).copy()
        if kind == 'length':
            data = r.uniform(-1, 1, int(r.integers(0, 20))) * self.max_thrust
            msg.layout.dim = [MultiArrayDimension(label='x', size=int(r.integers(0, 30)),
                                                  stride=int(r.integers(0, _UINT32)))]
        elif kind == 'layout':
            msg.layout.data_offset = int(r.integers(0, 12))
            msg.layout.dim = [MultiArrayDimension(label=str(r.integers(1000)),
                                                  size=int(r.integers(0, 12)),
                                                  stride=int(r.integers(0, 99)))
                              for _ in range(int(r.integers(0, 4)))]
        elif kind == 'non_finite':
            data[r.integers(len(data))] = [math.nan, math.inf, -math.inf][r.integers(3)]
        elif kind == 'huge':
            data[r.integers(len(data))] = 10.0 ** r.uniform(6.1, 308)
        else:
            data[r.integers(len(data))] = self.max_thrust * r.uniform(1.0001, 100.0)
        msg.data = data.tolist()
        return 'array_' + kind


def _ns(stamp):
    return stamp.sec * _NS + stamp.nanosec


class OutputCheck:
    """Counts published messages and the bad ones among them."""

    def __init__(self, max_thrust, n_thrusters):
        self.max_thrust = max_thrust
        self.n = n_thrusters
        self.count = 0
        self.bad = 0
        self.examples = []

    def __call__(self, key, msg):
        self.count += 1
        problem = None
        peak = peak_magnitude(msg)
        if peak is None or not math.isfinite(peak):
            problem = 'non-finite'
        elif key == 'thrust':
            u = np.frombuffer(msg.data, float)
            if u.shape != (self.n,) or peak > self.max_thrust * (1 + 1e-9):
                problem = f'thrust {u.size} values, peak {peak:.6g}'
        elif key == 'saturation' and not msg.data >= 1.0:
            problem = f'saturation {msg.data}'
        if problem:
            self.bad += 1
            if len(self.examples) < 5:
                self.examples.append(f'{key}: {problem}')


class NodeFuzzer:
    """One node under fuzzing on ``context`` (see the module docstring)."""

    def __init__(self, context, name, lockstep=False, seed=0, p_bad=0.35, params=None):
        self.name = name
        self.rng = np.random.default_rng(seed)
        self.p_bad = p_bad
        overrides = {'lockstep': lockstep}
        if name == 'plant_sim':
            overrides['duration_s'] = 1e6
        overrides.update(params or {})
        self.node = node_class(name)(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.stand_in = StandIn(context, self.node, probe_name='fuzz_probe')
        self.probe, self.executor = self.stand_in.probe, self.stand_in.executor
        settings = self.node.settings
        max_thrust = settings.get('thrusters.max_thrust', 500.0)
        n = len(settings.get('thrusters.names', [0] * 8))
        self.maker = MessageMaker(self.rng, max_thrust, n)
        self.check = OutputCheck(max_thrust, n)
        self.result = FuzzResult(name, 'lock-step' if lockstep else 'real time')
        self.pubs = {k: self.stand_in.publisher(k, MSG_TYPES[k]) for k in INPUTS[name]}
        for key in OUTPUTS[name]:
            self.stand_in.listen(key, MSG_TYPES[key], lambda m, k=key: self.check(k, m))
        self.previous_stamp = None
        self.last_stamp = 0

    def spin_once(self, timeout=0.002):
        """Spin, then let the node take what waits in its polled subscriptions (the controller's
        reference and estimate in real time, which it takes when a state completes)."""
        try:
            self.executor.spin_once(timeout_sec=timeout)
            self.node.poll_inputs()
        except Exception:  # noqa: BLE001 - any exception out of a node callback is a crash
            self.result.crashes += 1
            if len(self.result.errors) < 5:
                self.result.errors.append(traceback.format_exc(limit=6))

    def delivered(self):
        return sum(self.node.diag.value(f'received.{k}', 0) for k in INPUTS[self.name])

    def wait_matched(self, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.stand_in.matched():
                return True
            self.spin_once(0.01)
        return False

    def tick(self):
        """Publish one tick: a message per input topic, sharing a fresh stamp."""
        stamp = max(self.probe.get_clock().now().nanoseconds, self.last_stamp + 1)
        self.last_stamp = stamp
        sent = 0
        for key in INPUTS[self.name]:
            msg_stamp = stamp
            if key == 'wrench_achieved' and self.name == 'observer':     # that of tick k-1
                msg_stamp = self.previous_stamp or stamp - 1000
            msg = self.maker.good(key, msg_stamp)
            if self.rng.random() < self.p_bad:
                kind = self.maker.spoil(key, msg, self.previous_stamp)
                self.result.mutations[kind] = self.result.mutations.get(kind, 0) + 1
            else:
                self.result.mutations['none'] = self.result.mutations.get('none', 0) + 1
            self.pubs[key].publish(msg)
            sent += 1
        self.previous_stamp = stamp
        return sent

    def run(self, messages, timeout_s=600.0):
        """Fuzz until ``messages`` inputs were delivered; returns the :class:`FuzzResult`."""
        if not self.wait_matched():
            raise RuntimeError(f'{self.name}: the probe never matched the node')
        start = time.monotonic()
        base = self.delivered()
        sent = 0
        while sent < messages and time.monotonic() - start < timeout_s:
            sent += self.tick()
            deadline = time.monotonic() + 5.0
            while self.delivered() - base < sent and time.monotonic() < deadline:
                self.spin_once()
        for _ in range(20):                               # the last outputs, timers
            self.spin_once(0.005)
        r = self.result
        r.sent = sent
        r.delivered = self.delivered() - base
        d = self.node.diag
        r.dropped = sum(d.value(f'dropped.{k}', 0) for k in INPUTS[self.name])
        counters = {kv.key: kv.value for kv in d.status().values}
        r.drop_reasons = {k[len('dropped.'):]: int(v) for k, v in counters.items()
                          if k.startswith('dropped.') and k[len('dropped.'):]
                          not in INPUTS[self.name]}
        r.alive_after = self.still_answers()
        r.outputs, r.bad_outputs = self.check.count, self.check.bad
        r.errors += self.check.examples
        r.wall_s = time.monotonic() - start
        return r

    def still_answers(self, ticks=5, hang_guard_s=10.0):
        """After the fuzzing: clean ticks still get outputs (the node kept a usable state).
        Each tick waits for its inputs to be delivered and for an output (a hang guard, not a
        time bound: a slow machine only makes it wait longer)."""
        before = self.check.count
        p_bad, self.p_bad = self.p_bad, 0.0
        end = time.monotonic() + hang_guard_s
        for _ in range(ticks):
            base = self.delivered()
            sent = self.tick()
            while self.delivered() - base < sent and time.monotonic() < end:
                self.spin_once(0.005)
            self.spin_once(0.005)
        while self.check.count == before and time.monotonic() < end:
            self.spin_once(0.005)
        self.p_bad = p_bad
        return self.check.count > before

    def close(self):
        self.stand_in.close()


def fuzz_node(name, messages, domain_id, lockstep=False, seed=0, params=None):
    """Fuzz one node on a fresh context of its own; returns the :class:`FuzzResult`."""
    from rclpy.context import Context
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    fuzzer = None
    try:
        fuzzer = NodeFuzzer(context, name, lockstep=lockstep, seed=seed, params=params)
        return fuzzer.run(messages)
    finally:
        if fuzzer is not None:
            fuzzer.close()
        rclpy.try_shutdown(context=context)


# --- parameters ------------------------------------------------------------------------------

#: ROS parameter types with the Python values they carry.
PARAMETER_TYPES = [t for t in Parameter.Type if t != Parameter.Type.NOT_SET]


@dataclass
class ParameterFuzzResult:
    """What one node made of random parameter changes."""

    node: str
    attempts: int = 0
    accepted: int = 0
    refused: int = 0
    refused_without_reason: int = 0
    changed_after_refusal: int = 0
    wrong_after_acceptance: int = 0
    crashes: int = 0
    wall_s: float = 0.0
    errors: list = field(default_factory=list)

    def as_dict(self):
        return dict(self.__dict__)


class ParameterMaker:
    """Random parameter changes for a node: mostly its own names with values near and past
    their rules, also wrong types, unknown and read-only names, NOT_SET (undeclare)."""

    def __init__(self, rng, node):
        from auv_ppsmc.config import SCHEMA
        self.rng = rng
        self.schema = SCHEMA
        self.names = [n for n in node._parameters]
        self.own = [n for n in self.names if n in SCHEMA]
        self.other = [n for n in SCHEMA if n not in self.names]

    def name(self):
        r = self.rng.random()
        if r < 0.75 and self.own:
            return self.own[self.rng.integers(len(self.own))]
        if r < 0.85:
            return self.names[self.rng.integers(len(self.names))]
        if r < 0.93 and self.other:
            return self.other[self.rng.integers(len(self.other))]
        return ['', 'x', 'ppsmc.k9', 'input', 'a' * 300, 'ünï.cødé', 'rate_hz.x',
                '/rate_hz', 'ppsmc..k1'][self.rng.integers(9)]

    def number(self, spec=None):
        r = self.rng
        pick = r.random()
        if spec is not None and pick < 0.5:
            low = spec.low if spec.low is not None else -1e6
            high = spec.high if spec.high is not None else 1e6
            edge = [low, high, low - 1e-9, high * (1 + 1e-9) + 1e-9, (low + high) / 2,
                    r.uniform(low, high)][r.integers(6)]
            return float(edge)
        if pick < 0.7:
            return float(r.choice([-1, 1]) * 10.0 ** r.uniform(-12, 12))
        return [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, 5e-324][r.integers(7)]

    def value(self, name):
        """(type, value) for ``name``: of its schema type (near its rules) or anything."""
        r = self.rng
        spec = self.schema.get(name)
        if spec is not None and r.random() < 0.6:
            kind = spec.type
            if spec.length is not None:
                length = spec.length
            else:
                length = len(spec.default) if isinstance(spec.default, list) else 1
            if r.random() < 0.3:
                length = int(max(0, length + r.integers(-2, 3)))
            if kind == 'float':
                return Parameter.Type.DOUBLE, self.number(spec)
            if kind == 'int':
                v = self.number(spec)
                v = int(v) if math.isfinite(v) and abs(v) < 2 ** 62 else 2 ** 63 - 1
                return Parameter.Type.INTEGER, v
            if kind == 'bool':
                return Parameter.Type.BOOL, bool(r.integers(2))
            if kind == 'str':
                options = list(spec.choices or ()) + ['', 'x' * int(r.integers(1, 50))]
                return Parameter.Type.STRING, options[r.integers(len(options))]
            if kind == 'float[]':
                base = [self.number(spec) if r.random() < 0.3 else float(v) for v in
                        (list(spec.default) * 3)[:length]]
                return Parameter.Type.DOUBLE_ARRAY, base + [0.0] * (length - len(base))
            if kind == 'bool[]':
                return Parameter.Type.BOOL_ARRAY, [bool(b) for b in r.integers(0, 2, length)]
            return Parameter.Type.STRING_ARRAY, [f's{i}' for i in range(length)]
        kind = PARAMETER_TYPES[r.integers(len(PARAMETER_TYPES))]
        n = int(r.integers(0, 30))
        if kind == Parameter.Type.BOOL:
            return kind, bool(r.integers(2))
        if kind == Parameter.Type.INTEGER:
            return kind, int(r.integers(-2 ** 63, 2 ** 63 - 1, dtype=np.int64))
        if kind == Parameter.Type.DOUBLE:
            return kind, self.number()
        if kind == Parameter.Type.STRING:
            return kind, ''.join(chr(int(c)) for c in r.integers(32, 0x7FF, n))
        if kind == Parameter.Type.BYTE_ARRAY:
            return kind, [bytes([int(b)]) for b in r.integers(0, 256, n)]
        if kind == Parameter.Type.BOOL_ARRAY:
            return kind, [bool(b) for b in r.integers(0, 2, n)]
        if kind == Parameter.Type.INTEGER_ARRAY:
            return kind, [int(v) for v in r.integers(-2 ** 40, 2 ** 40, n)]
        if kind == Parameter.Type.DOUBLE_ARRAY:
            return kind, [self.number() for _ in range(n)]
        return kind, [str(v) for v in r.integers(0, 100, n)]

    def parameters(self):
        """A list of 1 (mostly) to 3 random parameters (a combination, set atomically)."""
        count = 1 if self.rng.random() < 0.8 else int(self.rng.integers(2, 4))
        out = []
        for _ in range(count):
            name = self.name()
            if self.rng.random() < 0.02:
                out.append(Parameter(name, Parameter.Type.NOT_SET, None))
            else:
                kind, value = self.value(name)
                out.append(Parameter(name, kind, value))
        return out


def _snapshot(node):
    """Every parameter of ``node`` as (type, value) and the binding's settings."""
    values = {}
    for name, p in node._parameters.items():
        v = p.value
        values[name] = (p.type_, list(v) if isinstance(v, (list, tuple)) or hasattr(
            v, 'tolist') else v)
    settings = dict(node.binding.settings) if hasattr(node, 'binding') else {}
    objects = {a: id(getattr(node, a)) for a in ('law', 'allocator', 'observer', 'reference',
                                                 'plant', 'sensor', 'nominal')
               if hasattr(node, a)}
    return values, settings, objects


def _same(a, b):
    """Snapshots equal (NaN-safe, by repr of each value)."""
    return repr(a) == repr(b)


class ParameterFuzzer:
    """Random parameter changes on one node; every refusal must give a reason and change
    nothing (parameters, settings, the node's core objects); every acceptance must store the
    value. The changes go through ``Node.set_parameters_atomically``, which is what the
    ``set_parameters`` services call (``raw_service`` covers the service itself)."""

    def __init__(self, node, seed=0):
        self.node = node
        self.rng = np.random.default_rng(seed)
        self.maker = ParameterMaker(self.rng, node)
        self.result = ParameterFuzzResult(node.get_name())

    def attempt(self, parameters):
        r = self.result
        before = _snapshot(self.node)
        try:
            outcome = self.node.set_parameters_atomically(parameters)
        except Exception as exc:  # noqa: BLE001 - rclpy raises for undeclared names
            from rclpy.exceptions import ParameterNotDeclaredException
            if not isinstance(exc, ParameterNotDeclaredException):
                r.crashes += 1
                if len(r.errors) < 5:
                    r.errors.append(f'{parameters}: {traceback.format_exc(limit=8)}')
                return
            successful, reason = False, str(exc)
        else:
            successful, reason = outcome.successful, outcome.reason
        r.attempts += 1
        after = _snapshot(self.node)
        if successful:
            r.accepted += 1
            last = {p.name: p for p in parameters}           # a repeated name: the last wins
            for p in last.values():
                stored = self.node._parameters.get(p.name)
                if p.type_ == Parameter.Type.NOT_SET:
                    ok = stored is None
                else:
                    ok = stored is not None and _close(stored.value, p.value)
                if not ok:
                    r.wrong_after_acceptance += 1
                    if len(r.errors) < 5:
                        r.errors.append(f'accepted {p.name}={p.value!r}, stored '
                                        f'{getattr(stored, "value", None)!r}')
        else:
            r.refused += 1
            if not reason or not reason.strip():
                r.refused_without_reason += 1
            if not _same(before, after):
                r.changed_after_refusal += 1
                if len(r.errors) < 5:
                    r.errors.append(f'refused {parameters} ({reason}) but the node changed')

    def run(self, attempts):
        start = time.monotonic()
        for _ in range(attempts):
            self.attempt(self.maker.parameters())
        self.result.wall_s = time.monotonic() - start
        return self.result


def _close(stored, given):
    """A stored value equals the one given, up to the lossless int -> float conversions."""
    if isinstance(given, (list, tuple)) or hasattr(given, 'tolist'):
        stored, given = list(stored), list(given)
        return len(stored) == len(given) and all(_close(a, b) for a, b in zip(stored, given))
    if isinstance(given, float) and math.isnan(given):
        return isinstance(stored, float) and math.isnan(stored)
    return stored == given
