"""Every callback of the node, in-process, on real rclpy and Fast DDS (loopback)."""

import re
import shutil

from action_msgs.msg import GoalStatus
from conftest import OP2_FIXTURE
import pytest
from randvib_interfaces.action import Sweep
from randvib_interfaces.msg import ModelInfo, SweepResult
from randvib_interfaces.srv import EvaluateComponent
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.action import CancelResponse, GoalResponse
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from ros_support import LONG_SWEEP, Client, ros_context, spinning

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import InputError, RandvibError
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.io.fe_files import write_fe_model
from randvib_ros.io.modal_file import write_modal_file
from randvib_ros.io.models import DEFAULT_MODEL, cutoff_for_psd, load_fe_model, load_model
from randvib_ros.io.psd_files import resolve_psd
from randvib_ros.messages.convert import goal_to_sweep, response_from_load
from randvib_ros.node.server import RandvibNode

REQUEST = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.001)


@pytest.fixture(scope='module')
def data_root(tmp_path_factory):
    """The node's data_dir: the folder whose files may be named at run time."""
    return tmp_path_factory.mktemp('data')


@pytest.fixture
def data_folder(data_root, request):
    """A folder of this test's own inside the node's data_dir."""
    folder = data_root / request.node.name
    folder.mkdir()
    return folder


@pytest.fixture(scope='module')
def graph(data_root):
    """A server node spun on a multi-threaded executor and a client, in one context."""
    with ros_context() as context:
        node = RandvibNode(context=context, namespace='/inproc', parameter_overrides=[
            Parameter('data_dir', value=str(data_root))])
        with spinning(node):
            client = Client(context, target='/inproc/randvib')
            client.wait_ready()
            yield node, client
            client.close()
        node.destroy_node()


@pytest.fixture
def restore(graph):
    """Put the node's parameters back as they were after the test."""
    node, _ = graph
    before = node.settings.values()
    yield node
    node.set_parameters([Parameter(k, value=v) for k, v in before.items()])


def test_parameters_are_declared_with_descriptors(graph):
    node, _ = graph
    damping = node.describe_parameter('damping_ratio')
    assert '[-]' in damping.description
    assert damping.floating_point_range[0].from_value == 0.0
    assert damping.floating_point_range[0].to_value == 1.0
    assert '[g^2/Hz]' in node.describe_parameter('psd').description
    for name in ('model', 'psd', 'damping_ratio', 'modes', 'method'):
        assert node.describe_parameter(name).additional_constraints


def test_on_evaluate_directly(graph, truss, paper_psd):
    node, _ = graph
    response = node.on_evaluate(EvaluateComponent.Request(**REQUEST),
                                EvaluateComponent.Response())
    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                              ComponentSpec(fc_hz=144.4, mu=0.001))
    assert response == response_from_load(load)


def test_on_evaluate_refuses_with_the_reason(graph):
    node, _ = graph
    response = node.on_evaluate(EvaluateComponent.Request(**{**REQUEST, 'direction': 'q'}),
                                EvaluateComponent.Response())
    assert not response.success
    assert response.message == "direction must be one of 'x', 'y', 'z', got 'q'"


def test_service_round_trip(graph, truss, paper_psd):
    _, client = graph
    response = client.call(**{**REQUEST, 'modes': 'auto', 'method': 'paper'})
    load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x',
                                                              modes='auto', method='paper'),
                                                ComponentSpec(fc_hz=144.4, mu=0.001))
    assert response == response_from_load(load)
    assert 0 < len(response.modes_used) < 24              # the request's 'auto' applied


def test_parameter_change_takes_effect_for_later_requests(restore, graph, truss):
    node, client = graph
    results = node.set_parameters([Parameter('damping_ratio', value=0.02),
                                   Parameter('psd', value='gevs-qual')])
    assert all(r.successful for r in results)
    assert node.settings.damping_ratio == 0.02 and node.settings.psd_spec == 'gevs-qual'
    response = client.call(**REQUEST)
    load = evaluate_component(truss, resolve_psd('gevs-qual'),
                              PlacementSpec(node_id=8, direction='x', damping=0.02),
                                                               ComponentSpec(fc_hz=144.4,
                                                                             mu=0.001))
    assert response == response_from_load(load)


@pytest.mark.parametrize('name, value, reason', [
    ('damping_ratio', 0.0, 'damping_ratio must be a number in (0, 1), ends excluded, got 0.0'),
    ('damping_ratio', 1.5, 'out of range Min: 0.0, Max: 1.0'),   # the descriptor's range
    ('damping_ratio', 'high', 'Wrong parameter type'),           # the descriptor's type
    ('psd', 'bogus', 'psd must be a preset'),
    ('modes', '30', 'modes must be 1-based mode numbers from 1 to 24'),
    ('method', 'nastran', 'method must be one of modal, paper'),
    ('model', 'builtin:bracket', 'model must be one of builtin:paper_truss'),
    ('log_flush', 'sometimes', "log_flush must be one of chunk, message, fsync, got 'sometimes'"),
])
def test_bad_parameter_is_refused_with_a_reason(graph, name, value, reason):
    node, _ = graph
    before = node.settings
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert reason in result.reason
    assert node.settings is before
    assert node.get_parameter(name).value == before.values()[name]


def test_an_integer_set_for_a_double_or_text_parameter_takes_its_type(restore, graph):
    node, _ = graph
    results = node.set_parameters([Parameter('log_max_duration', value=600),
                                   Parameter('modes', value=3)])
    assert all(r.successful for r in results), results
    duration = node.get_parameter('log_max_duration')
    assert (duration.type_, duration.value) == (Parameter.Type.DOUBLE, 600.0)
    assert node.get_parameter('modes').value == '3'
    assert (node.settings.log_max_duration, node.settings.modes) == (600.0, '3')
    refused = node.set_parameters([Parameter('damping_ratio', value=2)])[0]   # 2.0 [-]
    assert not refused.successful and 'out of range' in refused.reason
    refused = node.set_parameters([Parameter('max_sweep_points', value=True)])[0]
    assert not refused.successful and 'Wrong parameter type' in refused.reason


def test_integers_given_at_start_up_for_double_or_text_parameters_are_accepted():
    context = Context()
    rclpy.init(args=['randvib_node', '--ros-args', '-p', 'log_max_duration:=600', '-p',
                     'modes:=3', '-p', 'damping_ratio:=0.02'],
               context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RandvibNode(context=context, namespace='/integers')
        try:
            duration = node.get_parameter('log_max_duration')
            assert (duration.type_, duration.value) == (Parameter.Type.DOUBLE, 600.0)
            descriptor = node.describe_parameter('log_max_duration')
            assert descriptor.type == ParameterType.PARAMETER_DOUBLE
            assert not descriptor.dynamic_typing and descriptor.floating_point_range
            assert node.get_parameter('modes').value == '3'
            assert node.settings.modes == '3' and node.settings.damping_ratio == 0.02
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.mark.parametrize('name, value, message', [
    ('damping_ratio', -0.5, r'damping_ratio must be a number in \(0, 1\), ends excluded, '
                            r'got -0\.5'),                        # the descriptor's range
    ('max_sweep_points', 'many', r"max_sweep_points must be an integer from 1 to 10000000, "
                                 r"got 'many'"),                  # the descriptor's type
    ('method', 'nastran', r"method must be one of modal, paper, receptance, got 'nastran'"),
])
def test_a_refused_start_up_value_raises_one_line_and_releases_the_node(name, value, message):
    with ros_context() as context:
        with pytest.raises(InputError, match=f'^{message}$'):
            RandvibNode(context=context, namespace='/refused',
                        parameter_overrides=[Parameter(name, value=value)])
        # The half-built node is released: the context's shutdown, which destroys the nodes it
        # still tracks, raised AttributeError on it before.
        context.try_shutdown()


def test_on_set_parameters_validates_the_combination(graph):
    node, _ = graph
    ok = node.on_set_parameters([Parameter('modes', value='1-9'), Parameter('method',
                                                                             value='paper')])
    assert ok.successful
    bad = node.on_set_parameters([Parameter('psd', value='5:0.01,2:0.01')])
    assert not bad.successful and bad.reason.startswith('psd')
    assert node.settings.modes == 'all'                 # validation alone changes nothing


def test_model_change_reloads_and_republishes(restore, graph, truss, data_folder):
    node, client = graph
    path = str(data_folder / 'truss.npz')
    write_modal_file(truss, path)
    assert node.set_parameters([Parameter('model', value=path)])[0].successful
    assert node.settings.model.source == path
    info = client.latest(ModelInfo, '/inproc/randvib/model_info')
    assert info.source == path and info.mode_count == 24
    response = client.call(**REQUEST)
    assert response.success and response.sigma_g > 0


@pytest.mark.parametrize('kind', ['nastran op2', 'fe matrices'])
def test_the_node_serves_real_structures(restore, graph, data_folder, kind):
    # The node takes a NASTRAN SOL 103 run or FE matrices through its model parameter and
    # answers as the core does on the same model (solved up to 1.5x the PSD's band).
    node, client = graph
    if kind == 'nastran op2':
        source = str(shutil.copy(OP2_FIXTURE, data_folder / 'rod.op2'))
        request = dict(node_id=7, direction='y', mass_ratio=0.05, hard_mounted_frequency=95.0)
    else:
        write_fe_model(load_fe_model(DEFAULT_MODEL), data_folder / 'fe', 'mtx')
        source, request = str(data_folder / 'fe'), REQUEST
    assert node.set_parameters([Parameter('model', value=source)])[0].successful
    model = load_model(source, default_cutoff_hz=cutoff_for_psd(node.settings.psd))
    response = client.call(**request)
    assert response.success, response.message
    core = evaluate_component(model, node.settings.psd,
                              PlacementSpec(request['node_id'], request['direction']),
                              ComponentSpec(fc_hz=request['hard_mounted_frequency'],
                                            mu=request['mass_ratio']))
    assert response.sigma_g == pytest.approx(core.sigma / 9.80665, rel=1e-12)
    info = client.latest(ModelInfo, '/inproc/randvib/model_info')
    assert info.source == source and info.mode_count == model.mode_count


def test_model_info_is_latched(graph, truss):
    _, client = graph
    info = client.latest(ModelInfo, '/inproc/randvib/model_info')
    assert info.total_mass == truss.total_mass
    assert list(info.frequencies_hz) == truss.frequencies_hz.tolist()


def test_goal_and_cancel_callbacks(graph):
    node, _ = graph
    assert node.sweeps.on_goal(Sweep.Goal()) == GoalResponse.ACCEPT
    assert node.sweeps.on_cancel(None) == CancelResponse.ACCEPT


def test_sweep_action_feedback_result_and_topic(graph, truss, paper_psd):
    node, client = graph
    feedback = []
    goal = dict(node_id=8, direction='x', fc_hz=[50.0, 100.0, 144.4, 200.0], mu=[0.001, 0.1])
    handle = client.send_goal(feedback, **goal)
    answer = client.wait(handle.get_result_async())
    assert answer.status == GoalStatus.STATUS_SUCCEEDED
    assert answer.result.success and answer.result.message == ''
    grid = goal_to_sweep(Sweep.Goal(**goal), node.settings).run(truss, paper_psd)
    assert list(answer.result.result.sigma_g) == (grid.sigma.ravel() / 9.80665).tolist()
    assert client.spin_until(lambda: feedback and feedback[-1].fraction_done == 1.0)
    assert [f.points_total for f in feedback] == [8] * len(feedback)
    done = [f.points_done for f in feedback]
    assert done == sorted(done) and done[0] >= 1
    published = client.latest(SweepResult, '/inproc/randvib/sweep_results')
    assert published == answer.result.result


@pytest.mark.parametrize('goal', [dict(node_id=8, direction='x', fc_hz=[], mu=[0.01]),
                                  dict(node_id=8, direction='x', fc_hz=[100.0], mu=[-0.1]),
                                  dict(node_id=1, direction='x', fc_hz=[100.0], mu=[0.01])])
def test_bad_goal_is_aborted_with_the_reason(graph, goal):
    node, client = graph
    with pytest.raises(RandvibError) as raised:
        goal_to_sweep(Sweep.Goal(**goal), node.settings).run(node.settings.model,
                                                             node.settings.psd)
    handle = client.send_goal(**goal)
    answer = client.wait(handle.get_result_async())
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert not answer.result.success
    assert answer.result.message == str(raised.value)


def test_cancel_stops_a_sweep_promptly(graph):
    _, client = graph
    feedback = []
    handle = client.send_goal(feedback, node_id=8, direction='x',
                              fc_hz=[float(f) for f in range(20, 2020)], mu=[0.01] * 500)
    assert client.spin_until(lambda: feedback)
    client.wait(handle.cancel_goal_async())
    answer = client.wait(handle.get_result_async())
    assert answer.status == GoalStatus.STATUS_CANCELED
    done, total = map(int, re.fullmatch(r'sweep cancelled after (\d+) of (\d+) points',
                                        answer.result.message).groups())
    assert not answer.result.success and done < total == 1_000_000    # stopped part-way


def test_goals_wait_their_turn(graph):
    _, client = graph
    first = client.send_goal(node_id=8, direction='x', fc_hz=[50.0, 100.0], mu=[0.01])
    second = client.send_goal(node_id=8, direction='y', fc_hz=[60.0], mu=[0.01, 0.02])
    answers = [client.wait(h.get_result_async()) for h in (first, second)]
    assert [a.status for a in answers] == [GoalStatus.STATUS_SUCCEEDED] * 2
    assert [a.result.result.direction for a in answers] == ['x', 'y']
    assert answers[0].result.result.stamp.sec * 10**9 + answers[0].result.result.stamp.nanosec \
        <= answers[1].result.result.stamp.sec * 10**9 + answers[1].result.result.stamp.nanosec


def test_cancel_of_a_waiting_goal(graph):
    _, client = graph
    running = client.send_goal(node_id=8, direction='x',
                               fc_hz=[float(f) for f in range(20, 2020)], mu=[0.01] * 500)
    waiting = client.send_goal(node_id=8, direction='x', fc_hz=[50.0], mu=[0.01])
    client.wait(waiting.cancel_goal_async())
    client.wait(running.cancel_goal_async())
    answers = [client.wait(h.get_result_async()) for h in (running, waiting)]
    assert [a.status for a in answers] == [GoalStatus.STATUS_CANCELED] * 2
    assert answers[1].result.message == 'sweep cancelled before it started'


def test_stopping_node_refuses_goals_and_stops_its_sweep(truss):
    with ros_context() as context:
        node = RandvibNode(context=context, namespace='/stopping')
        with spinning(node):
            client = Client(context, target='/stopping/randvib')
            client.wait_ready()
            feedback = []
            handle = client.send_goal(feedback, **LONG_SWEEP)
            assert client.spin_until(lambda: feedback)
            node.stop()
            answer = client.wait(handle.get_result_async())
            assert answer.status == GoalStatus.STATUS_ABORTED
            assert answer.result.message.endswith('the node is shutting down')
            assert node.sweeps.on_goal(Sweep.Goal()) == GoalResponse.REJECT
            client.close()
        node.destroy_node()


def test_invalid_start_parameters_raise(graph):
    node, _ = graph
    with pytest.raises(RandvibError, match='psd must be a preset'):
        RandvibNode(context=node.context, namespace='/bad',
                    parameter_overrides=[Parameter('psd', value='bogus')])
