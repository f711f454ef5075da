"""auv_ppsmc.ros.wire, the CDR fast path, against rclpy's own serialization (no ROS graph).

For every type of the topic contract, with any frame_id/label (unicode, empty), any float
(finite or not) and any stamp: our bytes are the bytes ``serialize_message`` makes of the same
message except in the alignment padding (which we zero and rclpy leaves as whatever was in its
buffer), ``deserialize_message`` gives that message back, and decoding ``serialize_message``'s
bytes gives the message's numbers, bit for bit. Anything that is not such a message raises
WireError, nothing else.
"""

import math
import struct

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from hypothesis import example, given, strategies as st
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, UInt64

from auv_ppsmc.ros import wire

# ROS strings are UTF-8 without NUL (rclpy stops a C string there); any other character goes.
TEXT = st.text(st.characters(codec='utf-8', exclude_characters='\x00'), max_size=40)
FLOATS = st.floats(allow_nan=True, allow_infinity=True)
UINT32 = st.integers(0, 2 ** 32 - 1)
SEC = st.integers(-2 ** 31, 2 ** 31 - 1)
NANOSEC = st.integers(0, 999_999_999)


def assert_same_but_padding(ours, reference, padding):
    """Equal bytes outside ``padding`` (positions), zeros in ours there."""
    assert len(ours) == len(reference)
    pad = set(padding)
    assert all(ours[i] == 0 for i in pad)
    assert [b for i, b in enumerate(ours) if i not in pad] == [
        b for i, b in enumerate(reference) if i not in pad]


def _align(end, to):
    """Padding after byte ``end`` to the next multiple of ``to`` in the CDR body (which starts
    after the 4-byte encapsulation header)."""
    return range(end, end + (-(end - 4)) % to)


def stamped_padding(frame):
    """A header, then doubles: the padding from the frame_id's NUL to 8-byte alignment."""
    return _align(4 + 12 + len(frame.encode()) + 1, 8)     # sec, nanosec, length; chars, NUL


def array_padding(label):
    """One dimension, then doubles: after the label to 4 bytes, before the data to 8."""
    end = 4 + 8 + len(label.encode()) + 1                  # dim count, length; chars, NUL
    first = _align(end, 4)
    return list(first) + list(_align(end + len(first) + 16, 8))  # size stride offset count


def bits(values):
    """The IEEE-754 bytes of each float: equality that tells NaNs and signed zeros apart."""
    return [struct.pack('<d', v) for v in values]


#: Where the six values of the other stamped types live: (body field, first, second vector).
PAIRS = {TwistStamped: ('twist', 'linear', 'angular'),
         AccelStamped: ('accel', 'linear', 'angular'),
         WrenchStamped: ('wrench', 'force', 'torque')}


def vectors(msg):
    """The float-holding sub-messages of a stamped message, in wire order."""
    if isinstance(msg, PoseStamped):
        return msg.pose.position, msg.pose.orientation
    body, first, second = PAIRS[type(msg)]
    part = getattr(msg, body)
    return getattr(part, first), getattr(part, second)


def stamped(cls, sec, nanosec, frame, values):
    """A message of a stamped type with its float fields set in wire order."""
    msg = cls()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    first, second = vectors(msg)
    first.x, first.y, first.z = values[:3]
    second.x, second.y, second.z = values[3:6]
    if cls is PoseStamped:
        second.w = values[6]
    return msg


def values_of(msg):
    """The float fields of a stamped message in wire order (what decode_stamped returns)."""
    first, second = vectors(msg)
    tail = [second.w] if isinstance(msg, PoseStamped) else []
    return [first.x, first.y, first.z, second.x, second.y, second.z] + tail


@given(cls=st.sampled_from([PoseStamped, TwistStamped, AccelStamped, WrenchStamped]),
       sec=SEC, nanosec=NANOSEC, frame=TEXT, data=st.data())
@example(cls=PoseStamped, sec=0, nanosec=0, frame='', data=None)
def test_stamped_bytes_are_rclpys_and_decode_to_the_numbers(cls, sec, nanosec, frame, data):
    n = wire.STAMPED_VALUES[cls]
    values = ([0.0] * n if data is None
              else data.draw(st.lists(FLOATS, min_size=n, max_size=n), label='values'))
    msg = stamped(cls, sec, nanosec, frame, values)
    reference = serialize_message(msg)
    stamp_ns = sec * 1_000_000_000 + nanosec
    ours = (wire.encode_pose(stamp_ns, frame, values[:3], values[3:]) if cls is PoseStamped
            else wire.encode_vector6(stamp_ns, frame, values))
    assert_same_but_padding(ours, reference, stamped_padding(frame))
    back = deserialize_message(ours, cls)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (
        sec, nanosec, frame)
    assert bits(values_of(back)) == bits(values)
    sample = wire.decode_stamped(reference, n)
    assert sample == wire.Sample(stamp_ns, sec, nanosec, frame, sample.values)
    assert bits(sample.values) == bits(values)


dimension = st.builds(MultiArrayDimension, label=TEXT, size=UINT32, stride=UINT32)


@given(label=TEXT, values=st.lists(FLOATS, max_size=20))
@example(label='', values=[])
def test_array_bytes_are_rclpys_and_decode_to_the_numbers(label, values):
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    msg.data = values
    ours = wire.encode_array(values, label)
    assert_same_but_padding(ours, serialize_message(msg), array_padding(label))
    back = deserialize_message(ours, Float64MultiArray)
    assert back.layout.dim[0].label == label and bits(back.data) == bits(values)
    got_label, got = wire.decode_array(ours)
    assert got_label == label and bits(got) == bits(values)


@given(dims=st.lists(dimension, max_size=3), offset=st.one_of(st.integers(0, 25), UINT32),
       values=st.lists(FLOATS, max_size=20))
def test_any_array_layout_decodes_as_the_first_dimension_says(dims, offset, values):
    """A Float64MultiArray from elsewhere: data_offset and the first dimension's size pick the
    values (as convert.array_from_msg does with the message object); no dimension: all."""
    msg = Float64MultiArray()
    msg.layout.dim = dims
    msg.layout.data_offset = offset
    msg.data = values
    label, got = wire.decode_array(serialize_message(msg))
    if dims:
        assert label == dims[0].label
        assert bits(got) == bits(values[offset:offset + dims[0].size])
    else:
        assert label == '' and bits(got) == bits(values[offset:])


@given(value=FLOATS)
def test_float64(value):
    ours = wire.encode_float64(value)
    assert ours == serialize_message(Float64(data=value))
    assert bits([deserialize_message(ours, Float64).data]) == bits([value])
    assert bits([wire.decode_float64(ours)]) == bits([value])


@given(sec=SEC, nanosec=NANOSEC)
@example(sec=-1, nanosec=999_999_999)
def test_clock(sec, nanosec):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = sec, nanosec
    stamp_ns = sec * 1_000_000_000 + nanosec
    ours = wire.encode_clock(stamp_ns)
    assert ours == serialize_message(msg)
    back = deserialize_message(ours, Clock)
    assert (back.clock.sec, back.clock.nanosec) == (sec, nanosec)
    assert wire.decode_clock(ours) == stamp_ns


@given(value=st.integers(0, 2 ** 64 - 1))
def test_uint64(value):
    ours = wire.encode_uint64(value)
    assert ours == serialize_message(UInt64(data=value))
    assert deserialize_message(ours, UInt64).data == value
    assert wire.decode_uint64(ours) == value


@given(cls=st.sampled_from(wire.TYPES), data=st.binary(max_size=120))
def test_what_is_not_a_message_raises_wire_error_only(cls, data):
    """Arbitrary bytes, behind a valid little-endian header half of the time: a decoder
    returns or raises WireError (a ValueError the nodes count and drop), never anything else."""
    decode = {PoseStamped: lambda d: wire.decode_stamped(d, 7),
              TwistStamped: lambda d: wire.decode_stamped(d, 6),
              AccelStamped: lambda d: wire.decode_stamped(d, 6),
              WrenchStamped: lambda d: wire.decode_stamped(d, 6),
              Float64MultiArray: wire.decode_array, Float64: wire.decode_float64,
              Clock: wire.decode_clock, UInt64: wire.decode_uint64}[cls]
    for candidate in (data, b'\x00\x01\x00\x00' + data):
        try:
            decode(candidate)
        except wire.WireError:
            pass


@given(cls=st.sampled_from([PoseStamped, TwistStamped]), frame=TEXT, cut=st.integers(0, 200))
def test_a_truncated_message_raises_wire_error(cls, frame, cut):
    n = wire.STAMPED_VALUES[cls]
    data = serialize_message(stamped(cls, 3, 4, frame, [1.5] * n))
    cut = min(cut, len(data) - 1)
    with pytest.raises(wire.WireError):
        wire.decode_stamped(data[:cut], n)


@given(messages=st.lists(st.tuples(st.sampled_from(['map_ned', 'base_link_frd', 'm', '']),
                                   st.booleans(), st.integers(0, 200)), min_size=1, max_size=8))
def test_a_stamped_decoder_equals_decode_stamped_message_for_message(messages):
    """A subscription's decoder (the last frame's layout kept) returns what decode_stamped
    returns, or raises WireError where it does, over a stream whose frames, byte order and
    length change from one message to the next."""
    decode = wire.stamped_decoder(7)
    for k, (frame, big, cut) in enumerate(messages):
        data = serialize_message(stamped(PoseStamped, k, 2 * k, frame, [0.5 + k] * 7))
        if big:
            body = struct.pack(f'>iII{len(frame) + 1}s', k, 2 * k, len(frame) + 1,
                               frame.encode() + b'\x00')
            body += b'\x00' * ((-len(body)) % 8) + struct.pack('>7d', *[0.5 + k] * 7)
            data = b'\x00\x00\x00\x00' + body
        if cut % 3 == 0:                                    # a third of them cut short
            data = data[:cut % len(data)]
        try:
            expected = wire.decode_stamped(data, 7)
        except wire.WireError:
            with pytest.raises(wire.WireError):
                decode(data)
            continue
        assert decode(data) == expected


def test_big_endian_bytes_decode_too():
    """A big-endian writer (CDR allows either): the same numbers."""
    body = struct.pack('>iII2s2x7d', 5, 6, 2, b'm\x00', *[math.pi] * 7)
    sample = wire.decode_stamped(b'\x00\x00\x00\x00' + body, 7)
    assert (sample.sec, sample.nanosec, sample.frame) == (5, 6, 'm')
    assert sample.values == (math.pi,) * 7


#: (label, length) of a stream's arrays: mostly the one before, as a subscription gets them.
ARRAY_SHAPES = st.sampled_from([('u', 8)] * 4 + [('v', 8), ('u', 7), ('thrusters:h1,h2', 2),
                                                 ('', 0)])


@given(messages=st.lists(st.tuples(ARRAY_SHAPES, st.sampled_from([0, 0, 0, 1, 2, 3, 4, 5]),
                                   st.integers(0, 300)), min_size=1, max_size=12))
def test_an_array_decoder_equals_decode_array_message_for_message(messages):
    """A subscription's array decoder (the last array's prefix kept) returns what decode_array
    returns, or raises WireError where it does, over a stream whose labels, lengths, layouts
    (ours; rclpy's with a data offset or a second dimension; big endian) change."""
    decode = wire.array_decoder()
    for k, ((label, n), kind, cut) in enumerate(messages):
        values = [0.5 + k + i for i in range(n)]
        if kind < 3:                                   # what the graph's nodes send
            values += [99.0] * (kind == 2)             # one more value: another length
            data = wire.encode_array(values, label)
        else:
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(label=label, size=max(n - 1, 0), stride=n)]
            if kind == 4:
                msg.layout.dim.append(MultiArrayDimension(label='b', size=1, stride=1))
            msg.layout.data_offset = 1 if kind == 3 else 0
            msg.data = values
            data = serialize_message(msg)
            if kind == 5:                              # the same array, big endian
                data = big_endian_array(label, values)
        if cut % 4 == 0:                               # a quarter of them cut short
            cut = len(data) - 1 - cut % 12 if cut % 8 == 0 else cut   # often past the prefix
            data = data[:cut % len(data)]
        try:
            expected = wire.decode_array(data)
        except wire.WireError:
            with pytest.raises(wire.WireError):
                decode(data)
            continue
        assert decode(data) == expected


def big_endian_array(label, values):
    """A one-dimension Float64MultiArray in big-endian CDR."""
    name = label.encode() + b'\x00'
    body = struct.pack(f'>II{len(name)}s', 1, len(name), name)
    body += b'\x00' * ((-len(body)) % 4) + struct.pack('>IIII', len(values), len(values), 0,
                                                       len(values))
    body += b'\x00' * ((-len(body)) % 8 if values else 0)
    return b'\x00\x00\x00\x00' + body + struct.pack(f'>{len(values)}d', *values)


def test_encode_array_packs_any_number_as_its_float():
    """Ints, bools, numpy scalars: the bytes of float() of each; a numeric string as before
    (float('1.5')); anything else the TypeError of float()."""
    import numpy as np
    floats = [1.0, 2.0, 1.0, float(np.float32(0.1)), 0.25]
    assert wire.encode_array([1, 2.0, True, np.float32(0.1), np.float64(0.25)], 'u') == \
        wire.encode_array(floats, 'u')
    assert wire.encode_array(('1.5', 2), 'u') == wire.encode_array([1.5, 2.0], 'u')
    assert wire.encode_array(iter([1.0, 2.0]), 'u') == wire.encode_array([1.0, 2.0], 'u')
    with pytest.raises(TypeError):
        wire.encode_array([None], 'u')


STATUS = st.tuples(st.integers(0, 3), TEXT, TEXT, TEXT, st.lists(st.tuples(TEXT, TEXT),
                                                                 max_size=6))


@given(sec=st.integers(0, 2 ** 31 - 1), nanosec=NANOSEC, frame=TEXT,
       statuses=st.lists(STATUS, max_size=3))
def test_diagnostics_bytes_are_the_message(sec, nanosec, frame, statuses):
    """encode_diagnostics gives the bytes of the DiagnosticArray of the same fields: as long as
    serialize_message's, deserialized to that message."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    msg.status = [DiagnosticStatus(level=bytes([level]), name=name, message=message,
                                   hardware_id=hardware,
                                   values=[KeyValue(key=k, value=v) for k, v in values])
                  for level, name, message, hardware, values in statuses]
    ours = wire.encode_diagnostics(sec * 10 ** 9 + nanosec, frame, statuses)
    assert len(ours) == len(serialize_message(msg))
    assert deserialize_message(ours, DiagnosticArray) == msg
