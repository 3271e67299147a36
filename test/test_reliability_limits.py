"""Resource limits and what a request can reach: refused up front, no files, no code.

- A sweep goal over `max_sweep_points` ends aborted at once with the limit in its message,
  before any work (no feedback), even when its arrays are megabytes.
- Nothing in a request makes the node open a path, run code or load a model: string fields
  holding paths, '../../etc/passwd', shell or Python code are refused as unknown values, and an
  audit hook in this process sees no open(), exec, subprocess or import event under the
  request's strings while the in-process node answers them.
- Parameter changes are validated: a bad `model` or `psd` change is refused with the reason,
  and the model in force keeps serving (same numbers, same model_info).
"""

import os
from pathlib import Path
import sys
import threading

from action_msgs.msg import GoalStatus
import pytest
from randvib_interfaces.msg import ModelInfo
from rclpy.parameter import Parameter
from ros_support import Client, ros_context, spinning

from randvib_ros.node.server import RandvibNode

GOOD = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.01)


@pytest.fixture(scope='module')
def data_root(tmp_path_factory):
    """The node's data_dir."""
    return tmp_path_factory.mktemp('data')


@pytest.fixture(scope='module')
def graph(data_root):
    with ros_context() as context:
        node = RandvibNode(context=context, namespace='/limits', parameter_overrides=[
            Parameter('data_dir', value=str(data_root))])
        with spinning(node):
            client = Client(context, target='/limits/randvib', name='limits_client')
            client.wait_ready()
            yield node, client
            client.close()
        node.destroy_node()


@pytest.mark.parametrize('n_fc, n_mu', [(2001, 500), (1_000_001, 1), (1, 2_000_000)])
def test_sweep_over_the_limit_is_refused_at_once(graph, n_fc, n_mu):
    node, client = graph
    limit = node.settings.max_sweep_points
    assert n_fc * n_mu > limit == 1_000_000
    feedback = []
    handle = client.send_goal(feedback, node_id=8, direction='x', fc_hz=[100.0] * n_fc,
                              mu=[0.01] * n_mu)
    answer = client.wait(handle.get_result_async())
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.message == (f'sweep must have at most {limit} points (fc_hz x mu), '
                                     f"got '{n_fc * n_mu} ({n_fc} x {n_mu})'")
    client.spin_for(0.2)
    assert feedback == []                         # refused before the first chunk


def test_sweep_limit_is_a_validated_parameter(graph):
    node, client = graph
    refused = node.set_parameters([Parameter('max_sweep_points', value=0)])[0]
    assert not refused.successful and 'max_sweep_points' in refused.reason
    try:
        assert node.set_parameters([Parameter('max_sweep_points', value=6)])[0].successful
        handle = client.send_goal(node_id=8, direction='x', fc_hz=[50.0, 100.0, 150.0, 200.0],
                                  mu=[0.01, 0.02])
        answer = client.wait(handle.get_result_async())
        assert answer.status == GoalStatus.STATUS_ABORTED
        assert 'at most 6 points' in answer.result.message
    finally:
        assert node.set_parameters([Parameter('max_sweep_points', value=1_000_000)])[0] \
            .successful


def test_sweep_over_the_memory_limit_is_refused_at_once(graph):
    node, client = graph
    refused = node.set_parameters([Parameter('max_sweep_memory', value=1000)])[0]
    assert not refused.successful and 'max_sweep_memory out of range' in refused.reason
    limit = 80 << 20                                       # 64 MiB of chunks + 16 MiB
    try:
        assert node.set_parameters([Parameter('max_sweep_memory', value=limit)])[0].successful
        n_fc, n_mu = 1000, 300                             # 300 000 points: 24 MB of grid
        feedback = []
        handle = client.send_goal(feedback, node_id=8, direction='x', fc_hz=[100.0] * n_fc,
                                  mu=[0.01] * n_mu)
        answer = client.wait(handle.get_result_async())
        assert answer.status == GoalStatus.STATUS_ABORTED
        need = (64 << 20) + 80 * n_fc * n_mu
        assert answer.result.message == (f'sweep must need at most {limit} B of memory '
                                         f"(max_sweep_memory), got '{need} B for "
                                         f"{n_fc * n_mu} points'")
        assert feedback == []
        # A grid within the limit runs.
        handle = client.send_goal(node_id=8, direction='x', fc_hz=[100.0, 150.0], mu=[0.01])
        assert client.wait(handle.get_result_async()).status == GoalStatus.STATUS_SUCCEEDED
    finally:
        assert node.set_parameters([Parameter('max_sweep_memory', value=1 << 30)])[0] \
            .successful


HOSTILE_STRINGS = [
    '{root}/probe.csv', '{root}/probe.npz', '{root}', '{root}/new_file', '../../etc/passwd',
    '/etc/passwd', 'file://{root}/probe.csv', '__import__("os").system("touch {root}/pwned")',
    'exec("open(\'{root}/pwned\', \'w\')")', '$(touch {root}/pwned)', '`touch {root}/pwned`',
    '; touch {root}/pwned', '| cat /etc/passwd', 'builtin:paper_truss', '{root}/model.json',
    '%(root)s', '{{0.__class__}}', '\x00{root}/probe.csv',
]
STRING_FIELDS = ('direction', 'excitation_direction', 'modes', 'method')


class Audit:
    """Events of this process's audit hook that touch paths or run code, while armed."""

    WATCHED = ('open', 'os.', 'shutil.', 'subprocess.Popen', 'exec', 'compile', 'import',
               'os.system', 'pty.spawn', 'ctypes.dlopen')

    def __init__(self, needles):
        self.needles = needles
        self.armed = threading.Event()
        self.events = []
        sys.addaudithook(self.hook)                 # cannot be removed: disarmed after use

    def hook(self, event, args):
        if not self.armed.is_set() or not event.startswith(self.WATCHED):
            return
        text = repr(args)
        if event in ('exec', 'compile') or any(n in text for n in self.needles):
            self.events.append((event, text[:200]))


def test_request_strings_reach_no_file_and_run_no_code(graph, tmp_path):
    node, client = graph
    root = tmp_path / 'bait'
    root.mkdir()
    for name in ('probe.csv', 'probe.npz', 'model.json'):
        (root / name).write_text('20,0.1\n2000,0.1\n')
    audit = Audit([str(root), 'etc/passwd', 'pwned'])
    audit.armed.set()                              # the hook sees what the node would do
    (root / 'probe.csv').read_text()
    exec(compile('1', 'control', 'eval'))
    audit.armed.clear()
    assert [e for e, _ in audit.events] == ['open', 'compile', 'exec'], audit.events
    audit.events.clear()
    before = {p: p.stat().st_atime_ns for p in root.iterdir()}
    os.utime(root / 'probe.csv', ns=(1, 1))       # an access would change atime from 1 ns
    values = [s.format(root=root) if '{root}' in s else s for s in HOSTILE_STRINGS]
    answers = []
    audit.armed.set()
    try:
        for field in STRING_FIELDS:
            for value in values:
                answers.append((field, value, client.call(**{**GOOD, field: value})))
        for value in values:
            handle = client.send_goal(node_id=8, direction='x', fc_hz=[100.0], mu=[0.01],
                                      modes=value)
            answers.append(('goal modes', value, client.wait(handle.get_result_async())
                            .result))
    finally:
        audit.armed.clear()
    for field, value, response in answers:
        if value.startswith('\x00') and field != 'direction':
            assert response.success                # the wire string ends at NUL: '' = default
            continue
        assert not response.success, (field, value)
        assert len(response.message.splitlines()) == 1
        name = field.split()[-1]
        assert response.message.startswith(f'{name} must'), (field, value, response.message)
    assert audit.events == []
    assert sorted(p.name for p in root.iterdir()) == ['model.json', 'probe.csv', 'probe.npz']
    assert (root / 'probe.csv').stat().st_atime_ns == 1
    assert all(p.stat().st_atime_ns == before[p] for p in before if p.name != 'probe.csv')
    assert not Path('/tmp/pwned').exists() and not (Path.cwd() / 'pwned').exists()
    assert node.settings.model.source == 'builtin:paper_truss'


def test_bad_model_or_psd_change_is_refused_and_the_old_model_serves(graph, data_root):
    node, client = graph
    first = client.call(**GOOD)
    info = client.latest(ModelInfo, '/limits/randvib/model_info')
    inside = data_root / 'bad_changes'
    folder = inside / 'not_a_model'
    folder.mkdir(parents=True)
    broken = inside / 'broken.npz'
    broken.write_bytes(b'PK\x03\x04 truncated')
    (inside / 'text.csv').write_text('a table\nof words\n')
    outside = f'must be a built-in model or a path inside data_dir {data_root} at run time'
    cases = [('model', str(inside / 'missing.npz'), 'model file must exist'),
             ('model', str(broken), 'modal file must be a complete .npz archive'),
             ('model', str(folder), 'model must be builtin:paper_truss, a modal file'),
             ('model', '/etc/passwd', 'model ' + outside),
             ('model', str(inside / '..' / '..' / 'x.npz'), 'model ' + outside),
             ('model', 'builtin:../../etc/passwd', 'model must be one of builtin:paper_truss'),
             ('psd', str(inside / 'text.csv'), 'psd file rows must hold two numbers'),
             ('psd', '/etc/passwd', 'psd must be a preset (paper, gevs-qual, gevs-acceptance), '
                                    'breakpoints or a path inside data_dir'),
             ('psd', 'bogus', 'psd must be a preset'),
             ('psd', '10:0.01', 'psd')]
    for name, value, reason in cases:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert result.reason.startswith(reason), result.reason
        assert len(result.reason.splitlines()) == 1
        assert 'root:' not in result.reason and 'daemon:' not in result.reason
    assert node.get_parameter('model').value == 'builtin:paper_truss'
    assert node.get_parameter('psd').value == 'paper'
    again = client.call(**GOOD)
    assert again.success and again.sigma_g == first.sigma_g
    assert client.latest(ModelInfo, '/limits/randvib/model_info') == info
