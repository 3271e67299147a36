"""
`randvib bag record|replay`: what `ros2 bag record` and `ros2 bag play` do, for randvib logs.

`record` subscribes with `raw=True` (the CDR bytes as they arrive, what rosbag2 stores) to a
node's topics and writes the same layout as the node's own recording: `~/model_info`,
`~/sweep_results`, `~/evaluate_component/_service_event` and
`~/evaluate_assembly/_service_event` (published only while the
node's `service_introspection` parameter is 'contents'), plus a `randvib` metadata record
built from the node's parameters (asked once, at start) and its model info.

`replay` re-publishes a log's topics with their original timing (scaled by `--rate`), with
the QoS recorded for each (latched topics transient-local).
"""

from __future__ import annotations

import importlib
import sys
import time

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from randvib_ros import __version__
from randvib_ros.core.errors import EXIT_FAILED, InputError
from randvib_ros.node.client import (
    ClientError,
    client_node,
    get_parameters,
    interruptible,
    resolve_name,
)
from randvib_ros.recording.layout import (
    METADATA_NAME,
    SERVICE_EVENT_SUFFIX,
    is_transient_local,
    metadata_record,
)
from randvib_ros.recording.reader import open_log
from randvib_ros.recording.replay import replay
from randvib_ros.recording.schema import make_topic, message_definition
from randvib_ros.recording.writer import LogWriter, RecordingError

NODE_TOPICS = {
    'model_info': ('randvib_interfaces/msg/ModelInfo', True),
    'sweep_results': ('randvib_interfaces/msg/SweepResult', True),
    'evaluate_component' + SERVICE_EVENT_SUFFIX:
        ('randvib_interfaces/srv/EvaluateComponent_Event', False),
    'evaluate_assembly' + SERVICE_EVENT_SUFFIX:
        ('randvib_interfaces/srv/EvaluateAssembly_Event', False),
}
"""A randvib node's recorded topics (relative to the node): type, latched."""

TICK_S = 0.1
"""How often the recorder checks its flush budget [s]."""

ORDER_ACK_TIMEOUT_S = 1.0
"""Longest wait of `bag replay` for the subscribers' acknowledgement of a topic's last
message before it publishes on another topic [s] (a subscriber that is gone stalls no more)."""

PARAMETERS_TIMEOUT_S = 5.0
"""How long `record` waits for the node's parameter service at start [s]."""


def message_class(type_name: str):
    """The generated Python class of 'pkg/msg/Name' or 'pkg/srv/Name_Event|_Request|...'."""
    package, kind, name = type_name.strip('/').split('/')
    if kind == 'srv':
        for suffix, attribute in (('_Event', 'Event'), ('_Request', 'Request'),
                                  ('_Response', 'Response')):
            if name.endswith(suffix):
                service = getattr(importlib.import_module(f'{package}.srv'),
                                  name[:-len(suffix)])
                return getattr(service, attribute)
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise InputError(f'type must be an installed message type, got {type_name!r}') \
            from None


def as_installed(cls, value):
    """
    A message of the installed class `cls` from one decoded with the log's own definition.

    A log written before a field was added (a response field, say) holds messages of the
    older definition, whose bytes the installed type cannot deserialize: the fields both
    definitions have are copied by name, the others keep their defaults.
    """
    out = cls()
    for (name, kind), slot in zip(cls.get_fields_and_field_types().items(), cls.SLOT_TYPES):
        if not hasattr(value, name):
            continue
        logged = getattr(value, name)
        current = getattr(out, name)
        if hasattr(current, 'get_fields_and_field_types'):
            logged = as_installed(type(current), logged)
        elif '/' in kind:                                   # a sequence of messages
            element = message_class('/'.join([*slot.value_type.namespaces,
                                               slot.value_type.name]))
            logged = [as_installed(element, item) for item in logged]
        elif isinstance(logged, (bytes, bytearray)):
            logged = list(logged)
        setattr(out, name, logged)
    return out


def qos_for(transient_local: bool, depth: int) -> QoSProfile:
    """Reliable keep-last QoS, transient-local for latched topics."""
    return QoSProfile(
        depth=max(1, depth), history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
        else DurabilityPolicy.VOLATILE)


# --- record ------------------------------------------------------------------------------------

def _topic_plan(node, target: str, names: list[str]) -> list[tuple[str, str, bool]]:
    """(name, type, latched) per topic: known node topics, others from the graph."""
    plan = []
    graph = dict(node.get_topic_names_and_types())
    for name in names:
        full = name if name.startswith('/') else resolve_name(target, name)
        relative = full[len(target.rstrip('/')) + 1:] if full.startswith(target) else None
        if relative in NODE_TOPICS:
            type_name, latched = NODE_TOPICS[relative]
        elif full in graph:
            type_name = graph[full][0]
            offers = node.get_publishers_info_by_topic(full)
            latched = bool(offers) and all(
                o.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
        else:
            raise InputError(f'topic must be a randvib topic or on the graph now, got {full!r}')
        plan.append((full, type_name, latched))
    return plan


def _node_parameters(node, executor, target: str) -> dict | None:
    """The randvib parameters of the node `target` (None if it does not answer)."""
    from randvib_ros.messages.settings import PARAMETERS

    try:
        values = get_parameters(node, executor, target, [p.name for p in PARAMETERS],
                                PARAMETERS_TIMEOUT_S)
    except ClientError:
        return None
    return {spec.name: spec.default if values[spec.name] is None else values[spec.name]
            for spec in PARAMETERS}


def run_record(args) -> int:
    """`randvib bag record`: record a node's topics until Ctrl-C or --duration."""
    target = args.target.rstrip('/') or '/'
    names = args.topics or list(NODE_TOPICS)
    output = args.output or time.strftime('randvib_%Y_%m_%d-%H_%M_%S')
    try:
        with interruptible(), client_node('record') as (node, executor):
            plan = _topic_plan(node, target, names)
            parameters = _node_parameters(node, executor, target)
            if parameters is None:
                print(f'randvib: warning: no parameters from {target}: the log gets no '
                      'randvib metadata record', file=sys.stderr)
            topics = [make_topic(name, type_name, latched, 1 if latched else 256)
                      for name, type_name, latched in plan]
            writer = LogWriter(output, topics, max_bytes=args.max_bag_size,
                               max_duration_s=args.max_bag_duration, flush_mode=args.flush)
            counts = {name: 0 for name, _, _ in plan}
            state = {'metadata': False}

            def receiver(topic: str):
                def receive(data: bytes) -> None:
                    writer.write(topic, data, time.time_ns())
                    counts[topic] += 1
                    if (topic.endswith('/model_info') and parameters is not None
                            and not state['metadata']):
                        state['metadata'] = True
                        info = deserialize_message(data, message_class(
                            'randvib_interfaces/msg/ModelInfo'))
                        writer.add_metadata(METADATA_NAME, metadata_record(
                            __version__, target, info.source, info.model_hash, parameters,
                            time.time_ns()))
                return receive

            for (name, type_name, latched), topic in zip(plan, topics):
                node.create_subscription(message_class(type_name), name, receiver(name),
                                         qos_for(latched, topic.depth), raw=True)
            node.create_timer(TICK_S, writer.tick)
            print(f'recording {", ".join(n for n, _, _ in plan)} to {output} '
                  '(Ctrl-C to stop)', file=sys.stderr, flush=True)
            end = None if args.duration is None else time.monotonic() + args.duration
            try:
                while end is None or time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.1)
            except KeyboardInterrupt:
                pass
            finally:
                writer.close()
    except RecordingError as exc:
        print(f'randvib: error: {exc}', file=sys.stderr)
        return EXIT_FAILED
    for name, count in counts.items():
        print(f'{name}: {count} messages', file=sys.stderr)
    print(', '.join(str(p) for p in writer.files))
    return 0


# --- replay ------------------------------------------------------------------------------------

def run_replay(args) -> int:
    """`randvib bag replay LOG`: re-publish with the original timing, scaled by --rate."""
    reader = open_log(args.log)
    summaries = reader.summary()
    channels = {}
    for summary in summaries:
        for topic in summary.topics.values():
            channels.setdefault(topic.name, topic)
    wanted = args.topics or list(channels)
    missing = [t for t in wanted if t not in channels]
    if missing:
        raise InputError(f'topics must be in the log ({", ".join(channels)}), got '
                         f'{", ".join(missing)}')
    if not args.rate > 0:
        raise InputError(f'rate must be > 0, got {args.rate}')
    count = 0
    try:
        with interruptible(), client_node('replay') as (node, executor):
            publishers = {}
            for name in wanted:
                topic = channels[name]
                message_definition(topic.type_name)                # an installed type
                depth = 1
                for line in topic.offered_qos_profiles.splitlines():
                    key, _, value = line.strip().lstrip('- ').partition(':')
                    if key == 'depth' and value.strip().isdigit():
                        depth = int(value)
                publishers[name] = node.create_publisher(
                    message_class(topic.type_name), name,
                    qos_for(is_transient_local(topic.offered_qos_profiles), depth))
            if args.wait_for_subscribers:
                deadline = time.monotonic() + args.wait_for_subscribers
                while time.monotonic() < deadline and not all(
                        p.get_subscription_count() for p in publishers.values()):
                    executor.spin_once(timeout_sec=0.05)
            if args.delay:
                time.sleep(args.delay)

            installed = {}                       # schema id -> the log's definition is ours
            last_topic = []

            def publish(message) -> None:
                # DDS keeps each topic in order, not topics among themselves: a sample that
                # needs a repair (a subscriber still matching) would arrive after the next
                # topic's. Acknowledged before the topic changes, the log's order holds.
                if last_topic and last_topic[0] != message.topic:
                    publishers[last_topic[0]].wait_for_all_acked(
                        Duration(seconds=ORDER_ACK_TIMEOUT_S))
                last_topic[:] = [message.topic]
                key = (message.channel.id, message.schema.id if message.schema else None)
                if key not in installed:
                    installed[key] = message.schema is not None and (
                        message.schema.data.decode() == message_definition(message.type_name))
                if installed[key]:
                    publishers[message.topic].publish(message.data)
                else:
                    publishers[message.topic].publish(as_installed(
                        message_class(message.type_name), reader.decode(message)))

            count = replay(reader.messages(wanted), publish, rate=args.rate)
            for publisher in publishers.values():
                publisher.wait_for_all_acked(Duration(seconds=2.0))
    except KeyboardInterrupt:
        pass
    print(f'replayed {count} messages from {args.log}', file=sys.stderr)
    return 0
