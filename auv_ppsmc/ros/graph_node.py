"""``GraphNode``: what the graph's nodes share (a thin base, after demo_nodes_py's class-per-node).

In: the node's schema groups (``auv_ppsmc.config``) and its subscriptions (raw CDR, decoded by
``wire`` and checked by ``validate``). Out: its publishers (bytes or messages), one
``/diagnostics`` status, the start barrier. Parameters of every node, besides its schema groups
and ``input.*``: ``lockstep``, ``wait_for``, ``stale_timeout_periods`` (the grace time),
``late_timeout_periods``, ``analysis_period_ticks``, ``realtime.priority``,
``realtime.lock_memory``, ``realtime.cpu_latency_us`` (see :class:`GraphNode`). Why each is as
it is: docs/node_graph.md and docs/realtime.md.
"""

import math
import struct
import time

from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray

from auv_ppsmc.ros import validate, wire
from auv_ppsmc.ros.durations import DurationHistogram
from auv_ppsmc.ros.node_util import (apply_realtime, CpuLatencyRequest, Diagnostics,
                                     PolledSubscription, SHUTDOWN_RACE)
from auv_ppsmc.ros.params import ParameterBinding, SafeParameterService
from auv_ppsmc.ros.topics import (ANALYSIS, DATA_DEPTH, data_qos, expected_subscribers,
                                  LOCKSTEP_WRITER_DEPTH, name, TOPICS)
from auv_ppsmc.ros.validate import InputValidator, MALFORMED, SLUGS

_PUBLISHED = {key: f'published.{key}' for key in TOPICS}      # the diagnostic counters


class Readiness:
    """A node's part of the start barrier: its publishers matched by the expected readers, and
    its subscriptions by the expected writers.

    ``watch(key, publisher)`` registers a publisher of topic ``key``, ``watch_reader(key,
    subscription)`` a subscription; :meth:`missing` lists ``topic (have/need)`` of those not yet
    matched by the nodes in ``present``. Both sides count: DDS matches a writer and a reader
    independently, and a reader that has not matched its writer yet drops what it is sent
    until a retransmission (measured: the first thrust 90-320 ms late in 2 of 5 real-time
    starts with the writers' side alone).
    """

    def __init__(self, present):
        self.present = tuple(present)
        self._watched = []

    def watch(self, key, publisher):
        need = expected_subscribers(key, self.present)
        if need:
            self._watched.append((publisher.topic_name, publisher.get_subscription_count, need))
        return publisher

    def watch_reader(self, key, subscription):
        if TOPICS[key].publisher.split()[0] in self.present:
            self._watched.append((subscription.topic_name, subscription.get_publisher_count, 1))
        return subscription

    def missing(self):
        out = []
        for topic, count, need in self._watched:
            have = count()
            if have < need:
                out.append(f'{topic} ({have}/{need})')
        return out

    def ready(self):
        return not self.missing()


#: How long a dropped input keeps the node's status at WARN (s).
WARN_HOLD_S = 2.0
#: The schema group every graph node declares: the bounds of its input checks.
INPUT_GROUP = 'input.'

_LEVELS = {Diagnostics.OK: 0, Diagnostics.WARN: 1, Diagnostics.ERROR: 2, Diagnostics.STALE: 3}


def _describe(text, read_only=False):
    return ParameterDescriptor(description=text, read_only=read_only)


#: Default of ``stale_timeout_periods``: the grace time, 0.2 s at 100 Hz. An input late or
#: missing for less than this is bridged (the chain holds its last values and goes on); past it
#: the node reacts as to an outage (zero thrust, ERROR, a transient restart when data returns).
GRACE_PERIODS = 20.0
#: Default of ``analysis_period_ticks`` (real time; lock-step publishes every tick).
ANALYSIS_PERIOD_TICKS = 10


class GraphNode(Node):
    """What the graph nodes share (a thin base, after demo_nodes_py's class-per-node).

    * schema parameters through :class:`ParameterBinding` (``groups``, plus ``input.*``, the
      bounds of the input checks, live; ``rate_hz`` is refused live: it is the whole loop's);
    * the ROS-only, read-only (startup) parameters ``lockstep`` (default: ``use_sim_time``),
      ``wait_for`` (comma-separated node names of the start barrier, '' = none),
      ``stale_timeout_periods`` (the grace time, default :data:`GRACE_PERIODS`),
      ``late_timeout_periods`` (default the grace time, 0 = off: an input whose stamp is older
      than this by the node's clock when it is handled is late, see :meth:`skip_if_late`: a
      backlog from past the grace time is not acted on, a merely late newest input is),
      ``analysis_period_ticks`` (real time: the :data:`ANALYSIS` topics every N ticks, 0 =
      never), ``realtime.priority`` / ``realtime.lock_memory`` (SCHED_FIFO priority, 0 =
      off, and mlockall; :func:`auv_ppsmc.ros.node_util.apply_realtime`) and
      ``realtime.cpu_latency_us`` (the machine's CPU wake-up latency asked while the node
      lives, -1 = no request; :class:`auv_ppsmc.ros.node_util.CpuLatencyRequest`);
    * one ``/diagnostics`` status with counters ``published.<topic>``, ``received.<topic>``,
      ``dropped.<topic>``, ``dropped.<reason>``, the level of the worst active fault
      (published at once when the level changes) and, in real time, the node's latency from
      the state's stamp to its output (``latency_ms_p50/p99/max``, :meth:`note_latency`);
    * raw (CDR) subscriptions decoded by :mod:`auv_ppsmc.ros.wire` and checked
      (:class:`auv_ppsmc.ros.validate.InputValidator`: malformed, non-finite, beyond
      ``input.max_abs``, non-unit quaternion, pitch near +-90 deg, stamps invalid, duplicated,
      out of order or from the future); a bad message is dropped before the node sees it: the
      node keeps its last good state; counted, WARN for ``WARN_HOLD_S`` with a message saying
      what was dropped and how often;
    * the start barrier: ``ready`` in the status once the node's publishers are matched.

    A subclass calls :meth:`start_barrier` at the end of its ``__init__``; :meth:`on_started`
    runs once the barrier is passed (at once without ``wait_for``).
    """

    def __init__(self, name, groups, extra_check=None, **node_kwargs):
        services = node_kwargs.pop('start_parameter_services', True)
        super().__init__(name, start_parameter_services=False, **node_kwargs)
        if services:
            self._parameter_service = SafeParameterService(self)
        self._extra_check = extra_check
        self.diag = Diagnostics(self, rate_hz=1.0)
        self.diag.before_publish = self._latency_values
        self._faults = {}
        self._warn_until = 0.0
        self._recent_drops = {}
        self._polled = []                # (PolledSubscription, its checked callback)
        self.received_ns = None          # poll_inputs: the reception time of the message
        groups = list(groups) + ([INPUT_GROUP] if INPUT_GROUP not in groups else [])
        self.binding = ParameterBinding(self, groups, on_change=self._settings_changed,
                                        extra_check=self._check_candidate)
        self._run_rate = self.settings['rate_hz']
        #: Control period 1 / rate_hz (s); rate_hz cannot change live (_check_candidate).
        self.dt = 1.0 / self._run_rate
        self.validator = InputValidator(self.settings)
        sim_time = bool(self.get_parameter('use_sim_time').value)
        self.sim_time = sim_time
        self.lockstep = bool(self.declare_parameter('lockstep', sim_time, _describe(
            'Lock-step protocol (exact joins by stamp); default: use_sim_time.', True),
        ).value)
        text = self.declare_parameter('wait_for', '', _describe(
            'Comma-separated node names of the start barrier ("" = no barrier).', True)).value
        self.wait_for = tuple(n.strip() for n in text.split(',') if n.strip())
        self.stale_timeout_periods = float(self.declare_parameter(
            'stale_timeout_periods', GRACE_PERIODS, _describe(
                'The grace time in control periods (real time): an input late or missing for '
                'less than this is bridged; past it the node reacts as to an outage.',
                True)).value)
        if not self.stale_timeout_periods > 0:
            raise ValueError('stale_timeout_periods must be > 0')
        self.late_timeout_periods = float(self.declare_parameter(
            'late_timeout_periods', GRACE_PERIODS, _describe(
                'Real time: an input stamped more than this many control periods before the '
                "node's clock when it is handled is late and not used (default: the grace "
                'time; 0 = no check, e.g. for a driver whose clock is not synchronised).',
                True)).value)
        if not self.late_timeout_periods >= 0:
            raise ValueError('late_timeout_periods must be >= 0')
        #: Age (ns) beyond which an input is stale: the grace time (both read-only).
        self.stale_ns = int(self.stale_timeout_periods * self.dt * 1e9)
        self._late_ns = self.late_timeout_periods * self.dt * 1e9
        #: Real time with the late check on (:meth:`skip_if_late`).
        self._late_check = bool(not self.lockstep and self.late_timeout_periods)
        #: ``now_ns()``: the node's ROS time (ns): the system clock itself without sim time
        #: (no Python frame on the per-message paths), else the node clock.
        self.now_ns = self._node_clock_ns if sim_time else time.time_ns
        self._raw_publish = {}           # key -> (publisher, its handle's publish_raw)
        period = int(self.declare_parameter(
            'analysis_period_ticks', ANALYSIS_PERIOD_TICKS, _describe(
                'Real time: publish the analysis topics (' + ', '.join(
                    TOPICS[k].name for k in ANALYSIS) + ') every this many ticks (0 = never); '
                'lock-step publishes them every tick.', True)).value)
        if period < 0:
            raise ValueError('analysis_period_ticks must be >= 0')
        self.analysis_period = 1 if self.lockstep else period
        self._analysis_count = {}
        self.latency = DurationHistogram()   # real time: state-to-output latencies
        self._start_realtime()
        self.readiness = Readiness(self.wait_for)
        self.started = False
        self._barrier_timer = None
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag.set_value('ready', False)
        self.diag.set_value('mode', 'lockstep' if self.lockstep else 'real-time')
        self.diag.set_value('sim_time', sim_time)

    def _start_realtime(self):
        """``realtime.priority`` > 0: SCHED_FIFO for every thread of the process (and mlockall
        with ``realtime.lock_memory``); ``realtime.cpu_latency_us`` >= 0: the CPU wake-up
        latency request, held until the node is destroyed; one WARN for each the system
        refuses, and the node runs on."""
        priority = int(self.declare_parameter('realtime.priority', 0, _describe(
            'SCHED_FIFO priority of this process (1-99; 0 = the normal scheduler).',
            True)).value)
        lock = bool(self.declare_parameter('realtime.lock_memory', True, _describe(
            'With realtime.priority: lock the memory of the process (mlockall).', True)).value)
        latency = int(self.declare_parameter('realtime.cpu_latency_us', -1, _describe(
            'While this node lives, ask that no CPU take longer than this (us) to wake from '
            'idle (/dev/cpu_dma_latency; 0: idle CPUs poll; -1: no request).', True)).value)
        if not 0 <= priority <= 99:
            raise ValueError(f'realtime.priority = {priority}: must be 0 (off) to 99')
        if latency < -1:
            raise ValueError(f'realtime.cpu_latency_us = {latency}: must be -1 (off) or >= 0')
        self.cpu_latency = CpuLatencyRequest(latency)
        self.diag.set_value('cpu_latency_us', latency if self.cpu_latency.held else -1)
        if self.cpu_latency.problem:
            self.get_logger().warn(self.cpu_latency.problem)
            self.diag.set_value('cpu_latency_problem', self.cpu_latency.problem)
        state = apply_realtime(priority, lock)
        self.diag.set_value('realtime_priority', state.priority)
        self.diag.set_value('memory_locked', state.memory_locked)
        if state.problem:
            self.get_logger().warn(state.problem)
            self.diag.set_value('realtime_problem', state.problem)

    # --- settings ------------------------------------------------------------------------

    @property
    def settings(self):
        return self.binding.settings

    def skip_if_late(self, what, stamp_ns, counter):
        """Real time: True (counted in ``counter``, fault ``late`` WARN) when the input ``what``
        stamped ``stamp_ns`` is late: older by the node's clock now than
        ``late_timeout_periods`` periods (never when the check is off, nor in lock-step). A
        message that waited in a queue (a starved process, a backlog after a stall) is late:
        acting on it would command from old data."""
        if not self._late_check:
            return False
        late = self.now_ns() - stamp_ns
        if late <= self._late_ns:
            return False
        self.diag.increment(counter)
        self.set_fault('late', Diagnostics.WARN,
                       f'{what} {late / 1e6:.1f} ms old when handled (late, or the clocks '
                       'are not synchronised): skipped')
        return True

    def _check_candidate(self, settings):
        """Refusal reason for candidate settings (startup and every live change), or None:
        a live ``rate_hz`` change, the node's ``extra_check``, then :meth:`check_settings`
        (the objects the node would build from them must build)."""
        run_rate = getattr(self, '_run_rate', None)
        if run_rate is not None and settings['rate_hz'] != run_rate:
            return (f'rate_hz cannot change live (it is {run_rate:g} Hz): the rate is the whole '
                    'loop\'s (every node\'s period, the plant\'s tick grid, the stability '
                    'check); start the graph again with the new rate')
        try:
            reason = self._extra_check(settings) if self._extra_check is not None else None
            if reason:
                return reason
            self.check_settings(settings)
        except (ValueError, ArithmeticError) as exc:      # LinAlgError is a ValueError
            return f'the configuration cannot be used: {exc}'
        return None

    def check_settings(self, settings):
        """Build (and discard) what :meth:`on_settings` would build from ``settings``; raise
        ValueError or ArithmeticError if that fails. Subclasses override; must not use the
        node's state (it runs at startup too, before the node is complete)."""

    def on_parameter_error(self, names, exc):
        """A parameter callback failed unexpectedly (see ``params.set_parameter_messages``)."""
        self.diag.increment('parameter_errors')
        self.set_fault('parameters', Diagnostics.ERROR, f'setting {names} failed: {exc!r}')

    def _settings_changed(self, settings):
        self.validator.configure(settings)
        self.on_settings(settings)
        self.refresh_status()

    def on_settings(self, settings):
        """Apply a live change (from the next tick); subclasses override."""

    # --- publishing and subscribing --------------------------------------------------------

    def publisher(self, key, msg_type, qos=None):
        """Publisher of topic ``key`` (default name, data QoS; in lock-step a deeper history,
        :data:`~auv_ppsmc.ros.topics.LOCKSTEP_WRITER_DEPTH`), watched by the barrier."""
        depth = LOCKSTEP_WRITER_DEPTH if self.lockstep else DATA_DEPTH
        pub = self.create_publisher(msg_type, name(key), qos or data_qos(depth))
        return self.readiness.watch(key, pub)

    def send(self, key, pub, msg):
        """Publish (a message, or its CDR bytes from :mod:`auv_ppsmc.ros.convert`) and count;
        nothing once the context is shut down (as :func:`node_util.publish_unless_shut_down`).
        Bytes go straight to the publisher handle's ``publish_raw``, which is what
        ``Publisher.publish`` calls for them (without its Python frames)."""
        raw = self._raw_publish.get(key)
        if raw is None or raw[0] is not pub:
            raw = self._raw_publish[key] = (pub, pub.handle.publish_raw)
        try:
            if type(msg) is bytes:
                raw[1](msg)
            else:
                pub.publish(msg)
        except SHUTDOWN_RACE:
            if self.context.ok():
                raise
            return
        counts, counter = self.diag.counts, _PUBLISHED[key]
        counts[counter] = counts.get(counter, 0) + 1

    def analysis_due(self, key):
        """Whether this tick's message on the analysis topic ``key`` is to be published
        (every tick in lock-step; every ``analysis_period_ticks`` ticks in real time)."""
        if self.analysis_period == 1:
            return True
        count = self._analysis_count.get(key, 0)
        self._analysis_count[key] = count + 1
        return bool(self.analysis_period) and count % self.analysis_period == 0

    def _node_clock_ns(self):
        """The node clock's time (ns): :attr:`now_ns` under sim time."""
        return self.get_clock().now().nanoseconds

    def note_latency(self, stamp_ns):
        """Real time: record the age of the state stamped ``stamp_ns`` as this node answers it
        (the latency from the state to this node's output; for a polled input, to the time the
        middleware received it: :attr:`received_ns`)."""
        if not self.sim_time:
            self.latency.add((self.received_ns or time.time_ns()) - stamp_ns)

    def _latency_values(self):
        latency = self.latency
        if len(latency):
            self.diag.set_value('latency_ms_p50', f'{latency.percentile_ms(50):.4f}')
            self.diag.set_value('latency_ms_p99', f'{latency.percentile_ms(99):.4f}')
            self.diag.set_value('latency_ms_max', f'{latency.max_ms:.4f}')
            self.diag.set_value('latency_samples', len(latency))

    def subscribe(self, key, msg_type, callback, qos=None, poll=False):
        """Raw subscription to topic ``key``: each message is decoded (:mod:`auv_ppsmc.ros.wire`)
        and checked (:attr:`validator`), a bad one dropped and counted; ``callback`` gets the
        good ones: a :class:`~auv_ppsmc.ros.wire.Sample` of a stamped type, ``(label, values)``
        of a Float64MultiArray, the float of a Float64. ``poll``: its messages wake nobody;
        they are handled, in order, when the node calls :meth:`poll_inputs`."""
        received = f'received.{key}'
        count = wire.STAMPED_VALUES.get(msg_type)
        pose = msg_type is PoseStamped
        diag, validator, now_ns, drop = self.diag, self.validator, self.now_ns, self.drop

        stamped = count is not None
        check_sample, check_values = validator.check_sample, validator.check_values
        if stamped:                            # the per-message path: one frame, one unpack
            decode, numbers = wire.stamped_decoder(count), None
        elif msg_type is Float64MultiArray:
            decode, numbers = wire.array_decoder(), (lambda sample: sample[1])
        elif msg_type is Float64:
            decode, numbers = wire.decode_float64, (lambda sample: (sample,))
        else:
            raise TypeError(f'GraphNode.subscribe: no decoder for {msg_type.__name__}')

        def general(data):
            try:
                sample = decode(data)
            except wire.WireError:
                drop(key, MALFORMED)
                return
            why = (check_sample(key, sample, now_ns(), pose) if stamped
                   else check_values(numbers(sample)))
            if why is not None:
                drop(key, why)
                return
            callback(sample)

        if stamped:
            checked = self._stamped_path(key, received, decode.layout, pose, callback, general)
        else:
            counts = diag.counts

            def checked(data):
                counts[received] = counts.get(received, 0) + 1
                general(data)
        if poll:
            subscription = PolledSubscription(self, msg_type, name(key), qos or data_qos())
            self._polled.append((subscription, checked))
            return self.readiness.watch_reader(key, subscription)
        return self.readiness.watch_reader(key, self.create_subscription(
            msg_type, name(key), checked, qos or data_qos(), raw=True))

    def _stamped_path(self, key, received, layout, pose, callback, general):
        """A stamped subscription's per-message function: the message that fits the decoder's
        ``layout`` (little endian, the last frame) and passes every check is decoded and
        checked here in one function (the validator's checks on the fields, in its order);
        any other goes to ``general`` (decode, :meth:`InputValidator.check_sample`), which
        decides as it always did. Equal message for message (test/ros/test_validate.py)."""
        counts, validator, now_ns = self.diag.counts, self.validator, self.now_ns
        last_stamp, isfinite, quaternion_problem = (validator.last_stamp, math.isfinite,
                                                    validate.quaternion_problem)
        new, sample, ns = tuple.__new__, wire.Sample, 1_000_000_000   # Sample without its lambda

        def checked(data):
            counts[received] = counts.get(received, 0) + 1
            fmt = layout[0]
            if fmt is not None and data[:2] == b'\x00\x01':
                try:
                    fields = fmt.unpack_from(data)
                except struct.error:
                    fields = None
                if fields is not None and fields[3] == layout[1] and fields[2] == len(fields[3]):
                    sec, nanosec, values = fields[0], fields[1], fields[4:]
                    if (isfinite(sum(values)) and max(map(abs, values)) <= validator.max_abs
                            and (not pose or quaternion_problem(
                                *values[3:7], validator.tolerance, validator.sin_limit) is None)
                            and sec >= 0 and nanosec < ns):
                        stamp, last = sec * ns + nanosec, last_stamp.get(key)
                        future = validator.max_future_ns
                        if (last is None or stamp > last) and not (
                                future > 0 and 0 < now_ns() < stamp - future):
                            last_stamp[key] = stamp
                            callback(new(sample, (stamp, sec, nanosec, layout[2], values)))
                            return
            general(data)
        return checked

    def poll_inputs(self):
        """Handle every message waiting in the ``poll`` subscriptions, as their callbacks
        would have on arrival (decoded, checked, counted); while a callback runs,
        :attr:`received_ns` is the time (system clock, ns) the middleware received its
        message (None outside them, or where the middleware gives none)."""
        for subscription, checked in self._polled:
            take = subscription.take                  # per message: no generator, no frame
            while (taken := take()) is not None:
                self.received_ns = taken[1].get('received_timestamp') or None
                checked(taken[0])
        self.received_ns = None

    def destroy_node(self):
        self.cpu_latency.close()
        polled, self._polled = self._polled, []
        for subscription, _ in polled:
            subscription.destroy()
        super().destroy_node()

    def drop(self, key, why):
        """Count a dropped input message; WARN for ``WARN_HOLD_S``, the message naming each
        kind of drop of that time and how many there were."""
        self.diag.increment(f'dropped.{key}')
        self.diag.increment(f'dropped.{SLUGS.get(why, "other")}')
        self.diag.increment('dropped')
        now = time.monotonic()
        if now > self._warn_until:
            self._recent_drops.clear()
        self._warn_until = now + WARN_HOLD_S
        entry = (why, name(key))
        self._recent_drops[entry] = self._recent_drops.get(entry, 0) + 1
        text = ', '.join(f'dropped {w} {topic} (x{n})'
                         for (w, topic), n in self._recent_drops.items())
        self.set_fault('dropped', Diagnostics.WARN, text)

    # --- status ----------------------------------------------------------------------------

    def set_fault(self, fault, level, message):
        """Raise (or update) a named fault; the status shows the worst one."""
        level = bytes([level]) if isinstance(level, int) else bytes(level)
        self._faults[fault] = (level, message)
        self.refresh_status()

    def clear_fault(self, fault):
        if self._faults.pop(fault, None) is not None:
            self.refresh_status()

    def has_fault(self, fault):
        return fault in self._faults

    def refresh_status(self):
        """Recompute level and message; publish at once if the level changed."""
        if 'dropped' in self._faults and time.monotonic() > self._warn_until:
            del self._faults['dropped']
        if self._faults:
            level, message = max(self._faults.values(), key=lambda f: _LEVELS[f[0]])
            message = '; '.join(m for _, m in self._faults.values())
        else:
            level = Diagnostics.OK
            message = self.running_message()
        changed = level != self.diag.level
        self.diag.set_status(level, message)
        if changed:
            self.diag.publish(force=True)

    def running_message(self):
        if not self.started:
            return 'waiting for the start barrier'
        return 'running'

    # --- start barrier ---------------------------------------------------------------------

    def start_barrier(self):
        """Wait (steady timer) until the publishers are matched, then :meth:`on_started`."""
        if not self.wait_for:
            self._pass_barrier()
            return
        self._barrier_timer = self.create_timer(0.02, self._check_barrier, clock=self.steady)
        self.refresh_status()

    def _check_barrier(self):
        if self.started:
            return      # rclpy 7.1.6's EventsExecutor can fire a timer destroyed in its callback
        missing = self.readiness.missing()
        self.diag.set_value('waiting_for', ', '.join(missing))
        if not missing:
            self._barrier_timer.cancel()
            self.destroy_timer(self._barrier_timer)
            self._barrier_timer = None
            self._pass_barrier()

    def _pass_barrier(self):
        self.started = True
        self.diag.set_value('ready', True)
        self.diag.set_value('waiting_for', '')
        self.refresh_status()
        self.diag.publish(force=True)
        self.on_started()

    def on_started(self):
        """Called once the start barrier is passed; subclasses override."""
