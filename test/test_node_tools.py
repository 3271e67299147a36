"""`randvib ros ...` against two namespaced nodes started by `randvib ros launch`."""

import io
import json
import signal
import sys
import time

from action_msgs.msg import GoalStatus, GoalStatusArray
import pytest
from ros_support import ROOT, Client, Process, ros_context
from ros_support import node_command as node_process_command
import yaml

from randvib_ros.cli import main
from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.sweep import sweep_component
from randvib_ros.core.units import accel_to_g
from randvib_ros.io.psd_files import resolve_psd
from randvib_ros.node.convert import message_to_dict, response_from_load
from randvib_ros.node.tools import ProgressBar

LAUNCH_FILE = ROOT / 'launch' / 'two_trusses.yaml'


@pytest.fixture(scope='module')
def launched(tmp_path_factory):
    """The example launch file's two nodes, /truss_a/randvib and /truss_b/randvib."""
    log = tmp_path_factory.mktemp('launch') / 'launch.log'
    launcher = Process([sys.executable, '-m', 'randvib_ros.cli', 'ros', 'launch',
                        str(LAUNCH_FILE)], log)
    with ros_context() as context:
        clients = {ns: Client(context, target=f'/{ns}/randvib') for ns in ('truss_a', 'truss_b')}
        try:
            for client in clients.values():
                client.wait_ready()
            yield launcher, clients
        finally:
            for client in clients.values():
                client.close()
    assert launcher.stop(signal.SIGINT) == 130, launcher.output()     # as after Ctrl-C
    output = launcher.output()
    for label in ('truss_a/randvib', 'truss_b/randvib'):
        assert f'[{label}] exited with code 0' in output, output
    assert 'Traceback' not in output


def run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_two_namespaced_nodes_with_their_own_parameters(launched, truss):
    _, clients = launched
    request = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.001)
    core = dict(node_id=8, direction='x', hard_mounted_frequency_hz=144.4, mass_ratio=0.001)
    a = clients['truss_a'].call(**request)
    b = clients['truss_b'].call(**request)
    assert a == response_from_load(evaluate_component(truss, resolve_psd('paper'), **core))
    assert b == response_from_load(evaluate_component(truss, resolve_psd('gevs-qual'),
                                                      modes='auto', **core))
    assert a.sigma_g != b.sigma_g


def test_call_prints_yaml_equal_to_the_core(launched, capsys, truss):
    status, out, err = run(capsys, 'ros', 'call', '--target', '/truss_a/randvib', '--node', '8',
                           '--direction', 'y', '--fc', '92', '--mass', '1.5', '--modes', '1-9')
    assert status == 0 and err == ''
    load = evaluate_component(truss, resolve_psd('paper'), node_id=8, direction='y',
                              hard_mounted_frequency_hz=92.0, component_mass=1.5,
                              modes='1-9')
    assert yaml.safe_load(out) == message_to_dict(response_from_load(load))


def test_call_json_without_arrays(launched, capsys):
    status, out, _ = run(capsys, 'ros', 'call', '--target', '/truss_b/randvib', '--node', '8',
                         '--fc', '144.4', '--mu', '0.01', '--json', '--no-arrays')
    data = json.loads(out)
    assert status == 0 and data['success'] is True and data['sigma_g'] > 0
    assert 'frequency_hz' not in data and 'interface_psd' not in data
    assert data['modes_used'] != list(range(1, 25))           # truss_b runs modes: auto


def test_call_refused_exits_2_with_the_reason(launched, capsys):
    status, out, err = run(capsys, 'ros', 'call', '--target', '/truss_a/randvib', '--node',
                           '99', '--fc', '144.4', '--mu', '0.01')
    assert status == 2
    assert out == ''                                  # no zeroed response beside the reason
    assert err == 'randvib: error: node_id must be a free node of the model (2-13), got 99\n'


def test_call_without_a_node_exits_1(capsys):
    status, _, err = run(capsys, 'ros', 'call', '--target', '/nobody/randvib', '--timeout',
                         '0.3', '--node', '8', '--fc', '100', '--mu', '0.01')
    assert status == 1
    assert err == ('randvib: error: service /nobody/randvib/evaluate_component not available '
                   'after 0.3 s\n')


def test_sweep_prints_the_result_and_progress(launched, capsys, truss, tmp_path):
    plot = tmp_path / 'sweep.png'
    status, out, err = run(capsys, 'ros', 'sweep', '--target', '/truss_a/randvib', '--node',
                           '8', '--fc', '40:400:7', '--mu', '0.001,0.1', '--json', '--plot',
                           str(plot))
    assert status == 0
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    data = json.loads(out)
    grid = sweep_component(truss, resolve_psd('paper'), fc_hz=data['fc_hz'], mu=[0.001, 0.1],
                           node_id=8, direction='x')
    assert data['sigma_g'] == accel_to_g(grid.sigma).ravel().tolist()
    assert data['envelope_fc_hz'] == grid.envelope_fc_hz.tolist()
    lines = err.splitlines()                      # not a terminal: plain lines
    assert lines[-1] == 'sweep: 100 % (14/14 points)'
    assert all(line.startswith('sweep: ') for line in lines)


def test_sweep_refused_exits_2(launched, capsys):
    status, out, err = run(capsys, 'ros', 'sweep', '--target', '/truss_a/randvib', '--node',
                           '1', '--fc', '100', '--mu', '0.01')
    assert status == 2 and out == ''
    assert err.splitlines()[-1] == ('randvib: error: node_id must be a free node of the model '
                                    '(2-13), got 1')


def test_sweep_bad_fc_exits_2(capsys):
    status, _, err = run(capsys, 'ros', 'sweep', '--node', '8', '--fc', '1:x:3', '--mu', '0.01')
    assert status == 2 and err.startswith("randvib: error: fc must be numbers 'a,b,c'")


def test_echo_gets_the_last_sweep_and_the_model(launched, capsys, truss):
    run(capsys, 'ros', 'sweep', '--target', '/truss_a/randvib', '--node', '5', '--fc',
        '50,150', '--mu', '0.01')
    status, out, _ = run(capsys, 'ros', 'echo', 'sweep_results', '--target', '/truss_a/randvib',
                         '--once', '--timeout', '10', '--json')
    assert status == 0
    result = json.loads(out)
    assert result['node_id'] == 5 and result['fc_hz'] == [50.0, 150.0]
    status, out, _ = run(capsys, 'ros', 'echo', '/truss_b/randvib/model_info', '--once',
                         '--timeout', '10')
    assert status == 0
    document, separator = out.rsplit('---', 1)
    assert separator.strip() == ''
    info = yaml.safe_load(document)
    assert info['source'] == 'builtin:paper_truss' and info['total_mass'] == truss.total_mass


def test_echo_times_out_and_refuses_unknown_topics(launched, capsys):
    status, out, err = run(capsys, 'ros', 'echo', 'sweep_results', '--target', '/nobody/randvib',
                           '--once', '--timeout', '0.5')
    assert status == 1 and out == ''
    assert err == 'randvib: error: no message on /nobody/randvib/sweep_results after 0.5 s\n'
    status, _, err = run(capsys, 'ros', 'echo', 'chatter')
    assert status == 2
    assert err == ("randvib: error: topic must end in sweep_results or model_info, got "
                   "'/randvib/chatter'\n")


@pytest.mark.parametrize('sig, status', [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_sweep_tool_cancels_on_ctrl_c_and_sigterm(launched, tmp_path, sig, status):
    _, clients = launched
    client = clients['truss_b']
    statuses = {}                                     # goal id -> statuses seen, in order

    def on_status(message):
        for entry in message.status_list:
            seen = statuses.setdefault(bytes(entry.goal_info.goal_id.uuid), [])
            if not seen or seen[-1] != entry.status:
                seen.append(entry.status)

    subscription = client.node.create_subscription(
        GoalStatusArray, '/truss_b/randvib/sweep/_action/status', on_status, 10)
    tool = Process([sys.executable, '-m', 'randvib_ros.cli', 'ros', 'sweep', '--target',
                    '/truss_b/randvib', '--node', '8', '--fc', '20:2000:2000', '--mu',
                    ','.join(['0.01'] * 500)], tmp_path / 'sweep.log')
    try:
        deadline = time.monotonic() + 30
        while 'sweep: ' not in tool.output() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert 'sweep: ' in tool.output(), tool.output()
        assert tool.stop(sig) == status
        assert tool.output().splitlines()[-1] == 'randvib: sweep cancelled'
        # The node itself ended the tool's goal (the one it was executing) as cancelled.
        def cancelled():
            running = [s for s in statuses.values() if GoalStatus.STATUS_EXECUTING in s]
            return len(running) == 1 and running[0][-1] == GoalStatus.STATUS_CANCELED
        assert client.spin_until(cancelled), statuses
    finally:
        client.node.destroy_subscription(subscription)
    response = client.call(node_id=8, direction='x', hard_mounted_frequency=100.0,
                           mass_ratio=0.01)
    assert response.success                             # the node kept serving


def test_progress_bar_on_a_terminal():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    stream = Terminal()
    bar = ProgressBar(stream)
    bar.update(5, 20)
    bar.update(20, 20)
    bar.close()
    frames = stream.getvalue().split('\r')[1:]
    assert frames[0] == f'sweep [{"#" * 10}{"." * 30}]  25.0 % 5/20'
    assert frames[1] == f'sweep [{"#" * 40}] 100.0 % 20/20\n'


def test_interface_show_and_list(capsys):
    status, out, _ = run(capsys, 'ros', 'interface', 'show',
                         'randvib_interfaces/srv/EvaluateComponent', '--no-expand')
    assert status == 0
    assert out == (ROOT / 'msg_defs' / 'srv' / 'EvaluateComponent.srv').read_text().rstrip() \
        + '\n'
    status, out, _ = run(capsys, 'ros', 'interface', 'show', 'randvib_interfaces/msg/SweepResult')
    assert 'builtin_interfaces/Time stamp\n\tint32 sec\n\tuint32 nanosec\n' in out
    status, out, _ = run(capsys, 'ros', 'interface', 'show', 'randvib_interfaces/action/Sweep')
    assert out.count('---') == 2 and '\tfloat64[] envelope_sigma_g' in out
    status, out, _ = run(capsys, 'ros', 'interface', 'list', 'randvib_interfaces')
    assert out.split() == ['randvib_interfaces/action/Sweep', 'randvib_interfaces/msg/ModelInfo',
                           'randvib_interfaces/msg/SweepResult',
                           'randvib_interfaces/srv/EvaluateComponent']
    status, _, err = run(capsys, 'ros', 'interface', 'show', 'randvib_interfaces/Nope')
    assert status == 2 and err.startswith('randvib: error: type must be an installed interface')


def test_sweep_tool_fails_when_the_node_goes_away(tmp_path):
    node = Process(node_process_command('-r', '__ns:=/leaving'), tmp_path / 'node.log')
    with ros_context() as context:
        client = Client(context, target='/leaving/randvib')
        client.wait_ready()
        client.close()
    tool = Process([sys.executable, '-m', 'randvib_ros.cli', 'ros', 'sweep', '--target',
                    '/leaving/randvib', '--node', '8', '--fc',
                    '20:2000:2000', '--mu', ','.join(['0.01'] * 500)], tmp_path / 'sweep.log')
    deadline = time.monotonic() + 30
    while 'sweep: ' not in tool.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert 'sweep: ' in tool.output(), tool.output()
    assert node.stop(signal.SIGINT) == 0, node.output()
    assert tool.popen.wait(timeout=20) == 1
    assert tool.output().splitlines()[-1] == ('randvib: error: action /leaving/randvib/sweep '
                                              'went away before the sweep ended')
    tool.stop()
