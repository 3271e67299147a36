"""The node's MCAP logs open in Foxglove; logs written before that fix still read and verify.

Foxglove's own npm packages decode the logs under node (see foxglove_support.py); the node
runs in-process here, as a process in test_recording_node.py (with `randvib bag record`).
"""

import json
import struct
import sys

from foxglove_support import assert_node_log, foxglove_decode, foxglove_log
from mcap.reader import make_reader
import pytest
from randvib_interfaces.msg import ModelInfo, SweepResult
from randvib_interfaces.srv import EvaluateComponent
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_support import Client, Process, ros_context, spinning
from test_recording_files import OLD_LOG, assert_same
from test_recording_node import CALLS, SWEEP

from randvib_ros.commands.main import main as randvib
from randvib_ros.node.server import RandvibNode
from randvib_ros.recording.layout import REQUEST_RECEIVED, RESPONSE_SENT
from randvib_ros.recording.reader import LogReader, decoder_factory

OLD_EVENTS = '/old/randvib/evaluate_component/_service_event'
OLD_TOPICS = {'/old/randvib/model_info': ModelInfo, '/old/randvib/sweep_results': SweepResult,
              OLD_EVENTS: EvaluateComponent.Event}
DATA_END_SIZE = 1 + 8 + 4
"""Bytes of an MCAP DataEnd record (opcode, length, data section CRC) [B]."""


@pytest.fixture(scope='module')
def inprocess_log(tmp_path_factory):
    """A log of an in-process node: its model info, three calls (one refused) and a sweep."""
    log = tmp_path_factory.mktemp('foxglove') / 'run.mcap'
    with ros_context() as context:
        node = RandvibNode(context=context, namespace='/fox',
                           parameter_overrides=[Parameter('log_path', value=str(log))])
        try:
            with spinning(node):
                client = Client(context, target='/fox/randvib')
                try:
                    client.wait_ready()
                    info = client.latest(ModelInfo, '/fox/randvib/model_info')
                    calls = [(EvaluateComponent.Request(**fields), client.call(**fields))
                             for fields in CALLS]
                    handle = client.send_goal(**SWEEP)
                    sweep = client.wait(handle.get_result_async()).result.result
                finally:
                    client.close()
        finally:
            node.destroy_node()                       # closes the log: summary and index
    return dict(log=log, info=info, calls=calls, sweep=sweep)


def served(recorded):
    """(model info, calls, sweep result) that the node served, for `assert_node_log`."""
    return recorded['info'], recorded['calls'], recorded['sweep']


def test_node_log_decodes_in_foxglove(inprocess_log):
    topics = foxglove_log(inprocess_log['log'])
    assert_node_log(topics, 'fox', *served(inprocess_log))
    events = topics['/fox/randvib/evaluate_component/_service_event']
    kinds = [e['value']['info']['event_type'] for e in events]
    assert kinds == [REQUEST_RECEIVED, RESPONSE_SENT] * (len(events) // 2)
    sequence = [int(e['value']['info']['sequence_number']) for e in events]
    assert sequence[0::2] == sequence[1::2] == list(range(1, len(events) // 2 + 1))
    assert foxglove_decode(inprocess_log['log'])['indexed']


def test_crashed_node_log_decodes_in_foxglove(inprocess_log, tmp_path):
    """A log cut after its last chunk (no summary, no footer) is read whole by a scan."""
    data = inprocess_log['log'].read_bytes()
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)[0]
    crashed = tmp_path / 'crashed.mcap'
    crashed.write_bytes(data[:summary_start - DATA_END_SIZE])
    assert not LogReader(crashed).complete
    decoded = foxglove_decode(crashed)
    assert not decoded['indexed'] and decoded['returncode'] == 0, decoded['channels']
    assert len(decoded['messages']) == len(foxglove_decode(inprocess_log['log'])['messages'])
    assert_node_log(foxglove_log(crashed), 'fox', *served(inprocess_log))


def test_node_log_still_decodes_with_mcap_ros2_support(inprocess_log):
    with open(inprocess_log['log'], 'rb') as handle:
        decoded = {}
        for _, channel, _, value in make_reader(
                handle, decoder_factories=[decoder_factory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(value)
    (info,) = decoded['/fox/randvib/model_info']
    assert_same(info, inprocess_log['info'])
    (sweep,) = decoded['/fox/randvib/sweep_results']
    assert_same(sweep, inprocess_log['sweep'])
    events = decoded['/fox/randvib/evaluate_component/_service_event']
    for (request, response), (asked, answered) in zip(inprocess_log['calls'],
                                                       zip(events[::2], events[1::2])):
        assert_same(asked.request[0], request)
        assert_same(answered.response[0], response)


def test_old_log_service_events_fail_in_foxglove():
    """What the old schema headers did: 'MSG: service_msgs/msg/...' for a 'service_msgs/...'."""
    decoded = foxglove_decode(OLD_LOG)
    assert decoded['returncode'] == 1
    channels = {c['topic']: c for c in decoded['channels']}
    assert channels[OLD_EVENTS]['errors'] == [
        "Expected 1 top level type definition for 'service_msgs/ServiceEventInfo' but found 0"]
    assert channels[OLD_EVENTS]['messageCount'] == 4 and channels[OLD_EVENTS]['decodedCount'] == 0
    for topic in ('/old/randvib/model_info', '/old/randvib/sweep_results'):
        assert channels[topic]['decodedCount'] == channels[topic]['messageCount'] == 1


def test_old_log_reads_verifies_and_exports(capsys, tmp_path):
    reader = LogReader(OLD_LOG)
    assert reader.complete
    events = [value for _, value in reader.decoded([OLD_EVENTS])]
    assert [e.info.event_type for e in events] == [REQUEST_RECEIVED, RESPONSE_SENT] * 2
    assert events[0].request[0].node_id == 8 and events[0].request[0].mass_ratio == 0.001
    assert events[1].response[0].success and events[1].response[0].sigma_g > 0
    assert not events[3].response[0].success
    assert randvib(['bag', 'info', str(OLD_LOG)]) == 0
    out = capsys.readouterr().out
    assert 'Request Count: 2 | Response Count: 2' in out and 'Messages:          6' in out
    assert randvib(['bag', 'verify', str(OLD_LOG), '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['ok'] and report['unpaired_events'] == 0
    assert report['requests'] == 2 and report['sweeps'] == 1
    assert randvib(['bag', 'export', str(OLD_LOG), '-o', str(tmp_path / 'sweeps.json')]) == 0
    (sweep,) = json.loads((tmp_path / 'sweeps.json').read_text())
    (logged,) = [value for _, value in reader.decoded(['/old/randvib/sweep_results'])]
    assert sweep['fc_hz'] == list(logged.fc_hz) and sweep['mu'] == list(logged.mu)
    assert sweep['envelope_sigma_g'] == list(logged.envelope_sigma_g)


def test_old_log_replays(tmp_path):
    reader = LogReader(OLD_LOG)
    logged = list(reader.decoded())
    got = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    with ros_context() as context:
        client = Client(context, target='/old/randvib', name='old_replay_listener')
        for topic, kind in OLD_TOPICS.items():
            client.node.create_subscription(kind, topic, lambda m, t=topic: got.append((t, m)),
                                            qos)
        replayer = Process([sys.executable, '-m', 'randvib_ros.commands', 'bag', 'replay',
                            str(OLD_LOG), '--rate', '100', '--wait-for-subscribers', '10'],
                           tmp_path / 'replay.log')
        try:
            assert client.spin_until(lambda: len(got) == len(logged) or
                                     replayer.popen.poll() not in (None, 0), timeout_s=30)
        finally:
            status = replayer.stop()
            client.close()
    assert status == 0, replayer.output()
    for topic in OLD_TOPICS:                     # in order on each topic
        received = [m for t, m in got if t == topic]
        values = [v for m, v in logged if m.topic == topic]
        assert len(received) == len(values) > 0, topic
        for message, value in zip(received, values):
            assert_same(value, message, older=True)    # fields added since are at defaults


def test_foxglove_packages_are_pinned_exactly():
    """The versions the README names are the ones installed, from the committed lock file."""
    from foxglove_support import FOXGLOVE, foxglove_script

    foxglove_script()
    lock = json.loads((FOXGLOVE / 'package-lock.json').read_text())['packages']
    wanted = {'@mcap/core': '2.2.2', '@foxglove/rosmsg': '5.0.5',
              '@foxglove/rosmsg2-serialization': '3.1.0', '@foxglove/wasm-zstd': '1.0.1'}
    assert lock['']['dependencies'] == wanted
    for name, version in wanted.items():
        assert lock[f'node_modules/{name}']['version'] == version
        installed = json.loads((FOXGLOVE / 'node_modules' / name / 'package.json').read_text())
        assert installed['version'] == version
