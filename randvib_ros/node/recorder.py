"""
The node's MCAP recording: full message definitions, topics, and a background log writer.

`NodeRecorder` takes the node's traffic from its callbacks (a non-blocking queue put) and,
on its own thread, serialises each message with `rclpy.serialization.serialize_message` (the CDR
bytes the middleware sends) and writes it with `randvib_ros.recording.writer.LogWriter`.
Each evaluate call becomes two `EvaluateComponent_Event` messages (REQUEST_RECEIVED with
the request, RESPONSE_SENT with the response) with the same `sequence_number`, the node's
count of calls since it started; rclpy hands a service callback no client identity, so
`client_gid` is all zeros.

A write fault (folder not writable, disk full) is logged once; recording then stops while
the node keeps serving, and the file written so far stays readable.
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import json
import queue
import threading
import time

from randvib_ros.node import interfaces
from randvib_ros.recording.layout import (
    DEFINITION_DELIMITER,
    METADATA_NAME,
    REQUEST_RECEIVED,
    RESPONSE_SENT,
    SERVICE_EVENT_SUFFIX,
    Topic,
    split_service_definition,
)
from randvib_ros.recording.writer import LogWriter, RecordingError

QUEUE_DEPTH = 4096
"""Messages the recorder holds before it drops new ones (it logs the first drop)."""

DEFER_S = 0.0005
"""The writer thread waits this long after a message arrives before it takes the GIL, so the
evaluate response goes out first [s]."""

def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ValueError(f"type must read 'package/kind/Name', got {type_name!r}")
    return parts[0], parts[1], parts[2]


def _dependencies(text: str, package: str) -> list[str]:
    """Message types 'pkg/msg/Name' that the fields of a definition use, in order."""
    out = []
    for line in text.splitlines():
        field_type = interfaces._field_type(line)
        if field_type is None:
            continue
        nested_package, _, name = field_type.rpartition('/')
        full = f'{nested_package or package}/msg/{name}'
        if full not in out:
            out.append(full)
    return out


def _section(type_name: str, text: str) -> str:
    return f'{DEFINITION_DELIMITER}\nMSG: {type_name}\n{text}'


def _with_nested(text: str, package: str, seen: set[str]) -> str:
    """`text` followed by each nested definition (depth first, each once), rosbag2 style."""
    out = text if text.endswith('\n') else text + '\n'
    for dependency in _dependencies(text, package):
        if dependency in seen:
            continue
        seen.add(dependency)
        nested = interfaces.definition_path(dependency).read_text()
        out += '\n' + _section(dependency, _with_nested(nested, dependency.split('/')[0],
                                                        seen))
    return out


def message_definition(type_name: str) -> str:
    """
    The full `ros2msg` definition of a message type, as rosbag2 stores it in MCAP.

    'pkg/msg/Name': the installed .msg text, then every nested type's text after a line of
    80 '=' and 'MSG: pkg/msg/Type'. 'pkg/srv/Name_Request' and '_Response': that half of
    the .srv file. 'pkg/srv/Name_Event': the service event message (ServiceEventInfo plus
    at most one request and one response), with all of those definitions nested.
    """
    package, kind, name = _split_type(type_name)
    if kind == 'msg':
        text = interfaces.definition_path(type_name).read_text()
        return _with_nested(text, package, {type_name})
    if kind != 'srv':
        raise ValueError(f'type must be a message or service type, got {type_name!r}')
    for suffix in ('_Request', '_Response', '_Event'):
        if name.endswith(suffix):
            service = name[:-len(suffix)]
            break
    else:
        raise ValueError(f'a service message type ends in _Request, _Response or _Event, '
                         f'got {type_name!r}')
    request, response = split_service_definition(
        interfaces.definition_path(f'{package}/srv/{service}').read_text())
    if suffix == '_Request':
        return _with_nested(request, package, {type_name})
    if suffix == '_Response':
        return _with_nested(response, package, {type_name})
    root = (f'service_msgs/ServiceEventInfo info\n'
            f'{package}/{service}_Request[<=1] request\n'
            f'{package}/{service}_Response[<=1] response\n')
    seen = {type_name, 'service_msgs/msg/ServiceEventInfo'}
    info = interfaces.definition_path('service_msgs/msg/ServiceEventInfo').read_text()
    text = root + '\n' + _section('service_msgs/msg/ServiceEventInfo',
                                  _with_nested(info, 'service_msgs', seen))
    for half, body in (('_Request', request), ('_Response', response)):
        seen.add(f'{package}/srv/{service}{half}')
        text += '\n' + _section(f'{package}/srv/{service}{half}',
                                _with_nested(body, package, seen))
    return text


def type_hash(type_name: str) -> str:
    """The RIHS01 hash rosidl generated for a type ('' if its .json file lacks it)."""
    package, kind, name = _split_type(type_name)
    base = name
    if kind == 'srv':
        for suffix in ('_Request', '_Response', '_Event'):
            if name.endswith(suffix):
                base = name[:-len(suffix)]
    path = interfaces.definition_path(f'{package}/{kind}/{base}').with_suffix('.json')
    if not path.is_file():
        return ''
    for entry in json.loads(path.read_text()).get('type_hashes', []):
        if entry.get('type_name') == f'{package}/{kind}/{name}':
            return entry.get('hash_string', '')
    return ''


def make_topic(name: str, type_name: str, transient_local: bool = False,
               depth: int = 10) -> Topic:
    """A log channel for a ROS topic of an installed type."""
    return Topic(name=name, type_name=type_name, definition=message_definition(type_name),
                 transient_local=transient_local, depth=depth, type_hash=type_hash(type_name))


def ros_type_name(message_class) -> str:
    """'pkg/msg/Name' (or 'pkg/srv/Name_Event') of a generated message class."""
    module = message_class.__module__.split('.')          # pkg.msg._name
    return f'{module[0]}/{module[1]}/{message_class.__name__}'


def service_event_topic(service_name: str) -> str:
    """The event topic of a service: '<service>/_service_event'."""
    return service_name.rstrip('/') + SERVICE_EVENT_SUFFIX


@dataclass(frozen=True)
class RecordingConfig:
    """Where and how the node records: log path and splitting limits [B], [s]."""

    path: str
    max_bytes: int = 0
    max_duration_s: float = 0.0


class NodeRecorder:
    """
    Record the node's messages to an MCAP log from a background thread.

    Parameters
    ----------
    report : callable
        `report(text)` logs a fault (the node's logger); called once per fault.
    srv_type : type
        The evaluate service type (its `.Event` is the logged event message).
    event_topic : str
        The service's event topic name.

    """

    def __init__(self, report, srv_type, event_topic: str):
        from service_msgs.msg import ServiceEventInfo

        self._report = report
        self._srv_type = srv_type
        self._event_info = ServiceEventInfo
        self.event_topic = event_topic
        self._sequence = itertools.count(1)
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.config: RecordingConfig | None = None
        self.files: list = []
        self.failed: str | None = None
        self._dropped = 0
        self._events = None

    @property
    def active(self) -> bool:
        """Whether messages are being recorded (a log is open and has not failed)."""
        return self._queue is not None and self.failed is None

    def start(self, config: RecordingConfig, topics: list[Topic], initial=(),
              metadata: dict | None = None) -> None:
        """
        Stop any current log, then record to `config.path`.

        `initial` holds (topic, message, time [ns]) written first (the latched model info);
        `metadata` is the first `randvib` metadata record.
        """
        self.stop()
        with self._lock:
            self.config = config
            self.failed = None
            self._dropped = 0
            self.files = []
            self._queue = queue.Queue(maxsize=QUEUE_DEPTH)
            for topic, message, stamp in initial:
                self._queue.put(('message', topic, message, stamp))
            if metadata is not None:
                self._queue.put(('metadata', metadata))
            self._thread = threading.Thread(
                target=self._run, args=(config, topics, self._queue), daemon=True,
                name='randvib_recorder')
            self._thread.start()

    def stop(self) -> None:
        """Close the current log (summary and index written) and wait for the thread."""
        with self._lock:
            thread, work = self._thread, self._queue
            self._thread = self._queue = None
        if thread is not None:
            work.put(('stop',))
            thread.join()

    def evaluation(self, request, response, received_ns: int, sent_ns: int) -> None:
        """Record one evaluate call (request received at, response sent at [ns])."""
        if self._queue is not None and self.failed is None:
            self._put(('evaluation', request, response, received_ns, sent_ns,
                       next(self._sequence)))

    def message(self, topic: str, message, stamp_ns: int | None = None) -> None:
        """Record a published message (at `stamp_ns`, default now [ns since the epoch])."""
        if self._queue is not None and self.failed is None:
            self._put(('message', topic, message,
                       time.time_ns() if stamp_ns is None else stamp_ns))

    def metadata(self, data: dict) -> None:
        """Record a `randvib` metadata record (parameters now in force)."""
        if self._queue is not None and self.failed is None:
            self._put(('metadata', data))

    # --- the writer thread ------------------------------------------------------------------

    def _put(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._dropped += 1
            if self._dropped == 1:
                self._report(f'recording to {self.config.path} cannot keep up: dropping '
                             f'messages (queue of {QUEUE_DEPTH} full)')
        except AttributeError:                      # stopped meanwhile
            pass

    def _run(self, config: RecordingConfig, topics: list[Topic], work: queue.Queue) -> None:
        from rclpy.serialization import serialize_message

        try:
            writer = LogWriter(config.path, topics, max_bytes=config.max_bytes,
                               max_duration_s=config.max_duration_s)
        except RecordingError as exc:
            self._fail(exc)
            writer = None
        while True:
            timeout = None if writer is None else writer.seconds_to_flush()
            try:
                item = work.get(timeout=timeout)
                time.sleep(DEFER_S)
            except queue.Empty:
                item = ('tick',)
            if item[0] == 'stop':
                break
            if writer is None:
                continue                              # failed: drain, never block callbacks
            try:
                if item[0] == 'tick':
                    writer.tick()
                elif item[0] == 'metadata':
                    writer.add_metadata(METADATA_NAME, item[1])
                elif item[0] == 'message':
                    _, topic, message, stamp = item
                    writer.write(topic, serialize_message(message), stamp)
                else:
                    self._write_evaluation(writer, serialize_message, *item[1:])
                self.files = writer.files
            except RecordingError as exc:
                self._fail(exc)
                self.files = writer.files
                writer = None
        if writer is not None:
            try:
                writer.close()
            except RecordingError as exc:
                self._fail(exc)
            self.files = writer.files

    def _write_evaluation(self, writer, serialize, request, response, received_ns: int,
                          sent_ns: int, sequence: int) -> None:
        if self._events is None:        # built once: constructing them costs ~30 us a call
            self._events = {kind: self._srv_type.Event(info=self._event_info(event_type=kind))
                            for kind in (REQUEST_RECEIVED, RESPONSE_SENT)}
        for kind, stamp in ((REQUEST_RECEIVED, received_ns), (RESPONSE_SENT, sent_ns)):
            event = self._events[kind]
            event.info.sequence_number = sequence
            event.info.stamp.sec, event.info.stamp.nanosec = divmod(stamp, 1_000_000_000)
            if kind == REQUEST_RECEIVED:
                event.request = [request]
            else:
                event.response = [response]
            data = serialize(event)
            event.request, event.response = [], []
            writer.write(self.event_topic, data, stamp, sequence=sequence)

    def _fail(self, exc: RecordingError) -> None:
        self.failed = str(exc)
        self._report(f'recording stopped, the node keeps serving: {exc}')
