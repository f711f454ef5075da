"""Replay a bag: republish its messages, as recorded bytes, at their recorded timing.

:func:`replay` publishes each message's CDR bytes unchanged (``Publisher.publish(bytes)``) at
``first + (log_time - first_log_time) / rate`` on the wall clock, in log-time order. Unless the
bag's own ``/clock`` is replayed, it publishes ``rosgraph_msgs/Clock`` on ``/clock`` from the log
times (just before the message that advances it), so nodes with ``use_sim_time`` follow the
replay (reliable, depth 10: it matches best-effort and reliable clock subscribers alike).
``/rosout`` and ``/parameter_events`` are skipped unless asked for by name. Publishers offer the
QoS the original publishers offered (best-effort if any was, transient-local if all were), else
reliable + volatile, keep-last 1000.

:func:`main_replay` is the ``auv-ppsmc replay BAG [--rate R] [--topics T ...] [--no-clock]``
command: a node ``replay``, Ctrl-C stops it cleanly (exit code 130), a missing or malformed bag
prints one line and exits with code 2.
"""

import argparse
import sys
import time
from typing import Callable, Dict, Iterable, List, Optional, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from auv_ppsmc.ros.bag import BagError, BagReader, MessageDefinitionError, TopicInfo

DEFAULT_SKIP = ('/rosout', '/parameter_events')
CLOCK_TOPIC = '/clock'
PUBLISH_DEPTH = 1000
MAX_SLEEP = 0.05  # seconds: how long a wait goes without checking for shutdown
MATCH_SETTLE = 0.25  # seconds to wait after the publishers matched, see wait_for_subscribers
ACK_TIMEOUT = 2.0  # seconds the command waits for reliable subscribers to acknowledge the end


def select_topics(reader: BagReader, topics: Optional[Iterable[str]] = None,
                  skip: Sequence[str] = DEFAULT_SKIP) -> List[str]:
    """The bag's topics to replay: ``topics`` if given (those in the bag), else all but skip."""
    if topics is not None:
        wanted = list(topics)
        return [t for t in wanted if t in reader.topics]
    return [t for t in reader.topics if t not in skip]


def replay_qos(info: TopicInfo):
    """Publisher QoS from the profiles the recorded publishers offered."""
    offered = info.offered_qos_profiles
    best_effort = any(p.get('reliability') == 'best_effort' for p in offered)
    latched = bool(offered) and all(p.get('durability') == 'transient_local' for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=PUBLISH_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _wait_until(deadline: float, context, executor=None) -> bool:
    """Wait (spinning ``executor`` if given) until the monotonic ``deadline``.

    Returns False as soon as the context is shut down (Ctrl-C)."""
    while context.ok():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return True
        if executor is not None:
            executor.spin_once(timeout_sec=min(remaining, MAX_SLEEP))
        else:
            time.sleep(min(remaining, MAX_SLEEP))
    return False


def wait_for_subscribers(publishers, timeout: float, context, executor=None,
                         ready: Optional[Callable[[], bool]] = None) -> bool:
    """Wait up to ``timeout`` s until every publisher has a matched subscription (and
    ``ready()``, when given, is true).

    DDS matches the two sides apart: a publisher can see its subscriber before the subscriber
    sees the publisher, and a volatile subscriber may never get what was sent in between. With
    ``ready`` (the subscribers' side of the match, e.g. ``get_publisher_count()`` of
    subscriptions in the same process) the wait covers both sides; without it (subscribers in
    other processes, which a publisher cannot see) it waits ``MATCH_SETTLE`` s more.
    """
    deadline = time.monotonic() + timeout
    while not (all(p.get_subscription_count() > 0 for p in publishers)
               and (ready is None or ready())):
        if time.monotonic() >= deadline or not context.ok():
            return False
        _wait_until(min(deadline, time.monotonic() + MAX_SLEEP), context, executor)
    if ready is not None:
        return context.ok()
    return _wait_until(time.monotonic() + MATCH_SETTLE, context, executor)


def _clock_message(log_time_ns: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(int(log_time_ns), 1_000_000_000)
    return msg


def _create_publishers(node, reader: BagReader, selected: Sequence[str]) -> Dict[str, object]:
    publishers = {}
    for topic in selected:
        info = reader.topics[topic]
        msg_class = BagReader.message_class(info.type)
        publishers[topic] = node.create_publisher(msg_class, topic, replay_qos(info))
    return publishers


def replay(bag_dir, node, topics=None, rate: float = 1.0, publish_clock: bool = True,
           start_offset: float = 0.0, *, skip_topics: Sequence[str] = DEFAULT_SKIP,
           executor=None, wait_for_subscribers_sec: float = 0.0,
           ready: Optional[Callable[[], bool]] = None) -> Dict[str, int]:
    """Republish a bag's messages through ``node``; return the count published per topic.

    ``topics``: names to replay (default: all but ``skip_topics``). ``rate``: speed factor
    (2.0 = twice as fast). ``start_offset``: seconds of the bag to skip from its first message.
    ``publish_clock``: publish ``/clock`` from the log times when ``/clock`` itself is not
    replayed (counted under ``'/clock'``). ``executor``: spun while waiting (for subscribers
    in the same process), else the wait sleeps. ``wait_for_subscribers_sec``: wait up to this
    long for every publisher to match a subscriber before starting, and with ``ready`` for it
    to return true (see :func:`wait_for_subscribers`). Stops early, returning
    what was published, when the node's context shuts down. Raises :class:`BagError` for a
    missing or malformed bag.
    """
    if not rate > 0:
        raise ValueError(f'rate must be positive, not {rate}')
    reader = BagReader(bag_dir)
    selected = select_topics(reader, topics, skip_topics)
    publishers = _create_publishers(node, reader, selected)
    clock_pub = None
    if publish_clock and CLOCK_TOPIC not in publishers:
        clock_pub = node.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    counts = {topic: 0 for topic in selected}
    if clock_pub is not None:
        counts[CLOCK_TOPIC] = 0
    everyone = list(publishers.values()) + ([clock_pub] if clock_pub else [])
    if wait_for_subscribers_sec > 0:
        wait_for_subscribers(everyone, wait_for_subscribers_sec, node.context, executor, ready)
    _play(reader, selected, publishers, clock_pub, counts, node.context, executor,
          rate, int(round(start_offset * 1e9)))
    return counts


def _play(reader, selected, publishers, clock_pub, counts, context, executor,
          rate, offset_ns):
    first_log = wall_start = base_log = None
    last_clock = -1
    for topic, _, data, log_time in reader.messages(selected):
        if first_log is None:
            first_log = log_time
        if log_time < first_log + offset_ns:
            continue
        if wall_start is None:
            wall_start, base_log = time.monotonic(), log_time
        if not _wait_until(wall_start + (log_time - base_log) / 1e9 / rate, context, executor):
            return
        try:
            if clock_pub is not None and log_time > last_clock:
                clock_pub.publish(_clock_message(log_time))
                counts[CLOCK_TOPIC] += 1
                last_clock = log_time
            publishers[topic].publish(data)
        except Exception:
            if context.ok():
                raise
            return  # shut down between the wait and the publish
        counts[topic] += 1


# --------------------------------------------------------------------------- command line


def _wait_for_acks(node, timeout: float) -> None:
    """Let reliable subscribers acknowledge the last messages before the node goes away."""
    for publisher in list(node.publishers):
        publisher.wait_for_all_acked(Duration(seconds=timeout))


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f'must be positive: {text}')
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='auv-ppsmc replay', description='Republish a recorded bag at its recorded timing.')
    parser.add_argument('bag', metavar='BAG', help='bag directory (or .mcap file)')
    parser.add_argument('--rate', type=_positive_float, default=1.0,
                        help='playback speed factor (default 1.0)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='topics to replay (default: all but /rosout, /parameter_events)')
    parser.add_argument('--no-clock', action='store_true',
                        help='do not publish /clock from the log times')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='SEC',
                        help='skip this many seconds from the start of the bag')
    parser.add_argument('--wait', type=float, default=2.0, metavar='SEC',
                        help='wait up to SEC for subscribers to match first (default 2)')
    return parser


def main_replay(argv: Optional[Sequence[str]] = None) -> int:
    """``auv-ppsmc replay``: returns 0 when done, 130 on Ctrl-C, 2 for a bad bag."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(remove_ros_args(['replay'] + argv)[1:])
    try:
        reader = BagReader(args.bag)
    except (BagError, MessageDefinitionError) as err:
        print(f'auv-ppsmc replay: error: {err}', file=sys.stderr)
        return 2
    missing = [t for t in args.topics or () if t not in reader.topics]
    if missing:
        print(f'auv-ppsmc replay: warning: not in the bag: {" ".join(missing)}', file=sys.stderr)
    rclpy.init(args=['replay'] + argv)
    node = rclpy.create_node('replay')
    code = 0
    try:
        counts = replay(args.bag, node, topics=args.topics, rate=args.rate,
                        publish_clock=not args.no_clock, start_offset=args.start_offset,
                        wait_for_subscribers_sec=args.wait)
        if node.context.ok():
            _wait_for_acks(node, ACK_TIMEOUT)
        else:
            code = 130
        total = sum(counts.values())
        print(f'replayed {total} messages on {len(counts)} topics'
              + (' (interrupted)' if code else ''))
    except (KeyboardInterrupt, ExternalShutdownException):
        print('replay interrupted')
        code = 130
    except (BagError, MessageDefinitionError) as err:
        print(f'auv-ppsmc replay: error: {err}', file=sys.stderr)
        code = 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main_replay())
