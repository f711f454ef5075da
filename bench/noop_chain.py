"""The machine's floor for the node graph: a no-op rclpy chain of the same shape.

One process per role (``python bench/noop_chain.py ROLE [options]``), with the graph's
processes, topics, message types, QoS and triggers, and no work: each node answers its trigger
with messages built once (only the stamp changes). ``bench/bench_realtime.py`` starts the six
roles and measures their CPU per tick beside the product's, in the same run.

Roles and their topics (``--topics full``: every per-tick topic of the real-time graph;
``lean``: the analysis topics, ``/auv/controller/sliding``, ``/auv/observer/state``,
``/auv/thrusters/saturation`` and ``/auv/sim/true_disturbance``, every ``--decimation`` ticks):

* plant_sim: a 100 Hz steady timer publishes pose, twist, sim/state, sim/true_disturbance;
  takes thrust and wrench_achieved (the latter's stamp gives the state-to-thrust latency);
* reference: pose -> reference pose, twist, accel;
* observer: pose + twist + wrench_achieved -> disturbance_estimate, observer/state;
* controller: pose + twist + the reference + the estimate; on each state -> wrench_command,
  controller/sliding;
* allocator: wrench_command -> thrusters/command, wrench_achieved, thrusters/saturation;
* recorder: every topic, raw (serialized) callbacks.

``--estimator``: the shape of ``estimator.enabled`` (``config/vehicle.yaml``): the observer
publishes ``/auv/state_estimate/pose`` and ``/twist`` first, on the same trigger, and the
controller takes them instead of ``/auv/pose`` and ``/auv/twist``, triggered by the estimate's
twist (one hop more on the state-to-thrust path).

``--io objects`` publishes message objects and takes deserialized ones (what rclpy does by
default); ``--io bytes`` publishes serialized bytes and takes raw bytes (the cheapest rclpy
offers). ``--executor events|single`` as ``auv_ppsmc.ros.node_util``; ``--recorder spin``
uses ``rclpy.spin`` (a SingleThreadedExecutor) for the recorder, ``poll`` takes every
subscription's messages every ``--poll-period`` s (default 0.1, the product recorder's
``poll_period``) without waiting on them; ``--poll-inputs``: the controller takes the reference
and the estimate when its trigger arrives, plant_sim the thrust and the achieved wrench at its
tick, without waking for them (as the product's do).
``--priority P``: SCHED_FIFO P for the control chain's roles, as the product's ``--real-time``
launch. On SIGINT each role prints
one JSON line of its counters and exits.
"""

import argparse
import json
from pathlib import Path
import signal
import sys
import time

import rclpy
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.type_support import check_is_valid_msg_type
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

TYPES = {
    '/auv/pose': PoseStamped, '/auv/twist': TwistStamped,
    '/auv/sim/state': Float64MultiArray, '/auv/sim/true_disturbance': WrenchStamped,
    '/auv/reference/pose': PoseStamped, '/auv/reference/twist': TwistStamped,
    '/auv/reference/accel': AccelStamped, '/auv/disturbance_estimate': WrenchStamped,
    '/auv/observer/state': Float64MultiArray, '/auv/wrench_command': WrenchStamped,
    '/auv/controller/sliding': Float64MultiArray, '/auv/thrusters/command': Float64MultiArray,
    '/auv/wrench_achieved': WrenchStamped, '/auv/thrusters/saturation': Float64,
}
#: --estimator: the observer's state estimate, by the measured state the controller then no
#: longer takes.
ESTIMATE_OF = {'/auv/pose': '/auv/state_estimate/pose',
               '/auv/twist': '/auv/state_estimate/twist'}
ANALYSIS = ('/auv/sim/true_disturbance', '/auv/observer/state', '/auv/controller/sliding',
            '/auv/thrusters/saturation')
ARRAY_SIZES = {'/auv/sim/state': 12, '/auv/observer/state': 48, '/auv/controller/sliding': 66,
               '/auv/thrusters/command': 8}

#: --poll-inputs: the inputs a role takes on its trigger instead of on arrival (in real time
#: the product's controller takes them when a state is complete, plant_sim at its tick).
POLLED = {'controller': ('/auv/reference/pose', '/auv/reference/twist', '/auv/reference/accel',
                         '/auv/disturbance_estimate'),
          'plant_sim': ('/auv/thrusters/command', '/auv/wrench_achieved')}
#: The roles that get SCHED_FIFO with --priority (the product's control chain).
CHAIN = ('plant_sim', 'observer', 'controller', 'allocator')
#: role -> (inputs, trigger input, outputs); plant_sim's trigger is its timer.
ROLES = {
    'plant_sim': (('/auv/thrusters/command', '/auv/wrench_achieved'), None,
                  ('/auv/pose', '/auv/twist', '/auv/sim/state', '/auv/sim/true_disturbance')),
    'reference': (('/auv/pose',), '/auv/pose',
                  ('/auv/reference/pose', '/auv/reference/twist', '/auv/reference/accel')),
    'observer': (('/auv/pose', '/auv/twist', '/auv/wrench_achieved'), '/auv/twist',
                 ('/auv/disturbance_estimate', '/auv/observer/state')),
    'controller': (('/auv/pose', '/auv/twist', '/auv/reference/pose', '/auv/reference/twist',
                    '/auv/reference/accel', '/auv/disturbance_estimate'), '/auv/twist',
                   ('/auv/wrench_command', '/auv/controller/sliding')),
    'allocator': (('/auv/wrench_command',), '/auv/wrench_command',
                  ('/auv/thrusters/command', '/auv/wrench_achieved',
                   '/auv/thrusters/saturation')),
    'recorder': (tuple(TYPES), None, ()),
}


def estimator_shape():
    """--estimator: TYPES with the state estimate, ROLES with the observer publishing it and
    the controller taking it (triggered by its twist)."""
    TYPES.update({estimate: TYPES[measured] for measured, estimate in ESTIMATE_OF.items()})
    inputs, trigger, outputs = ROLES['observer']
    ROLES['observer'] = (inputs, trigger, tuple(ESTIMATE_OF.values()) + outputs)
    inputs, trigger, outputs = ROLES['controller']
    ROLES['controller'] = (tuple(ESTIMATE_OF.get(t, t) for t in inputs), ESTIMATE_OF[trigger],
                           outputs)
    ROLES['recorder'] = (tuple(TYPES), None, ())


def template(topic):
    """The message published on ``topic`` (built once)."""
    cls = TYPES[topic]
    msg = cls()
    if cls is Float64MultiArray:
        n = ARRAY_SIZES[topic]
        msg.layout.dim = [MultiArrayDimension(label='x:' + ','.join(['a'] * n), size=n,
                                              stride=n)]
        msg.data = [0.5] * n
    elif cls is not Float64:
        msg.header.frame_id = 'map_ned'
    return msg


class NoopNode(Node):
    """One role of the no-op chain."""

    def __init__(self, role, args):
        super().__init__(role)
        self.role, self.args = role, args
        inputs, self.trigger, outputs = ROLES[role]
        self.outputs = [t for t in outputs
                        if args.topics == 'full' or t not in ANALYSIS or args.decimation > 0]
        self.pubs = {t: self.create_publisher(TYPES[t], t, QOS) for t in self.outputs}
        self.msgs = {t: template(t) for t in self.outputs}
        self.bytes = {t: serialize_message(m) for t, m in self.msgs.items()}
        raw = args.io == 'bytes' or role == 'recorder'
        self.taken = 0
        self.published = 0
        self.ticks = 0
        self.latency_ns = []
        self.period_ns = []
        self.last_timer = None
        polled = POLLED.get(role, ()) if args.poll_inputs else ()
        self.subs = [self.create_subscription(TYPES[t], t, self._callback(t), QOS, raw=raw)
                     for t in inputs if t not in polled]
        self.polled = []                 # taken on the trigger, never waking the node
        self.polled_topics = polled
        for t in polled:
            check_is_valid_msg_type(TYPES[t])
            with self.handle:
                self.polled.append((_rclpy.Subscription(self.handle, TYPES[t], t,
                                                        QOS.get_c_qos_profile()), TYPES[t]))
        self.stamp = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if role == 'plant_sim':
            self.create_timer(1.0 / args.rate, self.on_timer, clock=steady)
        self.watchdog = None
        if role in ('controller', 'allocator') and args.extra == 'timer':
            self.create_timer(1.0 / args.rate, lambda: None, clock=steady)
        elif role in ('controller', 'allocator') and args.extra == 'reset':
            self.watchdog = self.create_timer(0.2, lambda: None, clock=steady)

    def _callback(self, topic):
        def callback(msg):
            self.taken += 1
            if topic == self.trigger:
                self.answer()
            elif self.role == 'plant_sim' and topic == '/auv/wrench_achieved':
                self.latency_ns.append(time.time_ns() - self.stamp)
        return callback

    def publish(self, stamp_ns):
        self.ticks += 1
        for t in self.outputs:
            if t in ANALYSIS and self.args.topics == 'lean' and \
                    self.ticks % self.args.decimation:
                continue
            if self.args.io == 'bytes':
                self.pubs[t].publish(self.bytes[t])
            else:
                msg = self.msgs[t]
                if hasattr(msg, 'header'):
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
                self.pubs[t].publish(msg)
            self.published += 1

    def answer(self):
        if self.watchdog is not None:
            self.watchdog.reset()
        self.take_polled()
        self.work()
        self.publish(time.time_ns())

    def take_polled(self):
        """--poll-inputs: take what waits in the polled subscriptions (plant_sim: the latency
        to the achieved wrench's reception, as the product's)."""
        for (subscription, msg_type), topic in zip(self.polled, self.polled_topics):
            while True:
                taken = subscription.take_message(msg_type, True)
                if taken is None:
                    break
                self.taken += 1
                if topic == '/auv/wrench_achieved' and self.stamp is not None:
                    received = taken[1].get('received_timestamp') or time.time_ns()
                    self.latency_ns.append(received - self.stamp)

    def work(self):
        if self.args.work_us > 0:
            end = time.thread_time() + self.args.work_us * 1e-6
            while time.thread_time() < end:
                pass

    def on_timer(self):
        now = time.monotonic_ns()
        if self.last_timer is not None:
            self.period_ns.append(now - self.last_timer)
        self.last_timer = now
        self.take_polled()
        self.stamp = time.time_ns()
        self.work()
        self.publish(self.stamp)

    def counters(self):
        return {'role': self.role, 'taken': self.taken, 'published': self.published,
                'ticks': self.ticks, 'latency_ns': self.latency_ns[-20000:],
                'period_ns': self.period_ns[-20000:]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('role', choices=sorted(ROLES))
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--topics', choices=('full', 'lean'), default='full')
    parser.add_argument('--decimation', type=int, default=10)
    parser.add_argument('--io', choices=('objects', 'bytes'), default='objects')
    parser.add_argument('--executor', choices=('events', 'single'), default='events')
    parser.add_argument('--recorder', choices=('spin', 'events', 'poll'), default='spin')
    parser.add_argument('--poll-period', type=float, default=0.1,
                        help='--recorder poll: seconds between takes (the recorder node\'s '
                             'poll_period default)')
    parser.add_argument('--poll-inputs', action='store_true',
                        help='the controller takes the reference and the estimate when its '
                             'trigger arrives, plant_sim its inputs at its tick, without '
                             'waking for them (as the product)')
    parser.add_argument('--work-us', type=float, default=0.0,
                        help='busy Python work per trigger in every role (calibration)')
    parser.add_argument('--extra', choices=('none', 'timer', 'reset'), default='none',
                        help='controller and allocator: plus a 100 Hz timer, or a timer reset '
                             'per trigger (a watchdog)')
    parser.add_argument('--estimator', action='store_true',
                        help='the shape with the state estimator (the observer publishes the '
                             'state estimate, the controller takes it)')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority (and locked memory) of the control chain '
                             '(plant_sim, observer, controller, allocator), as the product '
                             'asks it (auv_ppsmc.ros.node_util.apply_realtime); 0: off')
    args, ros_args = parser.parse_known_args(argv)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    if args.estimator:
        estimator_shape()
    rclpy.init(args=ros_args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = NoopNode(args.role, args)
    if args.priority and args.role in CHAIN:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from auv_ppsmc.ros.node_util import apply_realtime
        apply_realtime(args.priority)
    mode = args.recorder if args.role == 'recorder' else args.executor
    if mode == 'poll':
        handles = [(s.handle, s.msg_type) for s in node.subs]
        while not stop:
            time.sleep(args.poll_period)
            for handle, cls in handles:
                while handle.take_message(cls, True) is not None:
                    node.taken += 1
    else:
        if mode == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop:
            executor.spin_once(timeout_sec=0.1)
    print(json.dumps(node.counters()), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
