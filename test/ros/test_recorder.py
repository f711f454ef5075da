"""The recorder node: in-process; as a subprocess stopped by every ordinary signal pattern
(its bag always complete), by signals during its close, and by SIGKILL (its bag readable as it
is)."""

import io
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock

from auv_ppsmc.nodes.recorder import Recorder
from auv_ppsmc.ros.bag import BagReader, recover

N = 200
RATE_HZ = 100.0
TOPIC = '/auv/pose'
PUB_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def pose(i):
    msg = PoseStamped()
    msg.header.frame_id = 'ned'
    msg.header.stamp.sec = 1000 + i // 100
    msg.header.stamp.nanosec = (i % 100) * 10_000_000
    msg.pose.position.x = float(i)
    msg.pose.orientation.w = 1.0
    return msg


def spin_until(executor, condition, timeout):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def publish_at_rate(executor, publisher, count, rate_hz, stop_at=None):
    """Publish pose(0..count-1) at rate_hz while spinning; return the send times."""
    sent = []
    start = time.monotonic()
    for i in range(count):
        due = start + i / rate_hz
        while (now := time.monotonic()) < due:
            executor.spin_once(timeout_sec=due - now)
        if stop_at is not None and now >= stop_at:
            break
        publisher.publish(pose(i))
        sent.append(time.monotonic())
    return sent


def rosbags_topic_messages(bag_dir, topic):
    with RosbagsReader(bag_dir) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [bytes(data) for _, _, data in reader.messages(connections=conns)]


@pytest.fixture
def graph(ros_context):
    """An executor and a talker node on the test's isolated context."""
    context, _ = ros_context
    executor = SingleThreadedExecutor(context=context)
    talker = rclpy.create_node('talker', context=context)
    executor.add_node(talker)
    yield executor, talker
    executor.shutdown()
    talker.destroy_node()


@pytest.mark.timeout(60)
def test_recorder_in_process_records_every_message(ros_context, graph, tmp_path):
    context, _ = ros_context
    executor, talker = graph
    bag_dir = tmp_path / 'inproc'
    recorder = Recorder(context=context,
                        parameter_overrides=[Parameter('bag_path', value=str(bag_dir))])
    executor.add_node(recorder)
    diagnostics = []
    talker.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    publisher = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1
                          and recorder.ready_for([TOPIC], require_publishers=True), 20)
        publish_at_rate(executor, publisher, N, RATE_HZ)
        assert spin_until(executor, lambda: recorder.message_counts().get(TOPIC) == N, 10)
        assert spin_until(executor, lambda: any(
            s.name == 'recorder' for d in diagnostics for s in d.status), 5)
    finally:
        recorder.close()
        executor.remove_node(recorder)
        recorder.destroy_node()

    assert rosbags_topic_messages(bag_dir, TOPIC) == [serialize_message(pose(i))
                                                      for i in range(N)]
    status = [s for d in diagnostics for s in d.status if s.name == 'recorder'][-1]
    assert status.hardware_id == 'auv_ppsmc'
    assert {kv.key for kv in status.values} >= {'bag_path', 'messages'}
    topics = BagReader(bag_dir).topics
    assert topics[TOPIC].message_count == N
    assert topics[TOPIC].offered_qos_profiles[0]['reliability'] == 'reliable'
    assert '/rosout' in topics and '/diagnostics' in topics


@pytest.mark.timeout(60)
def test_a_best_effort_publisher_joining_later_is_recorded(ros_context, graph, tmp_path):
    """A reliable publisher first (the recorder asks reliable), then a best-effort one on the
    same topic, which a reliable subscription does not match: the recorder's discovery sees it
    and records the topic best-effort from then on, both publishers' messages."""
    context, _ = ros_context
    executor, talker = graph
    recorder = Recorder(context=context,
                        parameter_overrides=[Parameter('bag_path', value=str(tmp_path / 'b'))])
    executor.add_node(recorder)
    reliable = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    try:
        assert spin_until(executor, lambda: recorder.ready_for([TOPIC], True), 20)
        assert recorder._subscriptions_by_topic[TOPIC].qos_profile.reliability == \
            ReliabilityPolicy.RELIABLE
        lossy = talker.create_publisher(
            PoseStamped, TOPIC, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        assert spin_until(executor, lambda: lossy.get_subscription_count() >= 1
                          and reliable.get_subscription_count() >= 1, 20)
        assert recorder._subscriptions_by_topic[TOPIC].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT
        lossy.publish(pose(1))
        reliable.publish(pose(2))
        assert spin_until(executor, lambda: recorder.message_counts().get(TOPIC) == 2, 10)
    finally:
        recorder.close()
        executor.remove_node(recorder)
        recorder.destroy_node()
    assert sorted(rosbags_topic_messages(tmp_path / 'b', TOPIC)) == sorted(
        serialize_message(pose(i)) for i in (1, 2))


def start_recorder(bag_dir, env, log_path, script=None):
    """The recorder in a process group of its own (as a launcher's children are in the
    launcher's group, which a terminal's Ctrl-C signals)."""
    command = [str(script)] if script else ['-m', 'auv_ppsmc.nodes.recorder']
    with open(log_path, 'wb') as log:
        return subprocess.Popen(
            [sys.executable, *command, '--ros-args', '-p', f'bag_path:={bag_dir}'],
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def stop(process):
    if process.poll() is None:
        process.kill()
        process.wait(10)


def clean_shared_memory():
    """Remove the Fast DDS shared-memory segments a SIGKILLed process leaves behind."""
    tool = shutil.which('fastdds', path=str(Path(sys.executable).parent)) or \
        shutil.which('fastdds')
    if tool:
        subprocess.run([tool, 'shm', 'clean'], capture_output=True, timeout=30, check=False)


#: The ordinary ways a recorder is stopped: (first signal, to its process group), then (delay,
#: second signal to the process): a terminal's Ctrl-C; Ctrl-C plus ``ros2 launch``'s own SIGINT
#: (non-interactive launch); SIGINT then the launcher's SIGTERM; SIGTERM alone (systemd, a
#: container runtime).
STOP_PATTERNS = {
    'SIGINT': (signal.SIGINT, None),
    'SIGINT,SIGINT': (signal.SIGINT, (0.0, signal.SIGINT)),
    'SIGINT,SIGTERM': (signal.SIGINT, (0.05, signal.SIGTERM)),
    'SIGTERM': (signal.SIGTERM, None),
    'SIGTERM,SIGINT': (signal.SIGTERM, (0.2, signal.SIGINT)),
}


def send_pattern(process, pattern):
    first, then = STOP_PATTERNS[pattern]
    os.killpg(process.pid, first)
    if then is not None:
        time.sleep(then[0])
        try:
            process.send_signal(then[1])
        except ProcessLookupError:      # already gone: nothing to interrupt
            pass


@pytest.mark.timeout(90)
def test_recorder_closes_a_complete_bag_on_every_stop_pattern(graph, ros_env, tmp_path):
    """One recorder per stop pattern, side by side: each exits 0 with a closed bag (index and
    metadata.yaml) that holds every message sent."""
    executor, talker = graph
    processes = {name: start_recorder(tmp_path / f'bag{k}', ros_env, tmp_path / f'{k}.log')
                 for k, name in enumerate(STOP_PATTERNS)}
    publisher = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= len(
            processes), 60), [(tmp_path / f'{k}.log').read_text() for k in range(5)]
        publish_at_rate(executor, publisher, N, RATE_HZ)
        spin_until(executor, lambda: False, 1.0)  # let the last messages arrive
        for name, process in processes.items():
            send_pattern(process, name)
        codes = {name: process.wait(30) for name, process in processes.items()}
    finally:
        for process in processes.values():
            stop(process)
    logs = {name: (tmp_path / f'{k}.log').read_text() for k, name in enumerate(processes)}
    assert codes == {name: 0 for name in processes}, logs
    for k, name in enumerate(processes):
        bag_dir = tmp_path / f'bag{k}'
        assert BagReader(bag_dir).indexed, (name, logs[name])
        assert rosbags_topic_messages(bag_dir, TOPIC) == [serialize_message(pose(i))
                                                          for i in range(N)], name
        assert 'Traceback' not in logs[name], logs[name]


SLOW_CLOSE = textwrap.dedent('''
    import sys
    import time
    from auv_ppsmc.ros import bag
    from auv_ppsmc.nodes.recorder import main

    close = bag.BagWriter.close


    def slow_close(self):
        print('closing', flush=True)
        time.sleep(1.0)                 # the time a big bag's close takes
        close(self)


    bag.BagWriter.close = slow_close
    sys.exit(main())
''')


@pytest.mark.timeout(60)
def test_signals_during_the_close_do_not_cut_it(graph, ros_env, tmp_path):
    """The first SIGINT starts the close; a second SIGINT and a SIGTERM arriving while the bag
    is being closed (the issue: KeyboardInterrupt inside BagWriter.close, exit -2, no footer,
    no metadata.yaml) change nothing: exit 0, the bag complete."""
    executor, talker = graph
    script = tmp_path / 'slow_close.py'
    script.write_text(SLOW_CLOSE, encoding='utf-8')
    bag_dir, log = tmp_path / 'slow', tmp_path / 'slow.log'
    process = start_recorder(bag_dir, ros_env, log, script=script)
    publisher = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1, 30), \
            log.read_text()
        publish_at_rate(executor, publisher, N, RATE_HZ)
        spin_until(executor, lambda: False, 1.0)
        os.killpg(process.pid, signal.SIGINT)
        deadline = time.monotonic() + 20
        while 'closing' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.01)
        os.killpg(process.pid, signal.SIGINT)
        time.sleep(0.1)
        os.killpg(process.pid, signal.SIGTERM)
        code = process.wait(30)
    finally:
        stop(process)
    assert 'closing' in log.read_text()
    assert code == 0, log.read_text()
    assert BagReader(bag_dir).indexed
    assert rosbags_topic_messages(bag_dir, TOPIC) == [serialize_message(pose(i))
                                                      for i in range(N)]


def flushed_count(bag_dir, topic):
    """What the recorder reports flushed: metadata.yaml's count of ``topic`` (0 before)."""
    try:
        info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    except (OSError, yaml.YAMLError):
        return 0
    return sum(t['message_count'] for t in info['rosbag2_bagfile_information'][
        'topics_with_message_count'] if t['topic_metadata']['name'] == topic)


@pytest.mark.timeout(60)
def test_recorder_sigkill_leaves_a_readable_bag(graph, ros_env, tmp_path):
    """SIGKILL mid-recording: the folder opens as it is (rosbags, BagReader) with at least
    every message metadata.yaml counted just before the kill, in order; recover() adds the
    index and keeps them all."""
    executor, talker = graph
    bag_dir = tmp_path / 'sigkill'
    process = start_recorder(bag_dir, ros_env, tmp_path / 'recorder.log')
    publisher = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    try:
        assert spin_until(executor, lambda: publisher.get_subscription_count() >= 1, 30), \
            (tmp_path / 'recorder.log').read_text()
        kill_at = time.monotonic() + 4.0
        sent = publish_at_rate(executor, publisher, 600, RATE_HZ, stop_at=kill_at)
        reported = flushed_count(bag_dir, TOPIC)
        process.send_signal(signal.SIGKILL)
        process.wait(10)
    finally:
        stop(process)
        clean_shared_memory()
    got = rosbags_topic_messages(bag_dir, TOPIC)               # no repair needed
    print(f'SIGKILL: sent {len(sent)} in {len(sent) / RATE_HZ:.1f} s, {reported} reported '
          f'flushed, {len(got)} in the bag on {TOPIC} ({100 * len(got) / len(sent):.1f} %)')
    assert 0 < reported <= len(got)
    assert len(got) >= 0.95 * len(sent)                         # of everything sent before it
    assert got == [serialize_message(pose(i)) for i in range(len(got))]
    assert not BagReader(bag_dir).indexed
    recovered = recover(bag_dir)
    assert BagReader(bag_dir).indexed
    assert rosbags_topic_messages(bag_dir, TOPIC) == got
    assert recover(bag_dir) == recovered                        # idempotent


def test_cli_recover_repairs_a_bag_and_names_a_missing_one(tmp_path, capsys):
    """``auv-ppsmc recover BAG``: an unfinished bag (writer never closed) becomes readable;
    a missing one is a one-line error naming it, exit 2."""
    from auv_ppsmc.cli import main
    from auv_ppsmc.ros.bag import BagWriter
    writer = BagWriter(tmp_path / 'open', flush_period=0.0)
    writer.add_topic(TOPIC, 'geometry_msgs/msg/PoseStamped')
    for i in range(50):
        writer.write(TOPIC, serialize_message(pose(i)), 1_000 + i)
    writer.flush()                                # never closed: no summary, no metadata
    assert main(['recover', str(tmp_path / 'open')]) == 0
    assert '50 messages on 1 topics recovered' in capsys.readouterr().out
    assert len(rosbags_topic_messages(tmp_path / 'open', TOPIC)) == 50
    assert main(['recover', str(tmp_path / 'nope')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'nope' in err and 'Traceback' not in err


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_cli_report_names_the_repair_and_does_it_when_asked(tmp_path, capsys, monkeypatch):
    """``auv-ppsmc report`` on a bag a crash cut short: one line naming ``auv-ppsmc recover
    BAG`` and --recover, exit 2; with --recover (or a 'y' at the terminal's prompt) the bag is
    repaired first. A bag that was only not closed is read as it is, with a note."""
    from auv_ppsmc.cli import main
    from auv_ppsmc.ros.bag import BagWriter
    bag_dir, out = tmp_path / 'cut', str(tmp_path / 'report')
    with BagWriter(bag_dir) as writer:
        writer.add_topic(TOPIC, 'geometry_msgs/msg/PoseStamped')
        for i in range(50):
            writer.write(TOPIC, serialize_message(pose(i)), 1_000 + i)
    mcap = bag_dir / 'cut_0.mcap'
    os.truncate(mcap, mcap.stat().st_size - 10)
    assert main(['report', str(bag_dir), '--out', out]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert f'auv-ppsmc recover {bag_dir}' in err and '--recover' in err
    # --recover repairs it; the report then goes as far as this bag allows (no twist topic).
    assert main(['report', str(bag_dir), '--out', out, '--recover']) == 2
    err = capsys.readouterr().err
    assert '50 messages recovered' in err and 'not a run of the auv_ppsmc graph' in err
    assert len(rosbags_topic_messages(bag_dir, TOPIC)) == 50
    # At a terminal the report asks.
    os.truncate(mcap, mcap.stat().st_size - 10)
    monkeypatch.setattr(sys, 'stdin', _Terminal('y\n'))
    monkeypatch.setattr(sys, 'stderr', _Terminal())
    assert main(['report', str(bag_dir), '--out', out]) == 2
    assert 'repair it now? [y/N] ' in sys.stderr.getvalue()
    assert '50 messages recovered' in sys.stderr.getvalue()
    monkeypatch.undo()
    # Not closed (its recorder was killed after a flush): read as it is, with a note.
    open_bag = tmp_path / 'open'
    writer = BagWriter(open_bag, flush_period=0.0)
    writer.add_topic(TOPIC, 'geometry_msgs/msg/PoseStamped')
    writer.write(TOPIC, serialize_message(pose(0)), 1_000)
    capsys.readouterr()
    assert main(['report', str(open_bag), '--out', out]) == 2
    err = capsys.readouterr().err
    assert 'was not closed by its recorder' in err and 'not a run of' in err
    writer.close()


@pytest.mark.timeout(60)
def test_recorder_log_time_follows_sim_time(ros_context, graph, tmp_path):
    context, _ = ros_context
    executor, talker = graph
    bag_dir = tmp_path / 'simtime'
    recorder = Recorder(context=context, parameter_overrides=[
        Parameter('bag_path', value=str(bag_dir)), Parameter('use_sim_time', value=True)])
    executor.add_node(recorder)
    clock_pub = talker.create_publisher(Clock, '/clock', PUB_QOS)
    publisher = talker.create_publisher(PoseStamped, TOPIC, PUB_QOS)
    sim_start = 5_000_000_000_000  # 5000 s
    try:
        assert spin_until(executor, lambda: recorder.ready_for(
            [TOPIC, '/clock'], require_publishers=True), 20)
        sim_times = []
        for k in range(100):
            sim_ns = sim_start + k * 10_000_000
            clock_pub.publish(Clock(clock=Time(sec=sim_ns // 10**9, nanosec=sim_ns % 10**9)))
            sim_times.append(sim_ns)
            spin_until(executor, lambda: recorder.get_clock().now().nanoseconds >= sim_ns, 2)
            publisher.publish(pose(k))
            spin_until(executor, lambda: recorder.message_counts().get(TOPIC, 0) > k, 2)
    finally:
        recorder.close()
        executor.remove_node(recorder)
        recorder.destroy_node()
    log_times = [t for topic, _, _, t in BagReader(bag_dir) if topic == TOPIC]
    assert log_times == sim_times  # each pose logged at the sim time it was sent in


@pytest.mark.parametrize('written, rejected, rest', [(2, 0, [2, 3]), (1, 1, [2, 3])])
def test_a_batch_that_fails_goes_on_one_by_one(written, rejected, rest):
    """After an error in BagWriter.write_batch the recorder writes the rest one message at a
    time: not again the ones in the bag, not the one refused; the error counted once."""
    from types import SimpleNamespace
    from auv_ppsmc.ros.bag import BagError
    error = BagError('disk full')
    error.written, error.rejected = written, rejected

    def fail(topic, batch):
        raise error
    one_by_one = []
    fake = SimpleNamespace(_bag=SimpleNamespace(write_batch=fail), _errors=0,
                           get_logger=lambda: SimpleNamespace(error=lambda text: None),
                           _record=lambda topic, data, log, publish: one_by_one.append(data))
    Recorder._record_batch(fake, '/t', [(k, k, k) for k in range(4)])
    assert one_by_one == rest and fake._errors == 1
