"""replay(): bytes, order, timing and /clock, into subscribers on an isolated context."""

import signal
import subprocess
import sys
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rcl_interfaces.msg import Log
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from auv_ppsmc.ros.bag import BagWriter
from auv_ppsmc.ros.replay import main_replay, replay

T0 = 1_000_000_000_000  # 1000 s: a sim-time start above zero
STEP = 20_000_000  # 20 ms
N = 50
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def make_bag(bag_dir):
    """/auv/pose and /auv/tau at 50 Hz, interleaved 10 ms apart, plus one /rosout message."""
    expected = []
    with BagWriter(bag_dir) as writer:
        writer.add_topic('/auv/pose', 'geometry_msgs/msg/PoseStamped')
        writer.add_topic('/auv/tau', 'std_msgs/msg/Float64MultiArray')
        writer.add_topic('/rosout', 'rcl_interfaces/msg/Log')
        writer.write('/rosout', serialize_message(Log(msg='recorded log')), T0)
        for i in range(N):
            pose = PoseStamped()
            pose.pose.position.x = float(i)
            tau = Float64MultiArray(data=[float(i), 2.0 * i])
            for topic, msg, log_time in (('/auv/pose', pose, T0 + i * STEP),
                                         ('/auv/tau', tau, T0 + i * STEP + STEP // 2)):
                writer.write(topic, serialize_message(msg), log_time)
                expected.append((topic, serialize_message(msg), log_time))
    return expected


class Listener:
    """Raw subscriptions recording (topic, bytes, receive time) in arrival order."""

    def __init__(self, context):
        self.node = rclpy.create_node('listener', context=context)
        self.received = []
        self.clock = []
        for topic, cls in (('/auv/pose', PoseStamped), ('/auv/tau', Float64MultiArray)):
            self.node.create_subscription(
                cls, topic, lambda data, t=topic: self.received.append(
                    (t, data, time.monotonic())), QOS, raw=True)
        self.node.create_subscription(Clock, '/clock', self.clock.append, QOS)
        self.logs = []
        self.node.create_subscription(Log, '/rosout', lambda m: self.logs.append(m.msg), QOS)

    def matched(self, *topics):
        """A callable: whether the subscriptions of ``topics`` have matched a publisher (the
        readers' side of the match)."""
        subs = [s for s in self.node.subscriptions if s.topic_name in topics]
        assert len(subs) == len(topics)
        return lambda: all(s.get_publisher_count() > 0 for s in subs)


@pytest.fixture
def setup(ros_context, tmp_path):
    context, _ = ros_context
    expected = make_bag(tmp_path / 'bag')
    executor = SingleThreadedExecutor(context=context)
    listener = Listener(context)
    player = rclpy.create_node('replay', context=context)
    executor.add_node(listener.node)
    executor.add_node(player)
    yield tmp_path / 'bag', expected, executor, listener, player
    executor.shutdown()
    player.destroy_node()
    listener.node.destroy_node()


def drain(executor, done=lambda: True, seconds=0.5, hang_guard=20.0):
    """Spin ``seconds`` and then on until ``done()`` (a hang guard of ``hang_guard`` s)."""
    end, guard = time.monotonic() + seconds, time.monotonic() + hang_guard
    while time.monotonic() < end or (not done() and time.monotonic() < guard):
        executor.spin_once(timeout_sec=0.02)


def spy_publish_times(node):
    """[(topic, monotonic time)] of every publish by the publishers ``node`` creates next."""
    published = []
    create = node.create_publisher

    def create_spied(*args, **kwargs):
        pub = create(*args, **kwargs)
        topic, publish = pub.topic_name, pub.publish

        def spied(msg):
            published.append((topic, time.monotonic()))
            publish(msg)
        pub.publish = spied
        return pub
    node.create_publisher = create_spied
    return published


def spy_deadlines(monkeypatch):
    """The deadlines the replay waits for, in order (monotonic s)."""
    from auv_ppsmc.ros import replay as module
    deadlines, wait = [], module._wait_until

    def spied(deadline, context, executor=None):
        deadlines.append(deadline)
        return wait(deadline, context, executor)
    monkeypatch.setattr(module, '_wait_until', spied)
    return deadlines


def assert_never_early(published, deadlines, expected, rate):
    """The replay keeps the recorded schedule: message i's deadline is the first one's plus its
    log time after the first / rate, and it was published no sooner (a slow machine can only
    make it later; how late is measured by bench/bench_replay.py)."""
    times = [t for topic, t in published if topic != '/clock']
    logs = [log for _, _, log in expected]
    deadlines = deadlines[-len(logs):]              # (the wait for subscribers comes first)
    assert len(times) == len(logs) == len(deadlines)
    for t, deadline, log in zip(times, deadlines, logs):
        assert deadline - deadlines[0] == pytest.approx((log - logs[0]) / 1e9 / rate, abs=1e-6)
        assert t >= deadline


def per_topic(items):
    """{topic: [bytes, ...]} keeping each topic's order."""
    out = {}
    for topic, data, *_ in items:
        out.setdefault(topic, []).append(data)
    return out


@pytest.mark.timeout(60)
def test_replay_bytes_order_timing_and_clock(setup, monkeypatch):
    bag_dir, expected, executor, listener, player = setup
    published, deadlines = spy_publish_times(player), spy_deadlines(monkeypatch)
    counts = replay(bag_dir, player, executor=executor, wait_for_subscribers_sec=10,
                    ready=listener.matched('/auv/pose', '/auv/tau', '/clock'))
    drain(executor, lambda: len(listener.received) >= 2 * N and len(listener.clock) >= 2 * N)
    assert counts == {'/auv/pose': N, '/auv/tau': N, '/clock': 2 * N}
    # DDS orders each topic; across topics the executor may swap two messages ready at once.
    assert per_topic(listener.received) == per_topic(expected)
    assert_never_early(published, deadlines, expected, rate=1.0)
    clock_ns = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in listener.clock]
    assert clock_ns == [log for _, _, log in expected]


@pytest.mark.timeout(60)
def test_replay_rate_offset_and_topic_selection(setup, monkeypatch):
    bag_dir, expected, executor, listener, player = setup
    published, deadlines = spy_publish_times(player), spy_deadlines(monkeypatch)
    counts = replay(bag_dir, player, topics=['/auv/pose'], rate=2.0, start_offset=0.5,
                    executor=executor, wait_for_subscribers_sec=10,
                    ready=listener.matched('/auv/pose', '/clock'))
    drain(executor, lambda: len(listener.received) >= 25, 0.3)
    poses = [d for t, d, _ in expected if t == '/auv/pose'][25:]  # 0.5 s = 25 poses
    assert counts == {'/auv/pose': 25, '/clock': 25}
    assert [d for _, d, _ in listener.received] == poses
    assert_never_early(published, deadlines, [e for e in expected if e[0] == '/auv/pose'][25:],
                       rate=2.0)
    assert deserialize_message(poses[0], PoseStamped).pose.position.x == 25.0


@pytest.mark.timeout(60)
def test_replay_without_clock_and_with_rosout(setup):
    bag_dir, _, executor, listener, player = setup
    counts = replay(bag_dir, player, topics=['/rosout', '/auv/tau'], publish_clock=False,
                    rate=5.0, executor=executor, wait_for_subscribers_sec=10,
                    ready=listener.matched('/rosout', '/auv/tau'))
    drain(executor, lambda: 'recorded log' in listener.logs, seconds=0.3)
    assert counts == {'/rosout': 1, '/auv/tau': N}
    assert listener.clock == []
    assert 'recorded log' in listener.logs


@pytest.mark.timeout(60)
def test_main_replay_bad_bag_exits_2_with_one_line(tmp_path, capsys):
    assert main_replay([str(tmp_path / 'missing')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / 'missing') in err[0]
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk_0.mcap').write_bytes(b'junk')
    assert main_replay([str(tmp_path / 'junk')]) == 2
    assert 'Traceback' not in capsys.readouterr().err


@pytest.mark.timeout(60)
def test_main_replay_command_in_a_subprocess(ros_context, ros_env, tmp_path):
    context, _ = ros_context
    expected = make_bag(tmp_path / 'bag')
    executor = SingleThreadedExecutor(context=context)
    listener = Listener(context)
    executor.add_node(listener.node)
    command = [sys.executable, '-m', 'auv_ppsmc.ros.replay', str(tmp_path / 'bag'),
               '--rate', '4', '--wait', '20']
    process = subprocess.Popen(command, env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 40
        while process.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        drain(executor, seconds=0.5)
    finally:
        if process.poll() is None:
            process.kill()
        output = process.communicate(timeout=10)[0]
        executor.shutdown()
        listener.node.destroy_node()
    assert process.returncode == 0, output
    assert 'replayed 200 messages on 3 topics' in output
    assert per_topic(listener.received) == per_topic(expected)
    assert len(listener.clock) == 2 * N


@pytest.mark.timeout(60)
def test_main_replay_ctrl_c_stops_cleanly(ros_context, ros_env, tmp_path):
    context, _ = ros_context
    make_bag(tmp_path / 'bag')
    executor = SingleThreadedExecutor(context=context)
    listener = Listener(context)
    executor.add_node(listener.node)
    command = [sys.executable, '-m', 'auv_ppsmc.ros.replay', str(tmp_path / 'bag'),
               '--rate', '0.05', '--wait', '20']
    process = subprocess.Popen(command, env=ros_env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30
        while not listener.received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert listener.received
        process.send_signal(signal.SIGINT)
        code = process.wait(10)
    finally:
        if process.poll() is None:
            process.kill()
        output = process.communicate(timeout=10)[0]
        executor.shutdown()
        listener.node.destroy_node()
    assert code == 130, output
    assert 'Traceback' not in output and 'interrupted' in output
