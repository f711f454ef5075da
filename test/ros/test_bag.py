"""BagWriter / BagReader / recover against rosbags, mcap_ros2 and rclpy (no ROS graph)."""

import functools
import importlib
import io
import shutil
from pathlib import Path

from hypothesis import given, settings, strategies as st
import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as RosbagsReader

from auv_ppsmc.ros import mcap_writer
from auv_ppsmc.ros.bag import (
    BagError, BagNeedsRecovery, BagReader, BagWriter, MessageDefinitionError,
    message_definition, recover, type_description_hash)

T0 = 1_700_000_000_000_000_000
PERIOD = 10_000_000  # 10 ms of log time between messages
TYPES = {
    '/auv/pose': 'geometry_msgs/msg/PoseStamped',
    '/auv/tau': 'std_msgs/msg/Float64MultiArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


def msg_class(type_name):
    package, folder, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{folder}'), name)


def make_message(topic, i):
    """A deterministic message of the topic's type, different for each i."""
    msg = msg_class(TYPES[topic])()
    stamp = T0 + i * PERIOD
    if topic == '/auv/pose':
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.header.frame_id = 'ned'
        msg.pose.position.x = 0.5 * i
        msg.pose.position.z = -2.0 - i
        msg.pose.orientation.w = 1.0
    elif topic == '/auv/tau':
        msg.data = [float(i), -1.5 * i, 0.0, 2.0, 3.25, float(i * i)]
    elif topic == '/diagnostics':
        status = msg_class('diagnostic_msgs/msg/DiagnosticStatus')(
            name='plant', hardware_id='auv_ppsmc', message=f'step {i}')
        status.values = [msg_class('diagnostic_msgs/msg/KeyValue')(key='i', value=str(i))]
        msg.status = [status]
    else:
        msg.clock.sec, msg.clock.nanosec = divmod(stamp, 1_000_000_000)
    return msg


def expected_stream(n_per_topic):
    """[(topic, cdr_bytes, log_time_ns)] in log-time order, topics interleaved."""
    out = []
    for i in range(n_per_topic):
        for k, topic in enumerate(TYPES):
            out.append((topic, serialize_message(make_message(topic, i)),
                        T0 + i * PERIOD + k * 1000))
    return out


def write_bag(bag_dir, stream, **kwargs):
    with BagWriter(bag_dir, **kwargs) as writer:
        for topic, type_name in TYPES.items():
            writer.add_topic(topic, type_name)
        for topic, data, log_time in stream:
            writer.write(topic, data, log_time)
    return writer


@pytest.mark.timeout(60)
def test_roundtrip_with_rosbags_mcap_ros2_and_bag_reader(tmp_path):
    stream = expected_stream(50)
    bag_dir = tmp_path / 'run1'
    write_bag(bag_dir, stream)
    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml', 'run1_0.mcap']

    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == len(stream)
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        assert {c.topic: c.msgcount for c in reader.connections} == {t: 50 for t in TYPES}
        got = [(c.topic, bytes(data), ts) for c, ts, data in reader.messages()]
    assert got == stream

    with AnyReader([bag_dir]) as reader:
        pose_conn = [c for c in reader.connections if c.topic == '/auv/pose']
        values = [reader.deserialize(data, c.msgtype).pose.position.z
                  for c, _, data in reader.messages(connections=pose_conn)]
    assert values == [-2.0 - i for i in range(50)]

    with open(bag_dir / 'run1_0.mcap', 'rb') as f:  # mcap_ros2 decodes from our schema text
        decoded = [(channel.topic, message.data, message.log_time, ros_msg)
                   for _, channel, message, ros_msg in make_reader(
                       f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert [m[:3] for m in decoded] == stream
    taus = [list(m[3].data) for m in decoded if m[0] == '/auv/tau']
    assert taus == [list(make_message('/auv/tau', i).data) for i in range(50)]

    ours = BagReader(bag_dir)
    assert [(t, data, ts) for t, _, data, ts in ours] == stream
    assert {n: (i.type, i.message_count) for n, i in ours.topics.items()} == {
        t: (TYPES[t], 50) for t in TYPES}
    first_pose = next(ours.messages(['/auv/pose']))
    assert BagReader.deserialize(first_pose[1], first_pose[2]) == make_message('/auv/pose', 0)


@pytest.mark.timeout(60)
def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    stream = expected_stream(20)
    write_bag(tmp_path / 'meta', stream)
    info = yaml.safe_load((tmp_path / 'meta' / 'metadata.yaml').read_text())
    info = info['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['meta_0.mcap']
    assert info['message_count'] == len(stream)
    assert info['starting_time']['nanoseconds_since_epoch'] == stream[0][2]
    assert info['duration']['nanoseconds'] == stream[-1][2] - stream[0][2]
    assert info['files'][0]['message_count'] == len(stream)
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TYPES)
    for name, entry in topics.items():
        meta = entry['topic_metadata']
        assert entry['message_count'] == 20
        assert meta['type'] == TYPES[name]
        assert meta['serialization_format'] == 'cdr'
        assert meta['offered_qos_profiles'] == []
        assert meta['type_description_hash'] == type_description_hash(TYPES[name])
        assert meta['type_description_hash'].startswith('RIHS01_')


@pytest.mark.timeout(60)
def test_schema_text_and_qos_in_mcap(tmp_path):
    from rclpy.qos import qos_profile_parameter_events
    bag_dir = tmp_path / 'qos'
    with BagWriter(bag_dir) as writer:
        writer.add_topic('/auv/pose', 'geometry_msgs/msg/PoseStamped',
                         [qos_profile_parameter_events])
        writer.write('/auv/pose', serialize_message(make_message('/auv/pose', 0)), T0)
    with open(bag_dir / 'qos_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
    schema = next(iter(summary.schemas.values()))
    channel = next(iter(summary.channels.values()))
    assert (schema.name, schema.encoding) == ('geometry_msgs/msg/PoseStamped', 'ros2msg')
    text = schema.data.decode()
    assert text == message_definition('geometry_msgs/msg/PoseStamped')
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert headers == ['MSG: geometry_msgs/Pose', 'MSG: geometry_msgs/Point',
                       'MSG: geometry_msgs/Quaternion', 'MSG: std_msgs/Header',
                       'MSG: builtin_interfaces/Time']
    assert text.count('=' * 80 + '\n') == len(headers)
    assert channel.message_encoding == 'cdr'
    qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
    assert qos == [{'history': 'keep_last', 'depth': 1000, 'reliability': 'reliable',
                    'durability': 'volatile', 'deadline': {'sec': 0, 'nsec': 0},
                    'lifespan': {'sec': 0, 'nsec': 0}, 'liveliness': 'system_default',
                    'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
                    'avoid_ros_namespace_conventions': False}]
    with RosbagsReader(bag_dir) as reader:  # metadata.yaml and channel QoS must agree
        assert [c.ext.offered_qos_profiles[0].depth for c in reader.connections] == [1000]
        assert len(list(reader.messages())) == 1


def rosbags_messages(bag_dir):
    with RosbagsReader(bag_dir) as reader:
        return [(c.topic, bytes(data), ts) for c, ts, data in reader.messages()]


def copy_bag(bag_dir, to):
    """What a SIGKILL (or a power loss after the OS wrote its cache) leaves: the files as they
    are now."""
    shutil.copytree(bag_dir, to)
    return to


def flushed_metadata(bag_dir):
    return yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


@pytest.mark.timeout(60)
def test_open_bag_is_readable_as_last_flushed(tmp_path):
    """From its creation and after every flush, the folder of a writer that is never closed
    (killed) opens with rosbags and BagReader, unindexed, and holds exactly what was flushed,
    which metadata.yaml counts; recover() then adds the index."""
    stream = expected_stream(100)
    live = tmp_path / 'live'
    writer = BagWriter(live, flush_period=1e9)         # flushes only when told
    copies = [(copy_bag(live, tmp_path / 'c0'), 0)]    # as created
    for topic, type_name in TYPES.items():
        writer.add_topic(topic, type_name)
    for i, (topic, data, log_time) in enumerate(stream, 1):
        writer.write(topic, data, log_time)
        if i in (1, 57, 203):
            writer.flush()
            assert writer.flushed_count == i
        if i in (1, 100, 203, 399):                    # after a flush, or between two
            copies.append((copy_bag(live, tmp_path / f'c{i}'), writer.flushed_count))
    writer.close()
    assert [n for _, n in copies] == [0, 1, 57, 203, 203]
    for bag_dir, flushed in copies:
        info = flushed_metadata(bag_dir)
        assert info['message_count'] == flushed
        assert {t['topic_metadata']['name']: t['message_count']
                for t in info['topics_with_message_count']} == {
            t: sum(1 for m in stream[:flushed] if m[0] == t) for t in TYPES if flushed}
        assert rosbags_messages(bag_dir) == stream[:flushed]
        ours = BagReader(bag_dir)
        assert not ours.indexed
        assert [(t, d, ts) for t, _, d, ts in ours] == stream[:flushed]
        assert recover(bag_dir) == flushed
        assert BagReader(bag_dir).indexed
        assert rosbags_messages(bag_dir) == stream[:flushed]
    closed = BagReader(live)
    assert closed.indexed and closed.message_count == len(stream)


@pytest.mark.timeout(60)
def test_flushes_follow_log_time_and_a_kill_loses_at_most_the_last_period(tmp_path):
    stream = expected_stream(300)  # 1200 messages over 3 s of log time
    live = tmp_path / 'live'
    writer = BagWriter(live, flush_period=0.5)
    for topic, type_name in TYPES.items():
        writer.add_topic(topic, type_name)
    for topic, data, log_time in stream:
        writer.write(topic, data, log_time)
    killed = copy_bag(live, tmp_path / 'killed')
    writer.close()
    # Flushes happen at least every 0.5 s of log time: only the last 0.5 s may be missing.
    flushed = [m for m in stream if m[2] <= stream[-1][2] - 500_000_000]
    got = rosbags_messages(killed)
    assert len(got) >= len(flushed)
    assert got == stream[:len(got)]
    assert recover(killed) == len(got)
    assert recover(killed) == len(got)  # idempotent


def test_metadata_text_is_what_yaml_safe_dump_gives(tmp_path):
    """metadata.yaml is rendered from cached pieces at each flush: the same text as
    yaml.safe_dump of the metadata, for any counts and topics (QoS profiles included)."""
    from rclpy.qos import qos_profile_parameter_events, qos_profile_sensor_data
    writer = BagWriter(tmp_path / 'meta-text', flush_period=1e9)
    try:
        def check():
            meta = writer.metadata()
            text = (tmp_path / 'meta-text' / 'metadata.yaml').read_text()
            assert text == yaml.safe_dump(meta, sort_keys=False)
            inner = writer._metadata.render(writer._start_ns or 0, writer._end_ns, inner=True)
            assert inner == yaml.safe_dump(meta['rosbag2_bagfile_information'],
                                           sort_keys=False)
        check()                                          # no topic, no message
        writer.add_topic('/auv/pose', TYPES['/auv/pose'], [qos_profile_sensor_data])
        writer.flush()
        check()                                          # a topic, no message yet
        writer.add_topic('/diagnostics', TYPES['/diagnostics'],
                         [qos_profile_parameter_events, qos_profile_sensor_data])
        for topic, data, log_time in expected_stream(7):
            if writer.has_topic(topic):
                writer.write(topic, data, log_time)
        writer.flush()
        check()
    finally:
        writer.close()


@pytest.mark.timeout(60)
def test_recover_truncated_finished_file(tmp_path):
    stream = expected_stream(300)
    bag_dir = tmp_path / 'cut'
    write_bag(bag_dir, stream, flush_period=0.5)
    mcap_path = bag_dir / 'cut_0.mcap'
    with open(mcap_path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    cut = int(mcap_path.stat().st_size * 0.7)
    whole = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    in_whole_chunks = [m for m in stream if m[2] <= max(c.message_end_time for c in whole)]
    data = mcap_path.read_bytes()
    mcap_path.write_bytes(data[:cut])
    (bag_dir / 'metadata.yaml').unlink()

    recovered = recover(bag_dir)
    got = rosbags_messages(bag_dir)
    assert recovered == len(got) >= 0.95 * len(in_whole_chunks)
    assert got == stream[:len(got)]
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == recovered


@pytest.mark.timeout(60)
def test_power_loss_cut_anywhere_is_named_and_recovered(tmp_path):
    """A file cut short at any byte (a power loss before the OS wrote its cache) fails with the
    command that repairs it; recover() then restores at least every flush wholly before the
    cut, as a prefix of what was written."""
    stream = expected_stream(200)
    live = tmp_path / 'live'
    writer = BagWriter(live, flush_period=0.1)
    for topic, type_name in TYPES.items():
        writer.add_topic(topic, type_name)
    commits = []                                      # (file size, messages in it)
    for topic, data, log_time in stream:
        if writer.flush_if_due(log_time):
            commits.append((writer._file.tell(), writer.flushed_count))
        writer.write(topic, data, log_time)
    writer.flush()
    commits.append((writer._file.tell(), writer.flushed_count))
    open_copy = copy_bag(live, tmp_path / 'open')
    writer.close()
    assert len(commits) > 15
    size = (open_copy / 'live_0.mcap').stat().st_size
    for k, cut in enumerate([20, commits[3][0], commits[3][0] + 7, size // 3, size // 2,
                             size - 45, size - 1]):
        bag_dir = copy_bag(open_copy, tmp_path / f'cut{k}')
        with open(bag_dir / 'live_0.mcap', 'r+b') as f:
            f.truncate(cut)
        with pytest.raises(BagNeedsRecovery, match=f'auv-ppsmc recover {bag_dir}$'):
            BagReader(bag_dir)
        with pytest.raises(Exception):
            rosbags_messages(bag_dir)
        whole = max((n for end, n in commits if end <= cut), default=0)
        recovered = recover(bag_dir)
        got = rosbags_messages(bag_dir)
        assert recovered == len(got) >= whole, (cut, whole)
        assert got == stream[:len(got)]


@pytest.mark.timeout(60)
def test_broken_metadata_is_named_and_rebuilt(tmp_path):
    stream = expected_stream(20)
    bag_dir = tmp_path / 'meta'
    write_bag(bag_dir, stream)
    text = (bag_dir / 'metadata.yaml').read_text()
    (bag_dir / 'metadata.yaml').write_text(text[:len(text) // 2])   # cut by a power loss
    with pytest.raises(BagNeedsRecovery, match=f'metadata.yaml.*auv-ppsmc recover {bag_dir}'):
        BagReader(bag_dir)
    assert recover(bag_dir) == len(stream)
    assert rosbags_messages(bag_dir) == stream


@pytest.mark.timeout(60)
def test_an_interrupted_close_leaves_the_flushed_bag_and_a_second_close_ends_it(tmp_path):
    """close() prepares everything before its one write: a KeyboardInterrupt inside it (a
    Ctrl-C in a program without the nodes' signal handling) leaves the bag as last flushed,
    readable; closing again finishes the folder with that content."""
    stream = expected_stream(50)
    bag_dir = tmp_path / 'interrupted'
    writer = BagWriter(bag_dir, flush_period=1e9)
    for topic, type_name in TYPES.items():
        writer.add_topic(topic, type_name)
    for topic, data, log_time in stream[:120]:
        writer.write(topic, data, log_time)
    writer.flush()
    for topic, data, log_time in stream[120:]:
        writer.write(topic, data, log_time)

    def interrupted():
        raise KeyboardInterrupt
    writer._writer.finish = interrupted
    with pytest.raises(KeyboardInterrupt):
        writer.close()
    assert not writer.closed
    assert rosbags_messages(bag_dir) == stream[:120]
    writer.close()
    assert writer.closed
    assert rosbags_messages(bag_dir) == stream[:120]
    assert flushed_metadata(bag_dir)['message_count'] == 120
    with pytest.raises(BagError, match='closed'):
        writer.write('/clock', stream[0][1], T0)


@pytest.mark.timeout(60)
def test_recover_bag_killed_before_first_flush(tmp_path):
    bag_dir = tmp_path / 'early'
    bag_dir.mkdir()
    (bag_dir / 'early_0.mcap').write_bytes(b'')
    assert recover(bag_dir) == 0
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == 0
    live = BagWriter(tmp_path / 'open')  # header only, no message flushed yet
    live.add_topic('/auv/pose', TYPES['/auv/pose'])
    live.write('/auv/pose', serialize_message(make_message('/auv/pose', 0)), T0)
    copy = tmp_path / 'copy'
    copy.mkdir()
    shutil.copy(live.path, copy / 'open_0.mcap')
    live.close()
    assert recover(copy) == 0
    assert BagReader(copy).message_count == 0


@pytest.mark.timeout(60)
def test_recover_complete_bag_is_a_noop(tmp_path):
    stream = expected_stream(30)
    bag_dir = tmp_path / 'whole'
    write_bag(bag_dir, stream)
    before = (bag_dir / 'whole_0.mcap').read_bytes()
    meta_before = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    assert recover(bag_dir) == len(stream)
    assert recover(bag_dir) == len(stream)
    assert (bag_dir / 'whole_0.mcap').read_bytes() == before
    assert yaml.safe_load((bag_dir / 'metadata.yaml').read_text()) == meta_before


@pytest.mark.timeout(60)
def test_missing_and_malformed_bags_raise_bag_error(tmp_path):
    missing = tmp_path / 'nope'
    for call in (BagReader, recover):
        with pytest.raises(BagError, match=str(missing)):
            call(missing)

    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagError, match='not a bag'):
        BagReader(empty)

    garbage = tmp_path / 'garbage'
    garbage.mkdir()
    (garbage / 'garbage_0.mcap').write_bytes(b'this is not an mcap file at all' * 10)
    with pytest.raises(BagError, match='garbage_0.mcap.*bad magic'):
        BagReader(garbage)
    with pytest.raises(BagError, match='bad magic'):
        recover(garbage)

    bad_meta = tmp_path / 'badmeta'
    write_bag(bad_meta, expected_stream(3))
    (bad_meta / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2')
    with pytest.raises(BagError, match='metadata.yaml'):
        BagReader(bad_meta)
    (bad_meta / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'storage_identifier': 'mcap', 'relative_file_paths': ['other_0.mcap']}}))
    with pytest.raises(BagError, match='missing files'):
        BagReader(bad_meta)
    assert recover(bad_meta) == 4 * 3  # metadata rebuilt from the MCAP file
    assert len(rosbags_messages(bad_meta)) == 12

    corrupt = tmp_path / 'corrupt'
    write_bag(corrupt, expected_stream(3))
    path = corrupt / 'corrupt_0.mcap'
    data = bytearray(path.read_bytes())
    data[-30:-20] = b'\xff' * 10  # break the footer's offsets
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match='corrupt_0.mcap'):
        list(BagReader(corrupt))


@pytest.mark.timeout(60)
def test_writer_misuse(tmp_path):
    bag_dir = tmp_path / 'w'
    with BagWriter(bag_dir) as writer:
        with pytest.raises(BagError, match='not added'):
            writer.write('/nowhere', b'\x00\x01\x00\x00', T0)
        with pytest.raises(MessageDefinitionError):
            writer.add_topic('/x', 'no_such_pkg/msg/Thing')
        writer.add_topic('/x', 'std_msgs/msg/Float64MultiArray')
        with pytest.raises(BagError, match='already added'):
            writer.add_topic('/x', 'geometry_msgs/msg/PoseStamped')
    with pytest.raises(BagError, match='closed'):
        writer.write('/x', b'', T0)
    with pytest.raises(BagError, match='not empty'):
        BagWriter(bag_dir)
    assert BagReader(bag_dir).message_count == 0
    assert isinstance(BagError('x'), ValueError)
    assert Path(bag_dir / 'metadata.yaml').exists()


# --- the fast message path ------------------------------------------------------------------

_LOG_TIMES = st.integers(0, 2**63 - 1)


@settings(max_examples=60, deadline=None)
@given(messages=st.lists(st.tuples(st.integers(0, 2), _LOG_TIMES, st.binary(max_size=300),
                                   st.integers(0, 2**32 - 1)), max_size=60),
       chunk_size=st.sampled_from([64, 1000, 1 << 20]),
       compression=st.sampled_from([CompressionType.NONE, CompressionType.ZSTD]),
       flush_at=st.sets(st.integers(0, 59), max_size=4))
def test_fast_writer_writes_the_library_writers_bytes(messages, chunk_size, compression,
                                                      flush_at):
    """FastWriter.add_message gives the file mcap's Writer gives: chunks rolled over at
    chunk_size, log times in any order, flushes between messages, the summary at the end."""
    assert mcap_writer.FAST                 # this version of mcap: the fast path is taken
    files = []
    for cls in (Writer, mcap_writer.FastWriter):
        stream = io.BytesIO()
        writer = cls(stream, chunk_size=chunk_size, compression=compression)
        writer.start(profile='ros2', library='test')
        assert getattr(writer, '_fast', cls is mcap_writer.FastWriter) is (
            cls is mcap_writer.FastWriter)
        schema = writer.register_schema(name='std_msgs/msg/String', encoding='ros2msg',
                                        data=b'string data')
        channels = [writer.register_channel(topic=f'/t{i}', message_encoding='cdr',
                                            schema_id=schema) for i in range(3)]
        for k, (channel, log_time, data, sequence) in enumerate(messages):
            writer.add_message(channel_id=channels[channel], log_time=log_time, data=data,
                               publish_time=log_time // 2, sequence=sequence)
            if k in flush_at:
                writer.flush()
        writer.finish()
        files.append(stream.getvalue())
    assert files[0] == files[1]


@settings(max_examples=60, deadline=None)
@given(batches=st.lists(st.tuples(st.integers(0, 2), st.lists(st.tuples(
    _LOG_TIMES, st.binary(max_size=200)), max_size=12)), max_size=12),
       chunk_size=st.sampled_from([64, 1000, 1 << 20]),
       flush_at=st.sets(st.integers(0, 11), max_size=4))
def test_add_messages_writes_what_add_message_writes(batches, chunk_size, flush_at):
    """FastWriter.add_messages (one channel's batch, sequences counted on) gives the bytes of
    add_message of each, whether the batch fits in the open chunk or rolls it over."""
    files = []
    for batched in (False, True):
        stream = io.BytesIO()
        writer = mcap_writer.FastWriter(stream, chunk_size=chunk_size,
                                        compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(name='std_msgs/msg/String', encoding='ros2msg',
                                        data=b'string data')
        channels = [writer.register_channel(topic=f'/t{i}', message_encoding='cdr',
                                            schema_id=schema) for i in range(3)]
        sequence = [0, 0, 0]
        for k, (channel, batch) in enumerate(batches):
            logs = [log for log, _ in batch]
            datas = [data for _, data in batch]
            publishes = [log // 3 for log in logs]
            if batched:
                writer.add_messages(channels[channel], logs, datas, publishes, sequence[channel])
            else:
                for i, log in enumerate(logs):
                    writer.add_message(channels[channel], log, datas[i], publishes[i],
                                       sequence[channel] + i)
            sequence[channel] += len(batch)
            if k in flush_at:
                writer.flush()
        writer.finish()
        files.append(stream.getvalue())
    assert files[0] == files[1]


@settings(max_examples=40, deadline=None)
@given(polls=st.lists(st.lists(st.tuples(st.sampled_from(list(TYPES)), st.integers(1, 6)),
                               max_size=5), min_size=1, max_size=6),
       flush_period=st.sampled_from([0.0, 0.025, 0.1, 10.0]), wall_due=st.booleans())
def test_write_batch_writes_the_bag_write_writes(tmp_path_factory, polls, flush_period,
                                                 wall_due):
    """BagWriter.write_batch of each topic's messages of a poll gives the MCAP file and the
    metadata.yaml that write of each message gives: flushes by log time after the same
    message, a wall-clock flush due at a batch's start after its first message (the clock held
    still, so that both paths see the same time)."""
    from auv_ppsmc.ros import bag as bag_module
    clock = [1000.0]
    results = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(bag_module.time, 'monotonic', lambda: clock[0])
        for batched in (False, True):
            results.append(_write_polls(tmp_path_factory, polls, flush_period, wall_due,
                                        clock, batched))
    assert results[0] == results[1]


@functools.lru_cache(maxsize=None)
def _cdr(topic, i):
    """serialize_message of make_message, once (rclpy leaves the padding bytes as it finds
    them: two calls can differ there)."""
    return serialize_message(make_message(topic, i))


def _write_polls(tmp_path_factory, polls, flush_period, wall_due, clock, batched):
    """(file after the last write, its metadata.yaml, flushes, file closed) of the polls."""
    clock[0] = 1000.0
    bag_dir = tmp_path_factory.mktemp('batch' if batched else 'single') / 'bag'
    writer = BagWriter(bag_dir, flush_period=flush_period)
    for topic, type_name in TYPES.items():
        writer.add_topic(topic, type_name)
    i = 0
    for poll in polls:
        if wall_due:
            clock[0] += 2 * flush_period + 0.001
        for topic, count in poll:
            batch = []
            for _ in range(count):
                i += 1
                batch.append((T0 + i * PERIOD // 4 + (i % 3) * PERIOD // 2, _cdr(topic, i),
                              T0 + i))            # log times now and then going back
            if batched:
                writer.write_batch(topic, batch)
            else:
                for log, data, publish in batch:
                    writer.write(topic, data, log, publish)
    result = ((bag_dir / writer.file_name).read_bytes(),
              (bag_dir / 'metadata.yaml').read_text(), writer.flushed_count)
    writer.close()
    return result + ((bag_dir / writer.file_name).read_bytes(),)


def test_write_batch_takes_what_write_takes_and_fails_where_it_fails(tmp_path):
    """Another type (a bytearray, a float time) is written as write() writes it; a negative log
    time raises write()'s BagError after the messages before it, its ``written`` counting them."""
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic('/auv/pose', TYPES['/auv/pose'])
        data = serialize_message(make_message('/auv/pose', 1))
        writer.write_batch('/auv/pose', [(T0, bytearray(data), T0), (T0 + 5.0, data, T0)])
        with pytest.raises(BagError, match='negative log time') as caught:
            writer.write_batch('/auv/pose', [(T0 + 10, data, T0), (-1, data, T0)])
        assert (caught.value.written, caught.value.rejected) == (1, 1)
        with pytest.raises(BagError, match='not added'):
            writer.write_batch('/auv/other', [(T0, data, T0)])
    assert BagReader(tmp_path / 'b').topics['/auv/pose'].message_count == 3
