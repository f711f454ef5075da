"""The graph's messages as CDR bytes, without rclpy message objects (the per-tick fast path).

In: serialized messages as a raw subscription hands them over (``create_subscription(...,
raw=True)``: the 4-byte encapsulation header, then the CDR body, little or big endian).
Out: bytes that ``Publisher.publish`` sends unchanged: the message
``rclpy.serialization.serialize_message`` makes, byte for byte but for the alignment padding
(rclpy leaves it uninitialised; here it is zero).

Types (the topic contract's per-tick types):

* ``PoseStamped``: :func:`encode_pose` / :func:`decode_stamped` (:func:`stamped_decoder` for a
  stream of them) with 7 values
  (position x y z, orientation x y z w);
* ``TwistStamped``, ``AccelStamped``, ``WrenchStamped`` (a header and two Vector3):
  :func:`encode_vector6` / :func:`decode_stamped` with 6 values;
* ``Float64MultiArray`` with one dimension: :func:`encode_array` / :func:`decode_array`
  (:func:`array_decoder` for a stream of them);
* ``Float64``, ``rosgraph_msgs/Clock``, ``UInt64``: :func:`encode_float64`,
  :func:`encode_clock`, :func:`encode_uint64` and their decoders;
* ``diagnostic_msgs/DiagnosticArray``: :func:`encode_diagnostics` (each node's status, 1 Hz).

A :class:`Sample` is what a decoder returns for a stamped message: ``stamp_ns``, ``sec``,
``nanosec``, ``frame`` and ``values`` (a tuple of floats). Bytes that are not a well-formed
message of the type raise :class:`WireError` (a ValueError).

Why: on these machines an rclpy message object costs about 80 µs to deserialize and 40 µs more
to publish than its bytes (``bench/bench_realtime.py``, docs/realtime.md); the struct codecs
here take a few µs.
"""

from collections import namedtuple
from functools import lru_cache
import struct

from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, UInt64

_NS = 1_000_000_000
_LE = b'\x00\x01\x00\x00'          # CDR little endian, no options
_BE = b'\x00\x00\x00\x00'

#: Number of float values of each stamped type.
STAMPED_VALUES = {PoseStamped: 7, TwistStamped: 6, AccelStamped: 6, WrenchStamped: 6}

Sample = namedtuple('Sample', 'stamp_ns sec nanosec frame values')
Sample.__doc__ = 'A decoded stamped message: its stamp (ns, and as sec/nanosec), frame, values.'


class WireError(ValueError):
    """Bytes that are not a well-formed message of the expected type."""


def _pad(offset, align):
    return (-offset) % align


@lru_cache(maxsize=64)
def _stamped_struct(frame, n):
    """struct of a header with ``frame`` followed by ``n`` doubles (little endian)."""
    name = frame.encode('utf-8') + b'\x00'
    body = 8 + 4 + len(name)                  # sec, nanosec, length, chars (body offsets)
    return struct.Struct(f'<4siII{len(name)}s{_pad(body, 8)}x{n}d'), name


def _stamp_parts(stamp_ns):
    sec, nanosec = divmod(int(stamp_ns), _NS)
    return sec, nanosec


def encode_pose(stamp_ns, frame, position, quaternion):
    """PoseStamped bytes of a position (x, y, z) and a quaternion (x, y, z, w)."""
    fmt, name = _stamped_struct(frame, 7)
    sec, nanosec = divmod(int(stamp_ns), _NS)       # _stamp_parts, inline (per message)
    return fmt.pack(_LE, sec, nanosec, len(name), name, *position, *quaternion)


def encode_vector6(stamp_ns, frame, values):
    """TwistStamped / AccelStamped / WrenchStamped bytes (the same layout) of six values."""
    fmt, name = _stamped_struct(frame, 6)
    sec, nanosec = divmod(int(stamp_ns), _NS)       # _stamp_parts, inline (per message)
    return fmt.pack(_LE, sec, nanosec, len(name), name, *values)


_HEADER = {'<': struct.Struct('<iII'), '>': struct.Struct('>iII')}


@lru_cache(maxsize=32)
def _doubles(endian, n):
    return struct.Struct(f'{endian}{n}d')


def decode_stamped(data, n):
    """The :class:`Sample` of a stamped message with ``n`` doubles after its header."""
    endian = _endian(data)
    try:
        sec, nanosec, length = _HEADER[endian].unpack_from(data, 4)
        end = 16 + length
        if length < 1 or data[end - 1] != 0:
            raise WireError('malformed frame_id')
        frame = str(data[16:end - 1], 'utf-8')
        values = _doubles(endian, n).unpack_from(data, end + (-(end - 4)) % 8)
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise WireError(f'malformed message ({exc})') from None
    return Sample(sec * _NS + nanosec, sec, nanosec, frame, values)


def stamped_decoder(n):
    """A function equal to ``decode_stamped(data, n)`` (the same Sample, the same WireError)
    that keeps the layout of the last frame it met: a little-endian message with the same
    frame as the one before is read in one ``unpack_from`` (a subscription's per-message path).

    Its attribute ``layout`` is that layout, ``[struct, frame bytes with its NUL, frame]``
    (``[None, None, None]`` before the first little-endian message): the fields of a message
    it fits are ``struct.unpack_from(data)`` = (sec, nanosec, frame length, frame bytes,
    values...), its frame length and bytes to be compared with the layout's."""
    last = [None, None, None]             # struct, frame bytes with its NUL, frame str

    def decode(data):
        fmt, name, frame = last
        if fmt is not None and data[:2] == b'\x00\x01':
            try:
                fields = fmt.unpack_from(data)
            except struct.error:
                fields = None
            if fields is not None and fields[3] == name and fields[2] == len(name):
                sec, nanosec = fields[0], fields[1]
                return Sample(sec * _NS + nanosec, sec, nanosec, frame, fields[4:])
        sample = decode_stamped(data, n)
        if data[:2] == b'\x00\x01':
            raw = sample.frame.encode('utf-8') + b'\x00'
            body = 12 + len(raw)
            last[:] = struct.Struct(f'<4xiII{len(raw)}s{_pad(body, 8)}x{n}d'), raw, sample.frame
        return sample
    decode.layout = last
    return decode


def _endian(data):
    head = data[:2]
    if head == b'\x00\x01':
        return '<'
    if head == b'\x00\x00':
        return '>'
    raise WireError(f'not plain CDR (encapsulation {bytes(head).hex()})')


@lru_cache(maxsize=64)
def _array_prefix(label, size):
    """The bytes of a one-dimension Float64MultiArray up to its data (label and size fixed)."""
    name = label.encode('utf-8') + b'\x00'
    body = 4 + 4 + len(name)                      # dim count, label length, label
    prefix = struct.pack(f'<4sII{len(name)}s', _LE, 1, len(name), name)
    prefix += b'\x00' * _pad(body, 4)
    body += _pad(body, 4) + 4 + 4 + 4 + 4         # size, stride, data_offset, data length
    prefix += struct.pack('<IIII', size, size, 0, size)
    return prefix + b'\x00' * _pad(body, 8)


def encode_array(values, label):
    """Float64MultiArray bytes of a 1-D vector with one dimension labelled ``label``."""
    if type(values) not in (list, tuple):
        values = list(values)
    try:                                  # numbers: packed as float() of each, without a loop
        data = _doubles('<', len(values)).pack(*values)
    except struct.error:
        values = [float(v) for v in values]           # float('1.5'), or its TypeError
        data = _doubles('<', len(values)).pack(*values)
    return _array_prefix(label, len(values)) + data


def decode_array(data):
    """(label, values) of a Float64MultiArray: the first dimension's label ('' without one) and
    its data as a tuple of floats, honouring ``data_offset`` and the first dimension's size."""
    endian = _endian(data)
    try:
        off = 4
        (ndim,) = struct.unpack_from(endian + 'I', data, off)
        off += 4
        label, size = '', None
        for i in range(ndim):
            off += _pad(off - 4, 4)
            (length,) = struct.unpack_from(endian + 'I', data, off)
            name = bytes(data[off + 4:off + 4 + length])
            if length < 1 or name[-1:] != b'\x00':
                raise WireError('malformed dimension label')
            off += 4 + length
            off += _pad(off - 4, 4)
            dim_size, _stride = struct.unpack_from(endian + 'II', data, off)
            off += 8
            if i == 0:
                label, size = name[:-1].decode('utf-8'), dim_size
        off += _pad(off - 4, 4)
        data_offset, count = struct.unpack_from(endian + 'II', data, off)
        off += 8
        off += _pad(off - 4, 8) if count else 0
        values = struct.unpack_from(f'{endian}{count}d', data, off)
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise WireError(f'malformed Float64MultiArray ({exc})') from None
    end = count if size is None else data_offset + size
    return label, values[data_offset:end]


def array_decoder():
    """A function equal to :func:`decode_array` (the same result, the same WireError) that
    keeps the bytes before the data of the last little-endian array it met: an array with the
    same prefix (label, size, stride, data offset 0, count: what :func:`encode_array` writes)
    and length is read in one ``unpack_from`` (a subscription's per-message path)."""
    last = [None, None, 0, '']             # prefix bytes, struct of the data, length, label

    def decode(data):
        prefix, fmt, length, label = last
        if prefix is not None and len(data) == length and data[:len(prefix)] == prefix:
            return label, fmt.unpack_from(data, len(prefix))
        label, values = result = decode_array(data)
        if data[:2] == b'\x00\x01':
            head = _array_prefix(label, len(values))
            if len(data) == len(head) + 8 * len(values) and data[:len(head)] == head:
                last[:] = head, _doubles('<', len(values)), len(data), label
        return result
    return decode


def encode_diagnostics(stamp_ns, frame, statuses):
    """diagnostic_msgs/DiagnosticArray bytes: a header (``stamp_ns``, ``frame``) and
    ``statuses``, each (level 0-255, name, message, hardware_id, [(key, value), ...])."""
    out = bytearray(_LE)

    def uint32(value):                    # aligned to 4 from the body's start
        out.extend(b'\x00' * _pad(len(out) - 4, 4) + struct.pack('<I', value))

    def text(value):
        raw = str(value).encode('utf-8') + b'\x00'
        uint32(len(raw))
        out.extend(raw)

    out.extend(struct.pack('<iI', *_stamp_parts(stamp_ns)))
    text(frame)
    uint32(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        out.append(level)
        text(name)
        text(message)
        text(hardware_id)
        uint32(len(values))
        for key, value in values:
            text(key)
            text(value)
    return bytes(out)


def encode_float64(value):
    """std_msgs/Float64 bytes."""
    return _LE + struct.pack('<d', float(value))


def _unpack_body(data, fmt, what):
    """The fields ``fmt`` after the CDR header of ``data``; WireError naming ``what``."""
    try:
        return struct.unpack_from(_endian(data) + fmt, data, 4)
    except struct.error as exc:
        raise WireError(f'malformed {what} ({exc})') from None


def decode_float64(data):
    return _unpack_body(data, 'd', 'Float64')[0]


def encode_clock(stamp_ns):
    """rosgraph_msgs/Clock bytes at ``stamp_ns``."""
    return _LE + struct.pack('<iI', *_stamp_parts(stamp_ns))


def decode_clock(data):
    sec, nanosec = _unpack_body(data, 'iI', 'Clock')
    return sec * _NS + nanosec


def encode_uint64(value):
    """std_msgs/UInt64 bytes."""
    return _LE + struct.pack('<Q', int(value))


def decode_uint64(data):
    return _unpack_body(data, 'Q', 'UInt64')[0]


#: The message types this module encodes and decodes.
TYPES = (PoseStamped, TwistStamped, AccelStamped, WrenchStamped, Float64MultiArray, Float64,
         Clock, UInt64)
