"""
`randvib ros param|node|topic`: what `ros2 param`, `ros2 node` and `ros2 topic list` do.

Each command runs a short-lived node of its own (`randvib_ros.node.client.client_node`);
every service client it creates has `client_qos()`. With no ROS daemon to ask, the graph is
read after it has stayed the same for `--spin-time` seconds: a fresh participant learns the
other nodes and their endpoints from discovery, within a fraction of a second on loopback
when the machine is idle, in seconds when it is loaded.
"""

from __future__ import annotations

import json
import os
import sys
import time

from randvib_interfaces.msg import ModelInfo
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.action.graph import (
    get_action_client_names_and_types_by_node,
    get_action_server_names_and_types_by_node,
)
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
import yaml

from randvib_ros.cli import EXIT_BAD_INPUT
from randvib_ros.core.errors import InputError
from randvib_ros.node.client import (
    ClientError,
    NodeUnavailable,
    client_node,
    describe_parameters,
    get_parameters,
    list_parameters,
    resolve_name,
    set_parameters,
)
from randvib_ros.node.server import latched_qos
from randvib_ros.node.tools import interrupted_status, interruptible, ros_failure

EVALUATE_TYPE = 'randvib_interfaces/srv/EvaluateComponent'
"""The service type that marks a randvib node on the graph."""

GRAPH_LIMIT_S = 10.0
"""Longest wait for the graph to stop changing [s], whatever `--spin-time`."""

TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: 'not set', ParameterType.PARAMETER_BOOL: 'boolean',
    ParameterType.PARAMETER_INTEGER: 'integer', ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string', ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}
"""`ros2 param describe`'s name of each parameter type."""

VALUE_LABELS = {
    ParameterType.PARAMETER_BOOL: 'Boolean value is:',
    ParameterType.PARAMETER_INTEGER: 'Integer value is:',
    ParameterType.PARAMETER_DOUBLE: 'Double value is:',
    ParameterType.PARAMETER_STRING: 'String value is:',
    ParameterType.PARAMETER_BYTE_ARRAY: 'Byte values are:',
    ParameterType.PARAMETER_BOOL_ARRAY: 'Boolean values are:',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'Integer values are:',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'Double values are:',
    ParameterType.PARAMETER_STRING_ARRAY: 'String values are:',
}
"""`ros2 param get`'s label of a value of each type."""

_SCALARS = {ParameterType.PARAMETER_BOOL: (bool,), ParameterType.PARAMETER_INTEGER: (int,),
            ParameterType.PARAMETER_DOUBLE: (int, float)}
_ARRAYS = {ParameterType.PARAMETER_BOOL_ARRAY: ParameterType.PARAMETER_BOOL,
           ParameterType.PARAMETER_INTEGER_ARRAY: ParameterType.PARAMETER_INTEGER,
           ParameterType.PARAMETER_DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE}


# --- parameters ------------------------------------------------------------------------------

def typed_value(text: str, descriptor: ParameterDescriptor):
    """
    The value `text` stands for, of the parameter's declared type (`ros2 param set` typing).

    The text is read as YAML, as `ros2 param set` reads it, then fitted to the type in
    `descriptor`: an integer for a double parameter becomes a float (`600` -> 600.0, which
    the node would refuse as an integer), and a number for a string parameter stays the text
    typed (`modes 3`). Raises `InputError` naming the parameter for a value of another type.
    """
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    kind, name = descriptor.type, descriptor.name
    if kind == ParameterType.PARAMETER_STRING:
        return value if isinstance(value, str) else text
    if kind in _SCALARS:
        return _scalar(value, kind, name, text)
    if kind in _ARRAYS and isinstance(value, list):
        return [_scalar(v, _ARRAYS[kind], name, text) for v in value]
    if kind == ParameterType.PARAMETER_STRING_ARRAY and isinstance(value, list):
        return [str(v) for v in value]
    raise InputError(f'{name} must be {_a(TYPE_NAMES.get(kind, str(kind)))}, got {text!r}')


def _scalar(value, kind: int, name: str, text: str):
    allowed = _SCALARS[kind]
    if isinstance(value, bool) != (kind == ParameterType.PARAMETER_BOOL) or not isinstance(
            value, allowed):
        raise InputError(f'{name} must be {_a(TYPE_NAMES[kind])}, got {text!r}')
    return float(value) if kind == ParameterType.PARAMETER_DOUBLE else value


def _a(noun: str) -> str:
    return f'{"an" if noun[0] in "aeiou" else "a"} {noun}'


def describe_text(descriptor: ParameterDescriptor, value=None) -> str:
    """One parameter as `ros2 param describe` prints it, and its value when given."""
    lines = [f'Parameter name: {descriptor.name}',
             f'  Type: {TYPE_NAMES.get(descriptor.type, descriptor.type)}']
    if descriptor.description:
        lines.append(f'  Description: {descriptor.description}')
    lines.append('  Constraints:')
    if descriptor.read_only:
        lines.append('    Read only: true')
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        lines += [f'    Min value: {ranges[0].from_value}', f'    Max value: {ranges[0].to_value}']
        if ranges[0].step:
            lines.append(f'    Step: {ranges[0].step}')
    if descriptor.additional_constraints:
        lines.append(f'    Additional constraints: {descriptor.additional_constraints}')
    if value is not None:
        lines.append(f'  Value: {_value_text(value)}')
    return '\n'.join(lines)


def descriptor_to_dict(descriptor: ParameterDescriptor) -> dict:
    """The JSON form of a descriptor: name, type, description, constraints, range."""
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    return {'name': descriptor.name, 'type': TYPE_NAMES.get(descriptor.type, descriptor.type),
            'description': descriptor.description,
            'additional_constraints': descriptor.additional_constraints,
            'read_only': descriptor.read_only,
            'range': None if not ranges else {'min': ranges[0].from_value,
                                              'max': ranges[0].to_value,
                                              'step': ranges[0].step}}


def _plain(value):
    """A parameter value as JSON takes it (arrays as lists)."""
    return value if value is None or isinstance(value, (bool, int, float, str)) else list(value)


def _value_text(value) -> str:
    """A value as `ros2 param get` prints it (Python's str; arrays as lists)."""
    return str(_plain(value))


def params_document(target: str, values: dict) -> str:
    """A params file (YAML) of `values` for the node `target`, for `--params-file`."""
    return yaml.safe_dump({target: {'ros__parameters': values}}, default_flow_style=False,
                          sort_keys=False)


def _known(node, executor, args, name: str) -> ParameterDescriptor:
    """The descriptor of the parameter `name` of `args.target`; `InputError` if undeclared."""
    found = describe_parameters(node, executor, args.target, [name], args.timeout)
    if name not in found:
        names = list_parameters(node, executor, args.target, args.timeout)
        raise InputError(f"parameter must be one of {args.target}'s ({', '.join(names)}), "
                         f'got {name!r}')
    return found[name]


def _with_client(args, command) -> int:
    """Run `command(node, executor)` in a tool node: exit 1 on ROS failures, 130/143 on stop."""
    try:
        with interruptible(), client_node('param') as (node, executor):
            return command(node, executor)
    except ClientError as exc:
        return ros_failure(exc)
    except KeyboardInterrupt as exc:
        return interrupted_status(exc)


def run_param_list(args) -> int:
    """`randvib ros param list`: every parameter described, with its value."""
    def command(node, executor) -> int:
        names = list_parameters(node, executor, args.target, args.timeout)
        descriptors = describe_parameters(node, executor, args.target, names, args.timeout)
        values = get_parameters(node, executor, args.target, names, args.timeout)
        if args.json:
            print(json.dumps([{**descriptor_to_dict(descriptors[n]), 'value': _plain(values[n])}
                              for n in names]))
        else:
            print('\n'.join(describe_text(descriptors[n], values[n]) for n in names))
        return 0

    return _with_client(args, command)


def run_param_get(args) -> int:
    """`randvib ros param get NAME`: 'Double value is: 0.05', or the value alone."""
    def command(node, executor) -> int:
        descriptor = _known(node, executor, args, args.name)
        value = get_parameters(node, executor, args.target, [args.name], args.timeout)[
            args.name]
        if args.json:
            print(json.dumps({'name': args.name, 'type': TYPE_NAMES[descriptor.type],
                              'value': _plain(value)}))
        elif value is None:
            print('Parameter not set.')
        elif args.hide_type:
            print(_value_text(value))
        else:
            print(f'{VALUE_LABELS[descriptor.type]} {_value_text(value)}')
        return 0

    return _with_client(args, command)


def run_param_set(args) -> int:
    """`randvib ros param set NAME VALUE`: exit 2 with the node's reason when it refuses."""
    def command(node, executor) -> int:
        value = typed_value(args.value, _known(node, executor, args, args.name))
        result = set_parameters(node, executor, args.target, {args.name: value},
                                args.timeout)[args.name]
        if not result.successful:
            print(f'randvib: error: {args.target} refused {args.name} = {value!r}: '
                  f'{result.reason}', file=sys.stderr)
            return EXIT_BAD_INPUT
        print('Set parameter successful')
        return 0

    return _with_client(args, command)


def run_param_dump(args) -> int:
    """`randvib ros param dump`: every parameter as a params file on stdout."""
    def command(node, executor) -> int:
        names = list_parameters(node, executor, args.target, args.timeout)
        values = get_parameters(node, executor, args.target, names, args.timeout)
        sys.stdout.write(params_document(resolve_name(args.target, ''),
                                         {n: _plain(values[n]) for n in names}))
        return 0

    return _with_client(args, command)


# --- the graph -------------------------------------------------------------------------------

def full_name(name: str, namespace: str) -> str:
    """'/ns/name' of a node's name and namespace."""
    return f'{namespace.rstrip("/")}/{name}'


def split_name(target: str) -> tuple[str, str]:
    """(name, namespace) of a fully qualified node name ('/ns/randvib' -> 'randvib', '/ns')."""
    namespace, _, name = ('/' + target.strip('/')).rpartition('/')
    return name, namespace or '/'


def settle(node, executor, spin_time_s: float) -> None:
    """
    Spin until the graph has not changed for `spin_time_s` [s] and every node is known whole.

    The graph is the nodes, topics and services; a node whose names arrived but none of its
    publishers (every ROS node has /rosout) is still being discovered. At most
    `GRAPH_LIMIT_S`.
    """
    def snapshot():
        return (sorted(node.get_node_names_and_namespaces()),
                sorted((n, tuple(t)) for n, t in node.get_topic_names_and_types()),
                sorted((n, tuple(t)) for n, t in node.get_service_names_and_types()))

    def whole(nodes) -> bool:
        return all(_by_node(node.get_publisher_names_and_types_by_node, name, namespace)
                   for name, namespace in nodes)

    start = changed = time.monotonic()
    last = snapshot()
    while time.monotonic() - start < GRAPH_LIMIT_S:
        executor.spin_once(timeout_sec=0.05)
        current = snapshot()
        if current != last:
            last, changed = current, time.monotonic()
        elif time.monotonic() - changed >= spin_time_s and whole(current[0]):
            return


def _by_node(query, name: str, namespace: str) -> list:
    """`query(name, namespace)`, or [] when the node left the graph in between."""
    try:
        return query(name, namespace)
    except _rclpy.NodeNameNonExistentError:
        return []


def randvib_nodes(node) -> list[str]:
    """Full names of the nodes on the graph that serve the randvib evaluate service, sorted."""
    found = []
    for name, namespace in node.get_node_names_and_namespaces():
        services = _by_node(node.get_service_names_and_types_by_node, name, namespace)
        if any(EVALUATE_TYPE in types for _, types in services):
            found.append(full_name(name, namespace))
    return sorted(found)


def model_infos(node, executor, targets: list[str], timeout_s: float) -> dict[str, ModelInfo]:
    """The latched ~/model_info of each node in `targets` that sends one within `timeout_s`."""
    got: dict[str, ModelInfo] = {}
    subscriptions = [node.create_subscription(
        ModelInfo, resolve_name(target, 'model_info'),
        lambda message, target=target: got.setdefault(target, message), latched_qos())
        for target in targets]
    deadline = time.monotonic() + timeout_s
    while len(got) < len(targets) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    for subscription in subscriptions:
        node.destroy_subscription(subscription)
    return got


def model_to_dict(info: ModelInfo | None) -> dict | None:
    """What `node list|info` show of a model: source, name, hash, modes, mass [kg]."""
    if info is None:
        return None
    return {'source': info.source, 'name': info.name, 'model_hash': info.model_hash,
            'mode_count': int(info.mode_count), 'total_mass_kg': float(info.total_mass)}


def _model_text(model: dict | None) -> str:
    if model is None:
        return 'no model_info received'
    return (f'{model["source"]} ({model["mode_count"]} modes, {model["total_mass_kg"]:.4g} kg, '
            f'sha256 {model["model_hash"][:16]}...)')


def run_node_list(args) -> int:
    """`randvib ros node list`: each randvib node's name, namespace, model and its hash."""
    try:
        with interruptible(), client_node('node') as (node, executor):
            settle(node, executor, args.spin_time)
            targets = randvib_nodes(node)
            infos = model_infos(node, executor, targets, args.timeout)
    except KeyboardInterrupt as exc:
        return interrupted_status(exc)
    rows = []
    for target in targets:
        name, namespace = split_name(target)
        rows.append({'full_name': target, 'name': name, 'namespace': namespace,
                     'model': model_to_dict(infos.get(target))})
    if args.json:
        print(json.dumps(rows))
        return 0
    if not rows:
        print('randvib: warning: no randvib node on the graph (ROS_DOMAIN_ID '
              f'{os.environ.get("ROS_DOMAIN_ID", "0")}, discovery range '
              f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")})', file=sys.stderr)
        return 0
    width = max(len(r['full_name']) for r in rows)
    for row in rows:
        print(f'{row["full_name"]:<{width}}  {_model_text(row["model"])}')
    return 0


ENDPOINT_KINDS = ('subscribers', 'publishers', 'service_servers', 'service_clients',
                  'action_servers', 'action_clients')
"""The sections of `node info`, in `ros2 node info`'s order."""


def node_endpoints(node, target: str, include_hidden: bool = False) -> dict[str, list]:
    """The topics, services and actions of the node `target`, each as [name, types]."""
    name, namespace = split_name(target)
    queries = {
        'subscribers': node.get_subscriber_names_and_types_by_node,
        'publishers': node.get_publisher_names_and_types_by_node,
        'service_servers': node.get_service_names_and_types_by_node,
        'service_clients': node.get_client_names_and_types_by_node,
        'action_servers': lambda n, ns: get_action_server_names_and_types_by_node(node, n, ns),
        'action_clients': lambda n, ns: get_action_client_names_and_types_by_node(node, n, ns),
    }
    return {kind: sorted([n, list(types)] for n, types in _by_node(query, name, namespace)
                         if include_hidden or not topic_or_service_is_hidden(n))
            for kind, query in queries.items()}


def run_node_info(args) -> int:
    """`randvib ros node info`: the node's model, parameters, topics, services and actions."""
    target = resolve_name(args.target, '')
    name, namespace = split_name(target)
    try:
        with interruptible(), client_node('node') as (node, executor):
            deadline = time.monotonic() + args.timeout
            while (name, namespace) not in node.get_node_names_and_namespaces():
                if time.monotonic() > deadline:
                    raise NodeUnavailable(f'node {target} not on the graph after '
                                          f'{args.timeout:g} s (is it running, on this '
                                          'ROS_DOMAIN_ID?)')
                executor.spin_once(timeout_sec=0.05)
            settle(node, executor, args.spin_time)
            endpoints = node_endpoints(node, target, args.include_hidden)
            names = list_parameters(node, executor, target, args.timeout)
            values = get_parameters(node, executor, target, names, args.timeout)
            serves = any(EVALUATE_TYPE in types for _, types in endpoints['service_servers'])
            info = model_infos(node, executor, [target], args.timeout).get(target) if (
                serves) else None
    except ClientError as exc:
        return ros_failure(exc)
    except KeyboardInterrupt as exc:
        return interrupted_status(exc)
    data = {'full_name': target, 'name': name, 'namespace': namespace,
            'model': model_to_dict(info),
            'parameters': {n: _plain(v) for n, v in values.items()}, **endpoints}
    if args.json:
        print(json.dumps(data))
        return 0
    model = _model_text(data['model']) if serves else 'none (not a randvib node)'
    lines = [target, f'  Model: {model}', '  Parameters:']
    lines += [f'    {n}: {_value_text(v)}' for n, v in values.items()]
    for kind in ENDPOINT_KINDS:
        lines.append(f'  {kind.replace("_", " ").title()}:')
        lines += [f'    {n}: {", ".join(types)}' for n, types in endpoints[kind]]
    print('\n'.join(lines))
    return 0


def run_topic_list(args) -> int:
    """`randvib ros topic list`: every topic on the graph with its types (ros2 topic list -t)."""
    try:
        with interruptible(), client_node('topic') as (node, executor):
            settle(node, executor, args.spin_time)
            topics = sorted((n, list(t)) for n, t in node.get_topic_names_and_types()
                            if args.include_hidden or not topic_or_service_is_hidden(n))
    except KeyboardInterrupt as exc:
        return interrupted_status(exc)
    if args.json:
        print(json.dumps([{'name': n, 'types': t} for n, t in topics]))
    else:
        for name, types in topics:
            print(f'{name} [{", ".join(types)}]')
    return 0
