"""
Names and conventions of a randvib MCAP log (rosbag2's layout).

Topics: the node's `~/model_info` and `~/sweep_results` (their own types), and the evaluate
service's requests and responses on `<service>/_service_event` as
`randvib_interfaces/srv/EvaluateComponent_Event` messages: one `REQUEST_RECEIVED` event
with the request and one `RESPONSE_SENT` event with the response per call, paired by
`info.sequence_number` (and `info.client_gid`), each stamped with its time. This is the
message rclpy's service introspection publishes and `ros2 bag record --services` stores.
"""

from __future__ import annotations

from dataclasses import dataclass
import json

PROFILE = 'ros2'
"""MCAP profile of every file."""

SCHEMA_ENCODING = 'ros2msg'
"""Schema encoding: the .msg text with nested definitions (rosbag2's `ros2msg`)."""

MESSAGE_ENCODING = 'cdr'
"""Message encoding: the CDR bytes the ROS middleware sends."""

DEFINITION_DELIMITER = '=' * 80
"""Line that precedes each nested definition in a `ros2msg` schema, then `MSG: <type>`."""

SERVICE_EVENT_SUFFIX = '/_service_event'
"""A service's event topic is its name plus this suffix (rcl's service introspection)."""

REQUEST_SENT, REQUEST_RECEIVED, RESPONSE_SENT, RESPONSE_RECEIVED = 0, 1, 2, 3
"""`service_msgs/msg/ServiceEventInfo.event_type` values."""

METADATA_NAME = 'randvib'
"""Name of the metadata records the node writes (package, model, parameters in force)."""

LOG_SUFFIX = '.mcap'

FLUSH_MODES = ('chunk', 'message', 'fsync')
"""When logged messages reach the OS: a chunk (1 MiB or 1 s) at a time, each message's chunk
at once, or that and forced to the storage device (`randvib_ros.recording.writer`)."""

_UNSPECIFIED = {'sec': 0, 'nsec': 0}


@dataclass(frozen=True)
class Topic:
    """
    One channel of a log.

    Attributes
    ----------
    name : str
        Fully qualified ROS topic name, e.g. '/randvib/model_info'.
    type_name : str
        ROS type, e.g. 'randvib_interfaces/msg/ModelInfo' (the MCAP schema name).
    definition : str
        Full `ros2msg` text of the type (the MCAP schema data).
    transient_local : bool
        Latched topic: its last message is repeated at the start of each split file.
    depth : int
        History depth offered [messages].
    type_hash : str
        RIHS01 type hash ('' when unknown), stored as the channel's `topic_type_hash`.

    """

    name: str
    type_name: str
    definition: str
    transient_local: bool = False
    depth: int = 10
    type_hash: str = ''

    def channel_metadata(self) -> dict[str, str]:
        """The channel's metadata as rosbag2 writes it."""
        return {'offered_qos_profiles': offered_qos_profiles(self.transient_local, self.depth),
                'topic_type_hash': self.type_hash}


def offered_qos_profiles(transient_local: bool, depth: int) -> str:
    """
    The `offered_qos_profiles` YAML of one reliable keep-last publisher.

    Written as rosbag2 metadata version 8 reads it (policies as rmw enum integers: history
    keep_last = 1, reliability reliable = 1, durability transient_local = 1 or volatile = 2,
    liveliness automatic = 1; durations unspecified), which is how rosbag2 interprets a file
    without its own 'rosbag2' metadata record.
    """
    profile = {
        'history': 1, 'depth': int(depth), 'reliability': 1,
        'durability': 1 if transient_local else 2,
        'deadline': _UNSPECIFIED, 'lifespan': _UNSPECIFIED, 'liveliness': 1,
        'liveliness_lease_duration': _UNSPECIFIED, 'avoid_ros_namespace_conventions': False,
    }
    lines = []
    for key, value in profile.items():
        prefix = '- ' if not lines else '  '
        if isinstance(value, dict):
            lines.append(f'{prefix}{key}:')
            lines.extend(f'    {k}: {v}' for k, v in value.items())
        else:
            text = str(value).lower() if isinstance(value, bool) else str(value)
            lines.append(f'{prefix}{key}: {text}')
    return '\n'.join(lines)


def is_transient_local(qos_yaml: str) -> bool:
    """Whether an `offered_qos_profiles` string (versions 8 or 9) offers transient-local."""
    for line in qos_yaml.splitlines():
        key, _, value = line.strip().lstrip('- ').partition(':')
        if key == 'durability':
            return value.strip() in ('1', 'transient_local')
    return False


def split_service_definition(text: str) -> tuple[str, str]:
    """The request and response halves of a .srv file's text (split at its `---` line)."""
    lines = text.splitlines(keepends=True)
    for index, line in enumerate(lines):
        if line.strip() == '---':
            return ''.join(lines[:index]), ''.join(lines[index + 1:])
    raise ValueError('a .srv definition must have a --- line between request and response')


def metadata_record(package_version: str, node_name: str, model_source: str,
                    model_hash: str, parameters: dict, since_ns: int) -> dict[str, str]:
    """
    The `randvib` metadata record: strings only, parameters as one JSON object.

    `since_ns` is the time [ns since the epoch] from which these parameters were in force.
    """
    return {'package': 'randvib_ros', 'package_version': package_version, 'node': node_name,
            'model_source': model_source, 'model_hash': model_hash,
            'parameters': json.dumps(parameters, sort_keys=True), 'since_ns': str(int(since_ns))}


def parse_metadata_record(data: dict[str, str]) -> dict:
    """A `randvib` metadata record back: parameters as a dict, `since_ns` as int."""
    out = dict(data)
    out['parameters'] = json.loads(data.get('parameters', '{}'))
    out['since_ns'] = int(data.get('since_ns', '0'))
    return out
