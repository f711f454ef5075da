"""The ``recorder`` node: every topic of the graph into a rosbag2-compatible MCAP bag.

Subscribes: the ``topics`` it is given (``name`` or ``name:pkg/msg/Type``) and, with
``discover``, every published topic starting with ``discover_prefix``; raw CDR, written as
received.
Publishes: ``/diagnostics`` (its message counts).
Parameters: ``bag_path`` (required; must not exist or be empty), ``topics``, ``discover``
(true), ``discover_prefix`` (''), ``flush_period`` (0.1 s), ``poll_period`` (0.1 s: take and
write every waiting message that often, then flush if due; 0: a callback per message). A
SIGKILL loses at most about max(poll_period, flush_period).
Diagnostics: ``messages``, ``write_errors``, ``flushed``, a count per topic.
Modes: log time is the receive time on the node clock (sim time with ``use_sim_time``). The
bag is readable after every flush and closed on any stop: docs/recording.md.
"""

import bisect
import sys
import time
from typing import Dict, Iterable, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
    qos_profile_parameter_events)

from auv_ppsmc.ros.bag import (
    DEFAULT_FLUSH_PERIOD, BagError, BagReader, BagWriter, MessageDefinitionError,
    qos_profile_to_dict)
from auv_ppsmc.ros import wire
from auv_ppsmc.ros.node_util import PolledSubscription, run

WELL_KNOWN_TYPES = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/rosout': 'rcl_interfaces/msg/Log',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
DEFAULT_TOPICS = list(WELL_KNOWN_TYPES)
DISCOVERY_PERIOD = 0.5
DIAGNOSTICS_PERIOD = 1.0
DATA_DEPTH = 1000
DEFAULT_POLL_PERIOD = 0.1
#: /clock values kept to map reception times to sim time (polling with use_sim_time).
CLOCK_HISTORY = 2000
ROSOUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def parse_topic_entry(entry: str) -> Tuple[str, Optional[str]]:
    """``'/a'`` -> ('/a', well-known type or None); ``'/a:pkg/msg/T'`` -> ('/a', 'pkg/msg/T')."""
    name, _, type_name = entry.strip().partition(':')
    return name, (type_name.strip() or WELL_KNOWN_TYPES.get(name))


def data_qos(offered: Iterable[QoSProfile] = ()) -> QoSProfile:
    """The request for a data topic, adapted to the profiles its publishers offer."""
    offered = list(offered)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DATA_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if offered and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class Recorder(Node):
    """Subscribe to topics (raw) and write them to a :class:`BagWriter`."""

    def __init__(self, message_info=True, **node_kwargs):
        """``message_info`` False: callbacks without the message info (the EventsExecutor
        crashes on those), publish time = wall-clock receive time."""
        super().__init__('recorder', **node_kwargs)
        self._message_info = message_info
        self._declare_parameters()
        bag_path = self.get_parameter('bag_path').value
        if not bag_path:
            raise ValueError('parameter bag_path is required (-p bag_path:=DIR)')
        self._bag = BagWriter(bag_path,
                              flush_period=self.get_parameter('flush_period').value)
        self._wanted: Dict[str, Optional[str]] = dict(
            parse_topic_entry(e) for e in self.get_parameter('topics').value if e.strip())
        self._discover = self.get_parameter('discover').value
        self._prefix = self.get_parameter('discover_prefix').value
        self._subscriptions_by_topic: Dict[str, object] = {}
        self._publisher_counts: Dict[str, tuple] = {}   # topic: (publishers, matched) seen
        self._types: Dict[str, str] = {}
        self._unrecordable = set()
        self._errors = 0
        self._closed = False
        self._poll_period = float(self.get_parameter('poll_period').value)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._clock_received, self._clock_values = [], []     # polling: wall -> sim time
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self._poll_period > 0:     # one timer takes, writes and flushes
            self._poll_timer = self.create_timer(self._poll_period, self._record_waiting,
                                                 clock=steady)
        else:
            self._flush_timer = self.create_timer(
                max(self.get_parameter('flush_period').value, 0.01), self._flush, clock=steady)
        self._discovery_timer = self.create_timer(DISCOVERY_PERIOD, self._tick, clock=steady)
        self._diagnostics_timer = self.create_timer(
            DIAGNOSTICS_PERIOD, self.publish_diagnostics, clock=steady)
        for topic, type_name in self._wanted.items():
            if type_name:
                self._subscribe(topic, type_name)
        self._tick()
        self.get_logger().info(f'recording to {self._bag.bag_dir}')

    def _declare_parameters(self) -> None:
        def describe(text):
            return ParameterDescriptor(description=text)
        self.declare_parameter('bag_path', '', describe(
            'Bag directory to create (required); it must not exist or be empty.'))
        self.declare_parameter('topics', DEFAULT_TOPICS, describe(
            'Topics to record, each "name" or "name:pkg/msg/Type".'))
        self.declare_parameter('discover', True, describe(
            'Every 0.5 s also record every published topic starting with discover_prefix.'))
        self.declare_parameter('discover_prefix', '', describe(
            'Name prefix of discovered topics to record ("" = all, e.g. "/auv/").'))
        self.declare_parameter('flush_period', DEFAULT_FLUSH_PERIOD, describe(
            'Seconds between bag flushes: the most a SIGKILL can lose.'))
        self.declare_parameter('poll_period', DEFAULT_POLL_PERIOD, describe(
            'Seconds between takes of every waiting message, each followed by a flush if due '
            '(0: a callback per message and a flush timer).'))

    # -- subscriptions

    def _requested_qos(self, topic: str, offered: List[QoSProfile]) -> QoSProfile:
        if topic == '/rosout':
            return ROSOUT_QOS
        if topic == '/parameter_events':
            return qos_profile_parameter_events
        return data_qos(offered)

    def _offered(self, topic: str) -> List[QoSProfile]:
        return [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:
            msg_class = BagReader.message_class(type_name)
        except MessageDefinitionError as err:
            self.get_logger().error(f'not recording {topic}: {err}')
            self._unrecordable.add(topic)
            return
        qos = self._requested_qos(topic, self._offered(topic))
        self._types[topic] = type_name
        if self._poll_period > 0:
            self._subscriptions_by_topic[topic] = PolledSubscription(self, msg_class, topic, qos)
            return
        if self._message_info:
            def callback(data, info):
                self._on_message(topic, data, info)
        else:
            def callback(data):
                self._on_message(topic, data, {'source_timestamp': time.time_ns()})
        self._subscriptions_by_topic[topic] = self.create_subscription(
            msg_class, topic, callback, qos, raw=True)

    def _resubscribe_if_incompatible(self, topic: str) -> None:
        """Re-make a reliable subscription best-effort once a best-effort publisher shows up."""
        subscription = self._subscriptions_by_topic[topic]
        if subscription.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            return
        offered = self._offered(topic)
        if any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered):
            self.get_logger().warn(f'{topic}: a publisher is best-effort; recording best-effort')
            self._unsubscribe(subscription)
            self._subscribe(topic, self._types[topic])

    def _unsubscribe(self, subscription) -> None:
        if isinstance(subscription, PolledSubscription):
            self.poll()                              # what it holds is recorded first
            subscription.destroy()
        else:
            self.destroy_subscription(subscription)

    def _tick(self) -> None:
        """Discovery (every 0.5 s): subscribe to new topics; flush the bag if due."""
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscriptions_by_topic:
                seen = (self.count_publishers(topic),     # the offers only when these change
                        self._subscriptions_by_topic[topic].get_publisher_count())
                if self._publisher_counts.get(topic) != seen:
                    self._publisher_counts[topic] = seen
                    self._resubscribe_if_incompatible(topic)
                continue
            if topic in self._unrecordable:
                continue
            wanted = topic in self._wanted or (self._discover and topic.startswith(self._prefix))
            if wanted and types and self.count_publishers(topic) > 0:
                if len(types) > 1:
                    self.get_logger().warn(f'{topic} has several types {types}; using {types[0]}')
                self._subscribe(topic, self._wanted.get(topic) or types[0])
        self._bag.flush_if_due()

    def _flush(self) -> None:
        """Steady timer: flush what arrived since the last flush (a lull loses nothing)."""
        if not self._closed:
            self._bag.flush_if_due()

    def _record_waiting(self) -> None:
        """Poll timer: take and write what waits, then flush if due; half a poll period early
        counts as due, so that a flush period equal to the poll period flushes at every poll
        whatever the timer's jitter."""
        self.poll()
        if not self._closed:
            self._bag.flush_if_due(early=0.5 * self._poll_period)

    # -- recording

    def poll(self) -> None:
        """Take and record every message waiting in every polled subscription (``/clock``
        first, so that sim time is known up to now)."""
        if self._closed:
            return
        clock = self._subscriptions_by_topic.get('/clock')
        if isinstance(clock, PolledSubscription):
            self._take_all('/clock', clock)
        for topic, subscription in self._subscriptions_by_topic.items():
            if topic != '/clock' and isinstance(subscription, PolledSubscription):
                self._take_all(topic, subscription)

    def _take_all(self, topic, subscription) -> None:
        if topic != '/clock' and not self._sim_time and self._bag.has_topic(topic):
            now, batch = time.time_ns, []           # the per-tick topics: one batch a poll
            add = batch.append
            take = subscription.take                # per message: no generator, no frame
            while (taken := take()) is not None:
                data, info = taken
                received = info.get('received_timestamp') or now()
                add((received, data, info.get('source_timestamp') or received))
            if batch:
                self._record_batch(topic, batch)
            return
        for data, info in subscription.waiting():
            received = info.get('received_timestamp') or time.time_ns()
            if topic == '/clock':
                self._note_clock(data, received)
            self._record(topic, data, self._log_time(received),
                         info.get('source_timestamp') or received)

    def _note_clock(self, data, received) -> None:
        try:
            sim_ns = wire.decode_clock(data)
        except wire.WireError:
            return
        self._clock_received.append(received)
        self._clock_values.append(sim_ns)
        if len(self._clock_received) > 2 * CLOCK_HISTORY:
            del self._clock_received[:CLOCK_HISTORY], self._clock_values[:CLOCK_HISTORY]

    def _log_time(self, received) -> int:
        """Log time of a message received (wall clock) at ``received``: that time, or with
        use_sim_time the sim time of the last /clock received before it (the node clock when
        none was)."""
        if not self._sim_time:
            return received
        i = bisect.bisect_right(self._clock_received, received)
        if i:
            return self._clock_values[i - 1]
        return self.get_clock().now().nanoseconds

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self._closed:
            return
        self._record(topic, data, self.get_clock().now().nanoseconds,
                     info.get('source_timestamp'))

    def _record(self, topic: str, data: bytes, log_time: int, publish_time) -> None:
        try:
            if not self._bag.has_topic(topic):
                offered = [qos_profile_to_dict(p) for p in self._offered(topic)]
                self._bag.add_topic(topic, self._types[topic], offered)
            self._bag.write(topic, data, log_time, publish_time or log_time)
        except (BagError, MessageDefinitionError, OSError) as err:
            self._errors += 1
            if self._errors == 1:
                self.get_logger().error(f'cannot record {topic}: {err}')

    def _record_batch(self, topic: str, batch) -> None:
        """:meth:`_record` of each (log time, data, publish time) of ``batch``, in one write;
        after an error, the rest one by one (each error counted, as :meth:`_record` does; a
        message refused is not tried again, one written is not written twice)."""
        try:
            self._bag.write_batch(topic, batch)
        except (BagError, MessageDefinitionError, OSError) as err:
            self._errors += 1
            if self._errors == 1:
                self.get_logger().error(f'cannot record {topic}: {err}')
            rest = getattr(err, 'written', 0) + getattr(err, 'rejected', 1)
            for log_time, data, publish_time in batch[rest:]:
                self._record(topic, data, log_time, publish_time)

    def message_counts(self) -> Dict[str, int]:
        """Messages written so far, by topic."""
        return {name: info.message_count for name, info in self._bag.topics.items()}

    @property
    def bag_path(self):
        return self._bag.bag_dir

    def subscribed_topics(self) -> Dict[str, str]:
        """Topics subscribed so far, with their types."""
        return {topic: self._types[topic] for topic in self._subscriptions_by_topic}

    def ready_for(self, topics: Iterable[str], require_publishers: bool = False) -> bool:
        """Whether every topic has a recording subscription (matched to a publisher too, if
        ``require_publishers``). Call it before starting the nodes that publish ``topics``."""
        for topic in topics:
            subscription = self._subscriptions_by_topic.get(topic)
            if subscription is None:
                return False
            if require_publishers and subscription.get_publisher_count() < 1:
                return False
        return True

    def publish_diagnostics(self) -> None:
        """Publish the recorder's status and message counts on /diagnostics."""
        if self._closed:
            return
        status = DiagnosticStatus(name='recorder', hardware_id='auv_ppsmc')
        counts = self.message_counts()
        total = sum(counts.values())
        status.level = DiagnosticStatus.ERROR if self._errors else DiagnosticStatus.OK
        status.message = (f'{total} messages on {len(counts)} topics'
                          + (f', {self._errors} write errors' if self._errors else ''))
        values = [('bag_path', str(self._bag.bag_dir)), ('messages', str(total)),
                  ('flushed', str(self._bag.flushed_count)), ('write_errors', str(self._errors))]
        values += [(topic, str(count)) for topic, count in sorted(counts.items())]
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diagnostics_pub.publish(array)

    def close(self) -> None:
        """Stop recording and close the bag (summary and metadata.yaml); idempotent."""
        if self._closed:
            return
        try:
            self.poll()                              # what arrived since the last poll
        except RuntimeError:                         # the middleware already shut down
            pass
        self._closed = True
        for subscription in self._subscriptions_by_topic.values():
            if isinstance(subscription, PolledSubscription):
                subscription.destroy()
        self._bag.close()
        counts = self.message_counts()
        text = f'closed {self._bag.bag_dir}: {sum(counts.values())} messages, {len(counts)} topics'
        if self.context.ok():
            self.get_logger().info(text)
        else:   # stopped by a signal: rclpy's handler shut the context (and /rosout) down
            print(f'[recorder] {text}', file=sys.stderr, flush=True)


#: The node class of this module (the container and the tooling make it by name).
NODE = Recorder


def main(args=None) -> int:
    """Run the recorder until SIGINT/SIGTERM (any number and mix of them); the bag is always
    closed. Exit code as :func:`auv_ppsmc.ros.node_util.run` (2: bad parameters, e.g. a bag
    folder that is not empty). On the EventsExecutor loop: polling takes the message info
    itself, and the per-message callbacks of ``poll_period: 0`` are made without it."""
    return run(lambda: Recorder(message_info=False), args)


if __name__ == '__main__':
    sys.exit(main())
