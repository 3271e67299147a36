"""
Interface definitions from the ament index.

What `randvib ros interface show|list` prints and what the log schemas
(`randvib_ros.recording.schema`) are built from.

Reads the .msg/.srv/.action files that rosidl packages install under share/<package>/ and
list in the ament index (resource type `rosidl_interfaces`), as `ros2 interface` does. No
rclpy needed. AMENT_PREFIX_PATH defaults to this Python's prefix (the venv), which the PyPI
ROS wheels never set.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import sys

from randvib_ros.core.errors import InputError

PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
"""Field types that have no definition of their own."""

KINDS = ('msg', 'srv', 'action')


def ensure_ament_prefix() -> None:
    """Set AMENT_PREFIX_PATH to `sys.prefix` when it is unset (the PyPI wheels' venv)."""
    if not os.environ.get('AMENT_PREFIX_PATH'):
        os.environ['AMENT_PREFIX_PATH'] = sys.prefix


def interface_types(package: str = '') -> list[str]:
    """Installed interface types 'pkg/kind/Name', sorted; only `package`'s if given."""
    from ament_index_python import get_resource, get_resources

    ensure_ament_prefix()
    packages = sorted(get_resources('rosidl_interfaces'))
    if package:
        if package not in packages:
            raise InputError(f'package must be an installed interface package '
                             f'({", ".join(packages)}), got {package!r}')
        packages = [package]
    types = []
    for name in packages:
        content, _ = get_resource('rosidl_interfaces', name)
        for line in content.splitlines():
            stem, _, ext = line.strip().rpartition('.')
            if ext in KINDS:
                types.append(f'{name}/{stem}')
    return sorted(types)


def definition_path(type_name: str) -> Path:
    """The installed file of 'pkg/kind/Name' ('pkg/Name' means a message)."""
    from ament_index_python import PackageNotFoundError, get_package_share_directory

    ensure_ament_prefix()
    parts = type_name.strip().strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] not in KINDS or not all(parts):
        raise InputError(f"type must read 'package/msg|srv|action/Name', got {type_name!r}")
    package, kind, name = parts
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise InputError(f'type must be of an installed package, got {type_name!r} '
                         f'(no package {package!r} under {os.environ["AMENT_PREFIX_PATH"]})'
                         ) from None
    path = share / kind / f'{name}.{kind}'
    if not path.is_file():
        raise InputError(f'type must be an installed interface, got {type_name!r} '
                         f'(no {path})')
    return path


def show(type_name: str, expand: bool = True) -> str:
    """
    The definition text of a type.

    With `expand`, nested message types are indented below their fields (without their
    comments), as `ros2 interface show` prints them.
    """
    path = definition_path(type_name)
    text = path.read_text()
    if not expand:
        return text.rstrip('\n')
    package = type_name.strip('/').split('/')[0]
    lines = []
    for line in text.rstrip('\n').splitlines():
        lines.append(line)
        lines.extend('\t' + nested for nested in _nested(line, package, depth=0))
    return '\n'.join(lines)


def _nested(line: str, package: str, depth: int) -> list[str]:
    """The expanded definition of the field on `line`, if its type is a message."""
    field_type = _field_type(line)
    if field_type is None or depth > 10:
        return []
    nested_package, _, name = field_type.rpartition('/')
    nested_package = nested_package or package
    out = []
    for nested in definition_path(f'{nested_package}/msg/{name}').read_text().splitlines():
        body = nested.split('#', 1)[0].rstrip()
        if not body.strip():
            continue
        out.append(body)
        out.extend('\t' + deeper for deeper in _nested(body, nested_package, depth + 1))
    return out


def written_field_type(line: str) -> str | None:
    """
    The message type of a field line as the line writes it ('pkg/Name', 'pkg/msg/Name').

    Without its array or bound suffix; a bare `Header` is `std_msgs/Header`; None for a
    primitive field, a constant, a comment or the `---` line.
    """
    body = line.split('#', 1)[0].strip()
    if not body or body == '---':
        return None
    tokens = body.split()
    if len(tokens) < 2 or '=' in tokens[1]:   # not a field, or a constant
        return None
    base = re.sub(r'\[[^\]]*\]$', '', tokens[0])
    base = re.sub(r'<=\d+$', '', base)
    if base in PRIMITIVE_TYPES:
        return None
    return 'std_msgs/Header' if base == 'Header' else base


def _field_type(line: str) -> str | None:
    """The message type of a field line as 'pkg/Name' (or 'Name'); None otherwise."""
    written = written_field_type(line)
    return None if written is None else written.replace('/msg/', '/')

