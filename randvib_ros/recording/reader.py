"""
Read randvib logs: cleanly closed files through their index, crashed ones by a linear scan.

A file closed cleanly has a summary and is read with `mcap`'s `SeekingReader` in log-time
order. A file without one (the writer was killed, or the disk filled) is scanned record by
record up to its last complete record: every message of every complete chunk comes back
(one chunk per message in the 'message' and 'fsync' flush modes), and so does every complete
message record outside chunks (as writers without chunking leave them); the unfinished tail
is ignored. Python's `make_reader(...).iter_messages()` alone raises on such a file (it
looks for the footer first); the MCAP CLI, Foxglove and rosbag2 fall back to a scan as this
module does.

Decoding uses `mcap-ros2-support`'s CDR decoder. Its bundled .msg parser (a copy of an old
rosidl_adapter) refuses type names ending in `_Event` and field types written
'pkg/msg/Name' or 'pkg/srv/Name_Request' (as rosbag2 writes a service event's fields), so
`decoder_factory()` hands it the service event schema under an alias name and every schema
with its types written 'pkg/Name'; the schema text in the file itself is rosbag2's.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import re
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from randvib_ros.core.errors import InputError, RandvibError
from randvib_ros.recording.layout import LOG_SUFFIX, METADATA_NAME, parse_metadata_record

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
"""The 8 bytes that open and close an MCAP file."""

_NUMBERED = re.compile(r'_(\d+)\.mcap$')


class LogError(RandvibError):
    """A log that cannot be read: no such file, not MCAP, or a corrupt complete record."""


_QUALIFIED_TYPE = re.compile(rb'^((?:MSG:[ \t]+)?[A-Za-z]\w*)/(?:msg|srv)/(?=\w)', re.MULTILINE)
"""'pkg/msg/' or 'pkg/srv/' opening a field line or a 'MSG: ' line of a ros2msg schema."""


class RosbagDecoderFactory(DecoderFactory):
    """
    `mcap_ros2.decoder.DecoderFactory` that also decodes service event types.

    A schema named 'pkg/srv/Name_Event' is parsed under the name 'pkg/srv/NameEvent', and
    types written 'pkg/msg/Name' or 'pkg/srv/Name' in a schema's text as 'pkg/Name'
    (mcap-ros2-support 0.6.0 rejects both); the decoded values are the same.
    """

    def decoder_for(self, message_encoding, schema):
        """The decoder of a channel's messages, or None if not CDR with a ros2msg schema."""
        if schema is not None:
            name = schema.name
            if name.endswith('_Event'):
                name = name[:-len('_Event')] + 'Event'
            schema = Schema(id=schema.id, name=name, encoding=schema.encoding,
                            data=_QUALIFIED_TYPE.sub(rb'\1/', schema.data))
        return super().decoder_for(message_encoding, schema)


def decoder_factory() -> RosbagDecoderFactory:
    """A decoder factory for `mcap.reader.make_reader(..., decoder_factories=[...])`."""
    return RosbagDecoderFactory()


@dataclass(frozen=True)
class LoggedMessage:
    """One message of a log: where, when [ns since the epoch], and its CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    schema: Schema | None
    channel: Channel


@dataclass
class TopicSummary:
    """A topic of a log: its type, message count and QoS string."""

    name: str
    type_name: str
    message_count: int = 0
    offered_qos_profiles: str = ''


@dataclass
class FileSummary:
    """
    One file of a log.

    `complete` is False for a file without summary (not closed cleanly); its counts come
    from the scan, and `recovered_bytes` is how much of it the scan could read [B].
    """

    path: Path
    size: int
    complete: bool
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    chunk_count: int = 0
    recovered_bytes: int = 0
    topics: dict[str, TopicSummary] = field(default_factory=dict)


def log_files(path: str | os.PathLike) -> list[Path]:
    """
    The files of a log, in order.

    `path` is a .mcap file, a folder of numbered .mcap files (rosbag2 layout), or the
    '.mcap' name a split log was given ('<stem>_<k>.mcap' files beside it).
    """
    path = Path(path)
    if path.is_file():
        return [path]
    if path.is_dir():
        candidates = list(path.glob(f'*{LOG_SUFFIX}'))
    elif path.suffix == LOG_SUFFIX:
        candidates = [p for p in path.parent.glob(f'{path.stem}_*{LOG_SUFFIX}')
                      if _NUMBERED.search(p.name)]
    else:
        candidates = []
    if not candidates:
        raise LogError(f'log must be an MCAP file or a folder of them, got {str(path)!r} '
                       '(nothing there)')

    def order(p: Path):
        match = _NUMBERED.search(p.name)
        return (int(match.group(1)) if match else -1, p.name)

    return sorted(candidates, key=order)


def has_summary(path: Path) -> bool:
    """Whether a file ends with a footer that points to a readable summary."""
    with open(path, 'rb') as handle:
        if handle.read(8) != MAGIC:
            raise LogError(f'log file must be MCAP, got {str(path)!r} (bad magic)')
        handle.seek(0, io.SEEK_END)
        if handle.tell() < 2 * len(MAGIC) + 29:
            return False
        handle.seek(-len(MAGIC), io.SEEK_END)
        if handle.read(len(MAGIC)) != MAGIC:
            return False
        handle.seek(0)
        try:
            return SeekingReader(handle).get_summary() is not None
        except (McapError, struct.error, ValueError):
            return False


class _Scan:
    """Linear scan of a file up to its last complete record (a crashed file)."""

    def __init__(self, path: Path):
        self.path = path
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: list[Metadata] = []
        self.chunk_count = 0
        self.recovered_bytes = 0

    def records(self) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Each message with its schema and channel, in file order."""
        with open(self.path, 'rb') as handle:
            size = os.fstat(handle.fileno()).st_size
            if handle.read(8) != MAGIC:
                raise LogError(f'log file must be MCAP, got {str(self.path)!r} (bad magic)')
            position = 8
            while True:
                head = handle.read(9)
                if len(head) < 9:
                    break
                opcode, length = struct.unpack('<BQ', head)
                if length > size - position - 9:
                    break                                  # the unfinished tail
                body = handle.read(length)
                position += 9 + length
                if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    self.recovered_bytes = position
                    break
                yield from self._record(opcode, body)
                self.recovered_bytes = position

    def _record(self, opcode: int, body: bytes):
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.CHUNK:
                self.chunk_count += 1
                records = breakup_chunk(Chunk.read(stream), validate_crc=True)
            elif opcode == Opcode.SCHEMA:
                records = [Schema.read(stream)]
            elif opcode == Opcode.CHANNEL:
                records = [Channel.read(stream)]
            elif opcode == Opcode.MESSAGE:
                records = [Message.read(stream, len(body))]
            elif opcode == Opcode.METADATA:
                self.metadata.append(Metadata.read(stream))
                records = []
            else:
                records = []
        except (McapError, struct.error, ValueError) as exc:
            raise LogError(f'log file {str(self.path)!r} has a corrupt record: {exc}') from exc
        for record in records:
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Message):
                channel = self.channels.get(record.channel_id)
                if channel is None:
                    raise LogError(f'log file {str(self.path)!r}: message on unknown channel '
                                   f'{record.channel_id}')
                yield self.schemas.get(channel.schema_id), channel, record


class LogReader:
    """
    Messages, metadata and a summary of a log (one file or a split series).

    Messages come file by file, each file in log-time order.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.files = log_files(path)
        self._complete = {p: has_summary(p) for p in self.files}
        self._factory = decoder_factory()

    @property
    def complete(self) -> bool:
        """Whether every file was closed cleanly (has its summary)."""
        return all(self._complete.values())

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[LoggedMessage]:
        """Every message (of `topics` only, if given)."""
        wanted = None if topics is None else set(topics)
        for path in self.files:
            for schema, channel, message in self._file_messages(path):
                if wanted is not None and channel.topic not in wanted:
                    continue
                yield LoggedMessage(
                    topic=channel.topic, type_name=schema.name if schema else '',
                    log_time_ns=message.log_time, publish_time_ns=message.publish_time,
                    sequence=message.sequence, data=message.data, schema=schema,
                    channel=channel)

    def decode(self, message: LoggedMessage):
        """The decoded message (attributes named as the .msg fields)."""
        decoder = self._factory.decoder_for(message.channel.message_encoding, message.schema)
        if decoder is None:
            raise LogError(f'topic {message.topic}: no CDR decoder for schema '
                           f'{message.type_name!r}')
        return decoder(message.data)

    def decoded(self, topics: Iterable[str] | None = None):
        """(LoggedMessage, decoded message) for every message (of `topics`, if given)."""
        for message in self.messages(topics):
            yield message, self.decode(message)

    def metadata(self, name: str | None = None) -> list[tuple[str, dict[str, str]]]:
        """Metadata records (name, data) of every file, in order (only `name`'s if given)."""
        out = []
        for path in self.files:
            for record in self._file_metadata(path):
                if name is None or record.name == name:
                    out.append((record.name, dict(record.metadata)))
        return out

    def run_metadata(self) -> list[dict]:
        """The `randvib` metadata records, parsed, in time order, without repeats."""
        seen, out = set(), []
        for _, data in self.metadata(METADATA_NAME):
            key = tuple(sorted(data.items()))
            if key not in seen:
                seen.add(key)
                out.append(parse_metadata_record(data))
        return sorted(out, key=lambda m: m['since_ns'])

    def summary(self) -> list[FileSummary]:
        """Per file: size, completeness, messages, time span, topics."""
        return [self._summarise(path) for path in self.files]

    # --- internals --------------------------------------------------------------------------

    def _file_messages(self, path: Path):
        if self._complete[path]:
            with open(path, 'rb') as handle:
                yield from SeekingReader(handle).iter_messages(log_time_order=True)
            return
        yield from sorted(_Scan(path).records(), key=lambda item: item[2].log_time)

    def _file_metadata(self, path: Path) -> list[Metadata]:
        if self._complete[path]:
            with open(path, 'rb') as handle:
                return list(SeekingReader(handle).iter_metadata())
        scan = _Scan(path)
        for _ in scan.records():
            pass
        return scan.metadata

    def _summarise(self, path: Path) -> FileSummary:
        size = path.stat().st_size
        if self._complete[path]:
            with open(path, 'rb') as handle:
                summary = SeekingReader(handle).get_summary()
            stats = summary.statistics
            out = FileSummary(path, size, True, stats.message_count,
                              stats.message_start_time if stats.message_count else None,
                              stats.message_end_time if stats.message_count else None,
                              stats.chunk_count, size)
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                out.topics[channel.topic] = TopicSummary(
                    channel.topic, schema.name if schema else '',
                    stats.channel_message_counts.get(channel_id, 0),
                    channel.metadata.get('offered_qos_profiles', ''))
            return out
        scan = _Scan(path)
        out = FileSummary(path, size, False)
        for schema, channel, message in scan.records():
            topic = out.topics.setdefault(channel.topic, TopicSummary(
                channel.topic, schema.name if schema else '', 0,
                channel.metadata.get('offered_qos_profiles', '')))
            topic.message_count += 1
            out.message_count += 1
            out.start_ns = message.log_time if out.start_ns is None else min(
                out.start_ns, message.log_time)
            out.end_ns = message.log_time if out.end_ns is None else max(
                out.end_ns, message.log_time)
        for channel in scan.channels.values():
            schema = scan.schemas.get(channel.schema_id)
            out.topics.setdefault(channel.topic, TopicSummary(
                channel.topic, schema.name if schema else '', 0,
                channel.metadata.get('offered_qos_profiles', '')))
        out.chunk_count = scan.chunk_count
        out.recovered_bytes = scan.recovered_bytes
        return out


def open_log(path: str) -> LogReader:
    """The log at `path`; `InputError` (exit 2) when there is none or it is not MCAP."""
    try:
        return LogReader(path)
    except LogError as exc:
        raise InputError(str(exc)) from None
