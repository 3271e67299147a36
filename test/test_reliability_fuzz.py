"""Generated bad input through ROS: the evaluate service and the sweep action never crash.

A hypothesis fuzzer (fixed seed, bounded size) sends requests mixing NaN, infinities,
negatives, zero, extreme magnitudes, empty, unknown, hostile and huge strings, out-of-range
node ids and oversized sweep grids, to a node in this process (its own executor thread) and to
a node process. Every answer is either ``success: true`` with finite numbers, or
``success: false`` with a one-line message whose subject (the words before ' must ') names
request fields. After the run the node still answers a known-good request with the core's
numbers, and the executor thread / the process is still alive.

The number of requests tried is reported as a `FuzzReport` warning (shown in the warnings
summary of a plain ``pytest -q`` run) and as the test's ``requests_tried`` property.
Set RANDVIB_FUZZ_SCALE (default 1) to multiply the number of examples.
"""

import math
import os
import threading
import warnings

from action_msgs.msg import GoalStatus
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
import pytest
from rclpy.parameter import Parameter
from ros_support import TIMEOUT_S, Client, Process, node_command, ros_context

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import RandvibWarning
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_to_g
from randvib_ros.node.server import RandvibNode, node_executor

SCALE = float(os.environ.get('RANDVIB_FUZZ_SCALE', '1'))
MAX_SWEEP_POINTS = 200
"""The fuzzed nodes' sweep limit: larger generated grids must be refused up front."""

GOOD = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.01)

REQUEST_FIELDS = ('component_mass', 'mass_ratio', 'hard_mounted_frequency', 'node_id',
                  'direction', 'excitation_direction', 'damping_ratio', 'modes', 'method')
GOAL_FIELDS = ('node_id', 'direction', 'excitation_direction', 'fc_hz', 'mu', 'damping_ratio',
               'modes', 'method', 'sweep', 'component_mass',
               # the core names f_c and mu by the quantities the goal's arrays hold:
               'hard_mounted_frequency', 'mass_ratio')


class FuzzReport(UserWarning):
    """How many generated requests a fuzz test sent (shown in pytest's warnings summary)."""


NASTY_FLOATS = [math.nan, -math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, -1e-300, 5e-324,
                1e-300, 1e-30, 1e-13, 1e-12, 1e-6, 0.999999, 1.0, 1.0000001, 1e6, 1e9, 1e30,
                1e300, 1.7976931348623157e308]
NASTY_STRINGS = ['', ' ', 'x', 'y', 'z', 'X', ' y ', 'w', 'xyz', 'xx', 'q', '1,1,0', '0,0,0',
                 'nan,1,0', 'inf,0,0', '1e308,1e308,1e308', '1,2', 'all', 'auto', 'ALL', '0',
                 '1-5', '5-1', '-3', '1-3000000000', '1-24,25', '99999999999999999999',
                 'modal', 'paper', 'receptance', 'Modal', 'direct', '../../etc/passwd',
                 '/etc/passwd', 'builtin:paper_truss', '__import__("os").system("id")',
                 '$(touch /tmp/pwned)', "'; DROP TABLE x; --", '%s%s%n', '{0.__class__}',
                 'a\x00b', 'x\ny', '\u2028', 'é', '🚀']
NODE_IDS = [8, 5, 13, 1, 0, -1, 2**31 - 1, -2**31, 99999]


def floats():
    return st.one_of(st.sampled_from(NASTY_FLOATS),
                     st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(min_value=1e-3, max_value=2000.0))


def fractions():
    return st.one_of(st.sampled_from(NASTY_FLOATS), st.floats(min_value=1e-5, max_value=1.0))


def strings():
    text = st.text(alphabet=st.characters(blacklist_categories=('Cs',)), max_size=12)
    return st.one_of(st.sampled_from(NASTY_STRINGS), text, st.just('x' * 100_000))


def valid_requests():
    """Requests the node answers: a component on a free DOF of the truss, in the domain."""
    component = st.one_of(
        st.tuples(st.floats(0.01, 7.0), st.just(0.0)),
        st.tuples(st.just(0.0), st.floats(1e-4, 0.5)))
    return st.builds(
        lambda masses, **fields: dict(fields, component_mass=masses[0], mass_ratio=masses[1]),
        component,
        hard_mounted_frequency=st.floats(10.0, 1500.0),
        node_id=st.integers(2, 13),
        direction=st.sampled_from(['x', 'y']),
        excitation_direction=st.sampled_from(['', 'x', 'y', 'xy', '1,1,0']),
        damping_ratio=st.one_of(st.just(0.0), st.floats(0.01, 0.2)),
        modes=st.sampled_from(['', 'all', 'auto', '1-9']),
        method=st.sampled_from(['', 'modal', 'paper', 'receptance']))


HOSTILE = {
    'component_mass': floats(), 'mass_ratio': fractions(), 'hard_mounted_frequency': floats(),
    'node_id': st.one_of(st.sampled_from(NODE_IDS), st.integers(-2**31, 2**31 - 1)),
    'direction': strings(), 'excitation_direction': strings(), 'damping_ratio': fractions(),
    'modes': strings(), 'method': strings(),
}


def corrupted(base, hostile):
    """`base` with 0 to 3 of its fields replaced by hostile values."""
    keys = st.lists(st.sampled_from(sorted(hostile)), max_size=3, unique=True)
    changes = keys.flatmap(lambda names: st.fixed_dictionaries(
        {name: hostile[name] for name in names}))
    return st.builds(lambda fields, bad: {**fields, **bad}, base, changes)


def requests():
    return corrupted(valid_requests(), HOSTILE)


def grid_axis(values):
    """A list of values, short or (sometimes) far beyond the sweep limit."""
    return st.one_of(st.lists(values, max_size=6),
                     st.integers(MAX_SWEEP_POINTS + 1, 5000).map(lambda n: [100.0] * n))


def goals():
    base = st.fixed_dictionaries({
        'node_id': st.integers(2, 13), 'direction': st.sampled_from(['x', 'y']),
        'excitation_direction': st.sampled_from(['', 'x', '1,1,0']),
        'fc_hz': st.lists(st.floats(10.0, 1500.0), min_size=1, max_size=8),
        'mu': st.lists(st.floats(1e-4, 0.5), min_size=1, max_size=5),
        'damping_ratio': st.one_of(st.just(0.0), st.floats(0.01, 0.2)),
        'modes': st.sampled_from(['', 'all', 'auto']),
        'method': st.sampled_from(['', 'modal', 'paper', 'receptance'])})
    hostile = {'node_id': HOSTILE['node_id'], 'direction': strings(),
               'excitation_direction': strings(), 'fc_hz': grid_axis(floats()),
               'mu': grid_axis(fractions()), 'damping_ratio': fractions(), 'modes': strings(),
               'method': strings()}
    return corrupted(base, hostile)


def subject(message: str) -> str:
    return message.split(' must ', 1)[0]


def check_refusal(message: str, fields) -> None:
    assert message, 'refused without a reason'
    assert len(message.splitlines()) == 1, message[:300]
    assert len(message) < 2000, message[:300]
    assert any(name in subject(message) for name in fields), message[:300]


def check_evaluate(response) -> str:
    if not response.success:
        check_refusal(response.message, REQUEST_FIELDS)
        return 'refused'
    numbers = [response.sigma_g, response.peak_g, response.miles_sigma_g, response.miles_ratio,
               response.interface_sigma_g, response.bare_sigma_g, response.component_mass_used,
               response.mass_ratio_used, *response.frequency_hz, *response.interface_psd,
               *response.component_psd, *response.coupled_frequencies_hz]
    assert all(math.isfinite(v) for v in numbers), response
    assert response.sigma_g > 0 and response.message == ''
    return 'answered'


def check_sweep(answer) -> str:
    result = answer.result
    if answer.status == GoalStatus.STATUS_SUCCEEDED:
        assert result.success
        grid = result.result
        numbers = [*grid.sigma_g, *grid.miles_sigma_g, *grid.envelope_sigma_g,
                   *grid.envelope_fc_hz, *grid.component_mass]
        assert len(grid.sigma_g) == len(grid.fc_hz) * len(grid.mu) <= MAX_SWEEP_POINTS
        assert all(math.isfinite(v) for v in numbers)
        return 'answered'
    assert answer.status == GoalStatus.STATUS_ABORTED, answer.status
    assert not result.success
    check_refusal(result.message, GOAL_FIELDS)
    return 'refused'


def fuzz(client, examples_evaluate: int, examples_sweep: int, alive) -> dict:
    """Run both fuzzers against `client`'s node; the counts of answers and refusals."""
    counts = {'evaluate answered': 0, 'evaluate refused': 0, 'sweep answered': 0,
              'sweep refused': 0}

    @seed(20261213)
    @settings(max_examples=examples_evaluate, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(requests())
    def evaluate_fuzz(fields):
        counts['evaluate ' + check_evaluate(client.call(**fields))] += 1
        assert alive()

    @seed(20261214)
    @settings(max_examples=examples_sweep, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(goals())
    def sweep_fuzz(fields):
        handle = client.send_goal(**fields)
        counts['sweep ' + check_sweep(client.wait(handle.get_result_async()))] += 1
        assert alive()

    evaluate_fuzz()
    sweep_fuzz()
    return counts


def check_still_serving(client, truss, paper_psd) -> None:
    response = client.call(**GOOD)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RandvibWarning)
        load = evaluate_component(truss, paper_psd, PlacementSpec(node_id=8, direction='x'),
                                  ComponentSpec(fc_hz=144.4, mu=0.01))
    assert response.success and response.sigma_g == pytest.approx(accel_to_g(load.sigma),
                                                                  rel=1e-12)


def report(record_property, where: str, counts: dict) -> None:
    tried = sum(counts.values())
    record_property('requests_tried', tried)
    warnings.warn(FuzzReport(f'fuzz ({where}): {tried} requests tried: ' + ', '.join(
        f'{v} {k}' for k, v in counts.items())), stacklevel=2)


@pytest.fixture(scope='module')
def context():
    with ros_context() as context:
        yield context


@pytest.mark.filterwarnings('ignore::randvib_ros.core.analysis.RandvibWarning')
def test_fuzz_in_process_node(context, truss, paper_psd, record_property):
    node = RandvibNode(context=context, namespace='/fuzz', parameter_overrides=[
        Parameter('max_sweep_points', value=MAX_SWEEP_POINTS)])
    executor = node_executor(node)
    crashed = []

    def spin():
        try:
            executor.spin()
        except Exception as exc:                  # what the test reports as the crash
            crashed.append(exc)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    client = Client(context, target='/fuzz/randvib', name='fuzz_client')
    try:
        client.wait_ready()
        counts = fuzz(client, int(2000 * SCALE), int(200 * SCALE),
                      alive=lambda: thread.is_alive() and not crashed)
        check_still_serving(client, truss, paper_psd)
        assert thread.is_alive() and not crashed, crashed
    finally:
        client.close()
        executor.shutdown()
        thread.join(timeout=TIMEOUT_S)
        node.destroy_node()
    assert counts['evaluate answered'] > 0 and counts['evaluate refused'] > 0, counts
    assert counts['sweep answered'] > 0 and counts['sweep refused'] > 0, counts
    report(record_property, 'in-process node', counts)


def test_fuzz_node_process(context, tmp_path, truss, paper_psd, record_property):
    process = Process(node_command('-r', '__ns:=/fuzzx', '-p',
                                   f'max_sweep_points:={MAX_SWEEP_POINTS}'),
                      tmp_path / 'node.log')
    client = Client(context, target='/fuzzx/randvib', name='fuzz_process_client')
    try:
        client.wait_ready()
        counts = fuzz(client, int(500 * SCALE), int(50 * SCALE),
                      alive=lambda: process.popen.poll() is None)
        check_still_serving(client, truss, paper_psd)
    finally:
        client.close()
        status = process.stop()
    assert status == 0, process.output()[-3000:]
    assert 'Traceback' not in process.output(), process.output()[-3000:]
    report(record_property, 'node process', counts)
