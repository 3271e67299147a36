"""`randvib ros param set|dump` against node processes: typed values, refusals, a dump reloaded."""

import signal

import pytest
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from ros_support import Client, Process, node_command, ros_context
import yaml

from randvib_ros.commands.main import main
from randvib_ros.commands.ros_graph import describe_text, params_document, typed_value
from randvib_ros.core.errors import InputError


def run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def descriptor(kind, name='p'):
    return ParameterDescriptor(name=name, type=kind)


@pytest.mark.parametrize('kind, text, value', [
    (ParameterType.PARAMETER_DOUBLE, '600', 600.0),             # an int for a double
    (ParameterType.PARAMETER_DOUBLE, '2.5e-2', 0.025),
    (ParameterType.PARAMETER_INTEGER, '100000000', 100_000_000),
    (ParameterType.PARAMETER_STRING, 'gevs-qual', 'gevs-qual'),
    (ParameterType.PARAMETER_STRING, '3', '3'),                 # a number for a string
    (ParameterType.PARAMETER_STRING, '1-5,7', '1-5,7'),
    (ParameterType.PARAMETER_STRING, "''", ''),
    (ParameterType.PARAMETER_STRING, '', ''),
    (ParameterType.PARAMETER_STRING, 'off', 'off'),             # YAML's false, as typed
    (ParameterType.PARAMETER_STRING, 'builtin:paper_truss', 'builtin:paper_truss'),
    (ParameterType.PARAMETER_BOOL, 'true', True),
    (ParameterType.PARAMETER_DOUBLE_ARRAY, '[1, 2.5]', [1.0, 2.5]),
])
def test_values_are_typed_as_the_parameter(kind, text, value):
    got = typed_value(text, descriptor(kind))
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize('kind, text, match', [
    (ParameterType.PARAMETER_DOUBLE, 'abc', "p must be a double, got 'abc'"),
    (ParameterType.PARAMETER_DOUBLE, 'true', "p must be a double, got 'true'"),
    (ParameterType.PARAMETER_INTEGER, '1.5', "p must be an integer, got '1.5'"),
    (ParameterType.PARAMETER_BOOL, '1', "p must be a boolean, got '1'"),
    (ParameterType.PARAMETER_INTEGER_ARRAY, '3', "p must be an integer array, got '3'"),
])
def test_values_of_another_type_are_refused(kind, text, match):
    with pytest.raises(InputError, match=match):
        typed_value(text, descriptor(kind))


def test_describe_text_is_ros2_param_describe_with_the_value():
    d = ParameterDescriptor(name='zeta', type=ParameterType.PARAMETER_DOUBLE,
                            description='damping [-]', additional_constraints='in (0, 1)',
                            floating_point_range=[FloatingPointRange(from_value=0.0,
                                                                     to_value=1.0)])
    assert describe_text(d, 0.05) == ('Parameter name: zeta\n  Type: double\n'
                                      '  Description: damping [-]\n  Constraints:\n'
                                      '    Min value: 0.0\n    Max value: 1.0\n'
                                      '    Additional constraints: in (0, 1)\n  Value: 0.05')
    assert describe_text(descriptor(ParameterType.PARAMETER_STRING)) == (
        'Parameter name: p\n  Type: string\n  Constraints:')


def test_params_document_round_trips_through_yaml():
    values = {'modes': '3', 'service_introspection': 'off', 'log_max_duration': 600.0,
              'log_path': '', 'model': 'builtin:paper_truss', 'use_sim_time': False}
    text = params_document('/ns/randvib', values)
    assert yaml.safe_load(text) == {'/ns/randvib': {'ros__parameters': values}}
    assert "modes: '3'" in text and "service_introspection: 'off'" in text


def _start(tmp_path, name, *ros_args):
    process = Process(node_command('-r', '__ns:=/params', *ros_args), tmp_path / f'{name}.log')
    with ros_context() as context:
        client = Client(context, target='/params/randvib')
        try:
            client.wait_ready()
        finally:
            client.close()
    return process


def test_set_then_dump_then_a_node_started_from_the_dump(tmp_path, capsys):
    node = _start(tmp_path, 'first')
    try:
        target = ('--target', '/params/randvib')
        for name, text in (('log_max_duration', '600'), ('damping_ratio', '0.02'),
                           ('modes', '3'), ('psd', 'gevs-qual'), ('max_sweep_points', '5000')):
            assert run(capsys, 'ros', 'param', 'set', name, text, *target) == (
                0, 'Set parameter successful\n', '')
        assert run(capsys, 'ros', 'param', 'get', 'log_max_duration', *target) == (
            0, 'Double value is: 600.0\n', '')
        assert run(capsys, 'ros', 'param', 'get', 'modes', *target, '--json') == (
            0, '{"name": "modes", "type": "string", "value": "3"}\n', '')
        # Refused by the node (its reason, naming the field), by type, or unknown: exit 2.
        status, out, err = run(capsys, 'ros', 'param', 'set', 'modes', '99', *target)
        assert (status, out) == (2, '')
        assert err == ("randvib: error: /params/randvib refused modes = '99': modes must be "
                       "1-based mode numbers from 1 to 24 (builtin:paper_truss), got '99'\n")
        status, _, err = run(capsys, 'ros', 'param', 'set', 'damping_ratio', '2', *target)
        assert status == 2 and err.startswith(
            'randvib: error: /params/randvib refused damping_ratio = 2.0: ')
        assert run(capsys, 'ros', 'param', 'set', 'damping_ratio', 'high', *target) == (
            2, '', "randvib: error: damping_ratio must be a double, got 'high'\n")
        status, _, err = run(capsys, 'ros', 'param', 'set', 'zeta', '0.1', *target)
        assert status == 2 and err.endswith("got 'zeta'\n")
        assert run(capsys, 'ros', 'param', 'get', 'damping_ratio', *target, '--hide-type') == (
            0, '0.02\n', '')                              # the refused values changed nothing
        status, dumped, _ = run(capsys, 'ros', 'param', 'dump', *target)
        assert status == 0
    finally:
        assert node.stop(signal.SIGINT) == 0, node.output()
    values = yaml.safe_load(dumped)['/params/randvib']['ros__parameters']
    assert values['log_max_duration'] == 600.0 and values['modes'] == '3'
    assert values['psd'] == 'gevs-qual' and values['max_sweep_points'] == 5000
    params_file = tmp_path / 'params.yaml'
    params_file.write_text(dumped)
    again = _start(tmp_path, 'second', '--params-file', str(params_file))
    try:
        status, reloaded, _ = run(capsys, 'ros', 'param', 'dump', *target)
    finally:
        assert again.stop(signal.SIGINT) == 0, again.output()
    assert status == 0 and reloaded == dumped


def test_param_tools_without_the_node_exit_1(capsys):
    status, out, err = run(capsys, 'ros', 'param', 'set', 'psd', 'paper', '--target',
                           '/nobody/randvib', '--timeout', '0.3')
    assert (status, out) == (1, '')
    assert err == ('randvib: error: service /nobody/randvib/describe_parameters not available '
                   'after 0.3 s (is the node running, on this ROS_DOMAIN_ID?)\n')
