"""~/evaluate_assembly across processes: the core's numbers, refusals, the log and its verify."""

import json
import signal
import subprocess

from mcap.reader import make_reader
import numpy as np
import pytest
from randvib_interfaces.srv import EvaluateAssembly
from rclpy.serialization import deserialize_message, serialize_message
from ros_support import Client, Process, child_env, node_command, ros_context
from terminal import randvib_command

from randvib_ros.commands.main import main as randvib
from randvib_ros.core.analysis import evaluate_assembly
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_psd_to_g2, accel_to_g
from randvib_ros.recording.reader import LogReader, decoder_factory
from randvib_ros.recording.schema import make_topic
from randvib_ros.recording.writer import LogWriter

TWO = dict(node_id=[8, 11], direction=['x', 'y'], hard_mounted_frequency=[145.0, 91.9],
           mass_ratio=[0.01, 0.0], component_mass=[0.0, 0.7], excitation_direction='x')
REFUSED = dict(node_id=[8, 7], direction=['x', 'x'], hard_mounted_frequency=[145.0],
               mass_ratio=[0.01, 0.01])
EVENTS = '/asm/randvib/evaluate_assembly/_service_event'
SWEEP = dict(node_id=8, direction='x', fc_hz=[100.0, 145.0, 200.0], mu=[0.001, 0.01],
             companion_node_id=[7], companion_direction=['x'], companion_fc_hz=[145.0],
             companion_mu=[0.01])


@pytest.fixture(scope='module')
def served(tmp_path_factory):
    folder = tmp_path_factory.mktemp('assembly')
    log = folder / 'run.mcap'
    process = Process(node_command('-r', '__ns:=/asm', '-p', f'log_path:={log}'),
                      folder / 'node.log')
    with ros_context() as context:
        client = Client(context, target='/asm/randvib')
        try:
            client.wait_ready()
            answers = [client.call_assembly(**fields) for fields in (TWO, REFUSED)]
            handle = client.send_goal(**SWEEP)
            sweep = client.wait(handle.get_result_async()).result
            tool = subprocess.run(randvib_command(
                'ros', 'call', '--target', '/asm/randvib', '--json', '--no-arrays',
                '--excitation', 'x', '--component', 'node=8,fc=145,mu=0.01',
                '--component', 'node=11,direction=y,fc=91.9,mass=0.7'),
                capture_output=True, text=True, env=child_env(), timeout=60)
        finally:
            client.close()
    assert process.stop(signal.SIGINT) == 0, process.output()
    return dict(log=log, answers=answers, sweep=sweep, tool=tool)


def test_service_gives_the_cores_numbers_component_by_component(served, truss, paper_psd):
    answer = served['answers'][0]
    assert answer.success, answer.message
    expected = evaluate_assembly(truss, paper_psd, [
        (PlacementSpec(8, 'x', excitation='x'), ComponentSpec(145.0, mu=0.01)),
        (PlacementSpec(11, 'y', excitation='x'), ComponentSpec(91.9, component_mass=0.7))])
    assert len(answer.components) == 2
    for got, load, alone in zip(answer.components, expected.components, expected.alone):
        assert got.sigma_g == accel_to_g(load.sigma)
        assert got.alone_sigma_g == accel_to_g(alone.sigma)
        assert got.interface_force_rms_n == load.interface_force_rms
        np.testing.assert_array_equal(got.component_psd, accel_psd_to_g2(load.component_psd))
    assert answer.components[1].component_mass_used == 0.7
    np.testing.assert_array_equal(answer.coupled_frequencies_hz,
                                  expected.coupled_frequencies_hz)
    assert list(answer.modes_used) == list(range(1, 25))


def test_ros_call_with_components_calls_the_assembly_service(served):
    tool = served['tool']
    assert tool.returncode == 0, tool.stderr
    data = json.loads(tool.stdout)
    expected = served['answers'][0]                 # the same components, through rclpy
    assert [c['sigma_g'] for c in data['components']] == [c.sigma_g
                                                          for c in expected.components]
    assert 'component_psd' not in data['components'][0] and 'frequency_hz' not in data


def test_refusal_names_the_field_rule_and_value(served):
    refused = served['answers'][1]
    assert not refused.success and not refused.components
    assert refused.message == ('hard_mounted_frequency must hold one value per component '
                               '(2, as node_id), got 1')


def test_sweep_goal_carries_companions_that_stay_attached(served, truss, paper_psd):
    from randvib_ros.core.sweep import sweep_component

    assert served['sweep'].success, served['sweep'].message
    result = served['sweep'].result
    expected = sweep_component(truss, paper_psd, PlacementSpec(8, 'x'), fc_hz=SWEEP['fc_hz'],
                               mu=SWEEP['mu'], companions=[
                                   (PlacementSpec(7, 'x'), ComponentSpec(145.0, mu=0.01))])
    np.testing.assert_array_equal(result.sigma_g, accel_to_g(expected.sigma).ravel())
    np.testing.assert_array_equal(result.envelope_sigma_g, accel_to_g(expected.envelope_sigma))
    assert list(result.companion_node_id) == [7] and list(result.companion_mu) == [0.01]


def test_the_log_holds_both_calls_and_decodes_with_its_own_schema(served):
    with open(served['log'], 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[decoder_factory()])
        events = [(schema.name, value) for schema, channel, _, value
                  in reader.iter_decoded_messages(topics=[EVENTS])]
    # Two calls through rclpy and one through `randvib ros call`.
    assert [name for name, _ in events] == ['randvib_interfaces/srv/EvaluateAssembly_Event'] * 6
    responses = [value.response[0] for _, value in events if value.response]
    assert [r.success for r in responses] == [True, False, True]
    assert responses[0].components[0].sigma_g == served['answers'][0].components[0].sigma_g


def test_verify_recomputes_the_assembly_calls_and_catches_a_change(served, tmp_path, capsys):
    assert randvib(['bag', 'verify', '--json', '--tolerance', '0', str(served['log'])]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['requests'] == 3 and report['sweeps'] == 1 and report['largest'] == 0
    assert 'components.sigma_g' in report['evaluate']
    tampered = tmp_path / 'tampered.mcap'
    source = LogReader(served['log'])
    topics = {t.name: t for f in source.summary() for t in f.topics.values()}
    with LogWriter(tampered, [make_topic(n, t.type_name) for n, t in topics.items()]) as out:
        for name, data in source.metadata():
            out.add_metadata(name, data)
        for message in source.messages():
            data = message.data
            if message.topic == EVENTS:
                event = deserialize_message(data, EvaluateAssembly.Event)
                if event.response and event.response[0].success:
                    event.response[0].components[1].alone_sigma_g *= 1.001
                    data = serialize_message(event)
            out.write(message.topic, data, message.log_time_ns)
    assert randvib(['bag', 'verify', '--json', str(tampered)]) == 1
    report = json.loads(capsys.readouterr().out)
    drift = report['evaluate']['components.alone_sigma_g']
    assert drift['largest'] == pytest.approx(0.001 / 1.001, rel=1e-6)
    assert drift['where'].startswith('EvaluateAssembly request 1')


def test_the_log_decodes_in_foxglove(served):
    from foxglove_support import foxglove_log

    topics = foxglove_log(served['log'])          # every value as rclpy deserialises it
    events = topics[EVENTS]
    assert len(events) == 6
    responses = [e['value']['response'][0] for e in events if e['value']['response']]
    assert [len(r['components']) for r in responses] == [2, 0, 2]
    sweep, = topics['/asm/randvib/sweep_results']
    assert list(sweep['value']['companion_node_id']) == [7]
