"""
The rosbag2 schema of a log channel.

The full `ros2msg` definition of a type and its RIHS01 hash, as rosbag2's MCAP storage writes
them, from the definitions in the ament index.

Used by the node's recorder and by `randvib bag record|replay`; no rclpy needed.
"""

from __future__ import annotations

import json

from randvib_ros.recording import interfaces
from randvib_ros.recording.layout import (
    DEFINITION_DELIMITER,
    SERVICE_EVENT_SUFFIX,
    Topic,
    split_service_definition,
)

SERVICE_MESSAGE_SUFFIXES = ('_Request', '_Response', '_Event')
"""The messages rosidl generates for a service 'pkg/srv/Name': 'Name' plus one of these."""


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ValueError(f"type must read 'package/kind/Name', got {type_name!r}")
    return parts[0], parts[1], parts[2]


def _split_service_message(type_name: str) -> tuple[str, str]:
    """('Name', '_Request') of 'pkg/srv/Name_Request' (likewise '_Response', '_Event')."""
    name = type_name.rpartition('/')[2]
    for suffix in SERVICE_MESSAGE_SUFFIXES:
        if name.endswith(suffix):
            return name[:-len(suffix)], suffix
    raise ValueError(f'a service message type ends in _Request, _Response or _Event, '
                     f'got {type_name!r}')


def _definition_text(type_name: str) -> str:
    """
    The definition of one type, without its nested types.

    A message: its installed .msg text. 'pkg/srv/Name_Request' and '_Response': that half of
    the .srv file. 'pkg/srv/Name_Event': the service event's three fields, as rosidl
    generates them and rosbag2 writes them.
    """
    package, kind, _ = _split_type(type_name)
    if kind == 'msg':
        return interfaces.definition_path(type_name).read_text()
    if kind != 'srv':
        raise ValueError(f'type must be a message or service type, got {type_name!r}')
    service, suffix = _split_service_message(type_name)
    if suffix == '_Event':
        return (f'service_msgs/msg/ServiceEventInfo info\n'
                f'{package}/srv/{service}_Request[<=1] request\n'
                f'{package}/srv/{service}_Response[<=1] response\n')
    request, response = split_service_definition(
        interfaces.definition_path(f'{package}/srv/{service}').read_text())
    return request if suffix == '_Request' else response


def _dependencies(text: str, package: str) -> list[str]:
    """
    The types that the fields of a definition use, named as the fields write them.

    A name without a package gets the definition's own ('pkg/Name'). Sorted, each once: the
    order of rosbag2's `LocalMessageDefinitionSource`.
    """
    out = set()
    for line in text.splitlines():
        field_type = interfaces.written_field_type(line)
        if field_type is not None:
            out.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(out)


def _section(type_name: str, text: str) -> str:
    return f'{DEFINITION_DELIMITER}\nMSG: {type_name}\n{text}'


def _with_nested(text: str, package: str, seen: set[str]) -> str:
    """`text` followed by each nested definition (depth first, each once), rosbag2 style."""
    out = text if text.endswith('\n') else text + '\n'
    for dependency in _dependencies(text, package):
        if dependency in seen:
            continue
        seen.add(dependency)
        out += '\n' + _section(dependency, _with_nested(
            _definition_text(dependency), dependency.split('/')[0], seen))
    return out


def message_definition(type_name: str) -> str:
    """
    The full `ros2msg` definition of a message type, as rosbag2 stores it in MCAP.

    The type's own definition (see `_definition_text`: a .msg file, half of a .srv file, or
    a service event's fields), then every nested type's after a line of 80 '=' and
    'MSG: <type>', the type named exactly as the field that uses it writes it
    ('builtin_interfaces/Time', 'service_msgs/msg/ServiceEventInfo'): readers such as
    Foxglove's match those names as written.
    """
    return _with_nested(_definition_text(type_name), _split_type(type_name)[0], {type_name})


def type_hash(type_name: str) -> str:
    """The RIHS01 hash rosidl generated for a type ('' if its .json file lacks it)."""
    package, kind, name = _split_type(type_name)
    base = name
    if kind == 'srv' and name.endswith(SERVICE_MESSAGE_SUFFIXES):
        base = _split_service_message(type_name)[0]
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
