"""The ``mcap`` library's Writer with a message path of one ``struct.pack`` per message.

In: what :meth:`mcap.writer.Writer.add_message` takes. Out: the same bytes in the same
stream (the statistics, the chunk's time range, its message index and the chunk rolled over
at ``chunk_size`` as the library keeps them). The library builds a ``Message`` dataclass and
makes ten small writes per message (13-20 µs each, hot) and two per entry of the chunk's
message index; :class:`FastWriter` makes one per message and per index. It
reaches the library's private state (``Writer.__chunk_builder`` and ``__statistics``); where a
version of the library does not have it, it uses the library's own ``add_message``
(:data:`FAST`). ``test/ros/test_bag.py`` holds both equal byte for byte.
"""

from itertools import accumulate, chain, repeat
from operator import add
import struct

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

#: Opcode, record length, channel id, sequence, log time, publish time (the MCAP spec's
#: Message record, before its data).
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
_HEAD_FIELDS = _MESSAGE_HEAD.size - 9          # the record length counts what follows it
#: Opcode, record length, channel id, length of the (log time, offset) entries in bytes.
_INDEX_HEAD = struct.Struct('<BQHI')


class _MessageIndex(MessageIndex):
    """A chunk's index of one channel, written in one pack (the library's: two per entry)."""

    def write(self, stream):
        flat = list(chain.from_iterable(self.records))
        stream.write(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 6 + 8 * len(flat), self.channel_id,
                                      8 * len(flat)))
        stream.write(struct.pack(f'<{len(flat)}Q', *flat))


class FastWriter(Writer):
    """:class:`mcap.writer.Writer`; :meth:`add_message` one pack and two writes (chunked)."""

    def start(self, *args, **kwargs):
        super().start(*args, **kwargs)
        chunk = getattr(self, '_Writer__chunk_builder', None)
        self._fast = (FAST and chunk is not None
                      and all(hasattr(self, f'_Writer__{n}') for n in ('statistics', 'chunk_size'))
                      and all(hasattr(chunk, n) for n in ('message_indices', 'num_messages'))
                      and hasattr(getattr(chunk, 'record_writer', None), '_buffer'))

    def add_message(self, channel_id, log_time, data, publish_time, sequence=0):
        if not getattr(self, '_fast', False):
            return super().add_message(channel_id=channel_id, log_time=log_time, data=data,
                                       publish_time=publish_time, sequence=sequence)
        stats = self._Writer__statistics                  # Writer.add_message's bookkeeping
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        if log_time > stats.message_end_time:
            stats.message_end_time = log_time
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk = self._Writer__chunk_builder               # ChunkBuilder.add_message's
        if chunk.num_messages == 0 or log_time < chunk.message_start_time:
            chunk.message_start_time = log_time
        if log_time > chunk.message_end_time:
            chunk.message_end_time = log_time
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = _MessageIndex(channel_id, [])
        buffer = chunk.record_writer._buffer
        offset = buffer.tell()
        index.records.append((log_time, offset))
        chunk.num_messages += 1
        buffer.write(_MESSAGE_HEAD.pack(Opcode.MESSAGE, _HEAD_FIELDS + len(data), channel_id,
                                        sequence, log_time, publish_time))
        buffer.write(data)
        if buffer.tell() > self._Writer__chunk_size:     # Writer.__maybe_finalize_chunk
            self._Writer__finalize_chunk()

    def add_messages(self, channel_id, logs, datas, publishes, sequence=0):
        """:meth:`add_message` of each log time, data bytes and publish time of the sequences
        ``logs``, ``datas``, ``publishes`` in order, their sequence numbers counting from
        ``sequence``: the same stream, byte for byte. A batch that fits in the open chunk is
        one write (the recorder's poll of one topic); one that would roll the chunk over goes
        message by message. Returns (earliest, latest) log time (None for no message)."""
        n = len(logs)
        if not n:
            return None
        first, last = min(logs), max(logs)
        chunk = getattr(self, '_Writer__chunk_builder', None)
        buffer = chunk.record_writer._buffer if getattr(self, '_fast', False) else None
        lengths = list(map(len, datas))
        if buffer is None or (buffer.tell() + n * _MESSAGE_HEAD.size + sum(lengths)
                              > self._Writer__chunk_size):
            for log_time, data, publish_time in zip(logs, datas, publishes):
                self.add_message(channel_id, log_time, data, publish_time, sequence)
                sequence += 1
            return first, last
        stats = self._Writer__statistics                  # Writer.add_message's bookkeeping
        if stats.message_count == 0 or first < stats.message_start_time:
            stats.message_start_time = first
        if last > stats.message_end_time:
            stats.message_end_time = last
        stats.channel_message_counts[channel_id] += n
        stats.message_count += n
        if chunk.num_messages == 0 or first < chunk.message_start_time:   # ChunkBuilder's
            chunk.message_start_time = first
        if last > chunk.message_end_time:
            chunk.message_end_time = last
        chunk.num_messages += n
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = _MessageIndex(channel_id, [])
        sizes = list(map(add, repeat(_MESSAGE_HEAD.size), lengths))
        index.records.extend(zip(logs, accumulate(sizes[:-1], initial=buffer.tell())))
        parts = [b''] * (2 * n)
        parts[0::2] = map(_MESSAGE_HEAD.pack, repeat(Opcode.MESSAGE, n),
                          map(add, repeat(_HEAD_FIELDS), lengths), repeat(channel_id),
                          range(sequence, sequence + n), logs, publishes)
        parts[1::2] = datas
        buffer.write(b''.join(parts))
        return first, last


#: Whether this version of the library has the private state :class:`FastWriter` keeps.
FAST = hasattr(Writer, '_Writer__finalize_chunk')
