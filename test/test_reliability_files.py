"""Hostile participants and hostile files, tried on a real node process.

A participant in this process (another process than the node's) sets the node's parameters
through its parameter services, and sends requests and goals:

- run-time `model`, `psd` and `log_path` values that name files outside the folders the
  operator named at start-up (`data_dir`, `log_dir`): absolute paths, '..', symbolic links
  leading out, a `mass_matrix` option; refused with the rule, the same words whether the
  file exists or not, nothing read (atime kept) and nothing created;
- special files inside the data folder (FIFOs named .op2 and .csv, a link to /dev/zero):
  refused at once, the parameter services still answering;
- models that would give wrong answers, or kill the reader (a header nested 1e5 deep);
- huge and malformed values (a 200 000-breakpoint PSD, 8 MB mode lists, mode numbers past
  2^63, log limits of 1 B and 1 ms, a change of the read-only `data_dir`);
- logs inside `log_dir` that would overwrite someone's metadata.yaml or an existing file,
  or write through a symbolic link.

After each, the node serves with its old settings: same parameters, same model_info, the
same numbers as the core.
"""

import dataclasses
import json
import os
from pathlib import Path
import subprocess
import sys
import warnings

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from randvib_interfaces.msg import ModelInfo
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from ros_support import TIMEOUT_S, Client, Process, node_command, ros_context

from randvib_ros.core.analysis import evaluate_component
from randvib_ros.core.errors import RandvibWarning
from randvib_ros.core.placement import PlacementSpec
from randvib_ros.core.psd import MAX_BREAKPOINT_CHARS, MAX_BREAKPOINTS, preset_psd
from randvib_ros.core.requests import ComponentSpec
from randvib_ros.core.units import accel_to_g
from randvib_ros.io.modal_file import content_hash, model_hash, write_modal_file
from randvib_ros.io.models import DEFAULT_MODEL, load_model
from randvib_ros.node.client import client_qos
from randvib_ros.recording.reader import LogReader

NS = '/hostile'
TARGET = f'{NS}/randvib'
GOOD = dict(node_id=8, direction='x', hard_mounted_frequency=144.4, mass_ratio=0.01)



class Graph:
    """The node process's folders, a client, and its parameter services."""

    def __init__(self, root: Path, context):
        self.root = root
        self.data, self.logs, self.outside = root / 'data', root / 'logs', root / 'outside'
        self.client = Client(context, target=TARGET, name='hostile_client')
        node = self.client.node
        self._set = node.create_client(SetParameters, f'{TARGET}/set_parameters',
                                       qos_profile=client_qos())
        self._get = node.create_client(GetParameters, f'{TARGET}/get_parameters',
                                       qos_profile=client_qos())

    def set(self, name: str, value):
        """Set one parameter; its result (`Client.wait` fails when none comes)."""
        kind, field = {str: (ParameterType.PARAMETER_STRING, 'string_value'),
                       int: (ParameterType.PARAMETER_INTEGER, 'integer_value'),
                       float: (ParameterType.PARAMETER_DOUBLE, 'double_value')}[type(value)]
        request = SetParameters.Request(parameters=[ParameterMsg(
            name=name, value=ParameterValue(type=kind, **{field: value}))])
        return self.client.wait(self._set.call_async(request)).results[0]

    def get(self, *names: str) -> list:
        values = self.client.wait(self._get.call_async(GetParameters.Request(names=names)))
        field = {ParameterType.PARAMETER_STRING: 'string_value',
                 ParameterType.PARAMETER_INTEGER: 'integer_value',
                 ParameterType.PARAMETER_DOUBLE: 'double_value'}
        return [getattr(v, field[v.type]) for v in values.values]

    def refused(self, name: str, value, start: str) -> str:
        """Set a value the node must refuse with a reason starting `start`; the reason."""
        result = self.set(name, value)
        assert not result.successful, (name, str(value)[:200])
        assert result.reason.startswith(start), result.reason[:500]
        assert len(result.reason.splitlines()) == 1 and len(result.reason) < 1000
        return result.reason


@pytest.fixture(scope='module')
def context():
    with ros_context() as context:
        yield context


@pytest.fixture(scope='module')
def graph(tmp_path_factory, context):
    root = tmp_path_factory.mktemp('hostile')
    for folder in ('data', 'logs', 'outside'):
        (root / folder).mkdir()
    startup = root / 'outside' / 'startup.npz'       # the operator's: any path at start-up
    write_modal_file(load_model(DEFAULT_MODEL), startup)
    process = Process(node_command('-r', f'__ns:={NS}', '-p', f'data_dir:={root / "data"}',
                                   '-p', f'log_dir:={root / "logs"}', '-p',
                                   f'model:={startup}'), root / 'node.log')
    graph = Graph(root, context)
    graph.startup_model = str(startup)
    graph.process = process
    try:
        graph.client.wait_ready(60.0)
        assert graph._set.wait_for_service(timeout_sec=TIMEOUT_S)
        assert graph._get.wait_for_service(timeout_sec=TIMEOUT_S)
        graph.info = graph.client.latest(ModelInfo, f'{TARGET}/model_info')
        yield graph
    finally:
        graph.client.close()
        status = process.stop()
    assert status == 0, process.output()[-3000:]
    assert 'Traceback' not in process.output(), process.output()[-3000:]


def core_sigma_g(model, **fields) -> float:
    """The core's sigma [g] for a request's fields, on the node's default PSD."""
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RandvibWarning)
        load = evaluate_component(model, preset_psd('paper'),
                                  PlacementSpec(node_id=fields['node_id'],
                                                direction=fields['direction']),
                                  ComponentSpec(fc_hz=fields['hard_mounted_frequency'],
                                                mu=fields['mass_ratio']))
    return float(accel_to_g(load.sigma))


def still_serving(graph, model_source=None, info=None) -> None:
    """The node answers with the numbers of its model in force and its old parameters."""
    source = model_source or graph.startup_model
    assert graph.get('model', 'psd', 'log_path') == [source, 'paper', '']
    response = graph.client.call(**GOOD)
    assert response.success, response.message
    assert response.sigma_g == pytest.approx(core_sigma_g(load_model(source), **GOOD),
                                             rel=1e-12)
    latest = graph.client.latest(ModelInfo, f'{TARGET}/model_info')
    assert latest == (info or graph.info)


def _atimes(folder: Path) -> dict:
    for path in folder.rglob('*'):
        if path.is_file() and not path.is_symlink():
            os.utime(path, ns=(1, 1))                # a read moves atime from 1 ns
    return {p: p.stat().st_atime_ns for p in folder.rglob('*') if p.is_file()}


def test_run_time_paths_outside_the_folders_are_refused_without_an_oracle(graph):
    out, data, logs = graph.outside, graph.data, graph.logs
    (out / 'secret.csv').write_text('20,0.1\n2000,0.1\n')
    write_modal_file(load_model(DEFAULT_MODEL), out / 'secret.npz')
    os.symlink(out / 'secret.npz', data / 'link_out.npz')
    os.symlink(out, data / 'folder_out')
    os.symlink(out, logs / 'logs_out')
    before = _atimes(out)
    outside_model = f'model must be a built-in model or a path inside data_dir {data} at run time'
    outside_psd = ('psd must be a preset (paper, gevs-qual, gevs-acceptance), breakpoints or '
                   f'a path inside data_dir {data} at run time')
    outside_log = f'log_path must be empty or a path inside log_dir {logs} at run time'
    reasons = {}
    for name, value, start in [
            ('model', out / 'secret.npz', outside_model),
            ('model', out / 'missing.npz', outside_model),
            ('model', '/etc/passwd', outside_model),
            ('model', data / '..' / 'outside' / 'secret.npz', outside_model),
            ('model', data / 'link_out.npz', outside_model),
            ('model', data / 'folder_out' / 'secret.npz', outside_model),
            ('model', f'{data / "m.op2"}?mass_matrix={out / "secret.npz"}', outside_model),
            ('psd', out / 'secret.csv', outside_psd),
            ('psd', out / 'missing.csv', outside_psd),
            ('psd', '/etc/passwd', outside_psd),
            ('psd', data / 'folder_out' / 'secret.csv', outside_psd),
            ('log_path', out / 'run.mcap', outside_log),
            ('log_path', out / 'new_folder', outside_log),
            ('log_path', logs / '..' / 'outside' / 'run.mcap', outside_log),
            ('log_path', logs / 'logs_out' / 'run.mcap', outside_log)]:
        reasons[(name, str(value))] = graph.refused(name, str(value), start)
    # The refusal states the rule, never whether the file exists.
    for name, there, missing in [('model', 'secret.npz', 'missing.npz'),
                                 ('psd', 'secret.csv', 'missing.csv')]:
        assert reasons[(name, str(out / there))].replace(there, missing) == \
            reasons[(name, str(out / missing))]
    assert _atimes(out) != {} and all(p.stat().st_atime_ns == 1 for p in before)
    assert sorted(p.name for p in out.iterdir()) == ['secret.csv', 'secret.npz', 'startup.npz']
    still_serving(graph)


def test_special_files_in_the_data_folder_are_refused_at_once(graph):
    data = graph.data
    os.mkfifo(data / 'fifo.op2')
    os.mkfifo(data / 'fifo.csv')
    os.mkfifo(data / 'fifo.npz')
    (data / 'folder.csv').mkdir()
    os.symlink('/dev/zero', data / 'zero.op2')
    os.symlink('/dev/zero', data / 'zero.csv')
    for name, value, start in [
            ('model', data / 'fifo.op2', 'OP2 file must be a regular file, got a FIFO '),
            ('model', data / 'fifo.npz', 'modal file must be a regular file, got a FIFO '),
            ('psd', data / 'fifo.csv', 'psd file must be a regular file, got a FIFO '),
            ('psd', data / 'folder.csv', 'psd file must be a regular file, got a folder '),
            # The links resolve to /dev/zero, outside the folder:
            ('model', data / 'zero.op2', 'model must be a built-in model or a path inside'),
            ('psd', data / 'zero.csv', 'psd must be a preset')]:
        graph.refused(name, str(value), start)
        assert graph.get('model') == [graph.startup_model]     # the services still answer
    still_serving(graph)


def _modal_variant(path: Path, header=None, **arrays) -> str:
    """A modal file of the truss with its header text or arrays edited (hash kept valid)."""
    write_modal_file(load_model(DEFAULT_MODEL), path)
    with np.load(path, allow_pickle=False) as archive:
        stored = {k: archive[k] for k in archive.files if k != 'header'}
        text = str(archive['header'])
    for key, edit in arrays.items():
        stored[key] = edit(stored[key])
    if arrays:
        text = json.dumps({**json.loads(text), 'content_sha256': content_hash(stored)})
    np.savez(path, header=np.array(header(text) if header else text), **stored)
    return str(path)


def test_models_that_would_give_wrong_answers_are_refused(graph):
    data = graph.data
    cases = [
        (dict(header=lambda t: t[:-1] + ', "x": ' + '[' * 100_000 + ']' * 100_000 + '}'),
         'modal file header must nest at most 32 levels'),
        (dict(shapes=lambda a: a * 10), 'shapes and participation must be mass-normalised '
                                        'together'),
        (dict(shapes=lambda a: np.random.default_rng(3).random(a.shape)),
         'shapes and participation must be mass-normalised together'),
        (dict(frequencies_hz=lambda a: a * 1e300), 'frequencies_hz must lie from 0.001 to'),
        (dict(shapes=lambda a: a * 1e200), 'shapes must be at most 1e+06'),
        (dict(header=lambda t: json.dumps({**json.loads(t), 'mode_count': 1000})),
         "mode_count must equal the arrays' 24, got 1000"),
        (dict(header=lambda t: json.dumps({**json.loads(t), 'total_mass_kg': -5})),
         'total_mass_kg must be positive'),
        (dict(header=lambda t: json.dumps({**json.loads(t), 'name': 'n' * 100_000})),
         'name must be at most 256 characters')]
    for number, (changes, start) in enumerate(cases):
        graph.refused('model', _modal_variant(data / f'bad_{number}.npz', **changes), start)
    still_serving(graph)


def test_huge_and_malformed_values_are_refused(graph):
    sloped = ','.join(f'{20 + 0.01 * k:.2f}:{0.01 + 1e-7 * k:.7f}' for k in range(200_000))
    assert len(sloped) > 2_900_000                       # the 2.96 MB PSD
    for name, value, start in [
            ('psd', sloped, f'psd must be at most {MAX_BREAKPOINT_CHARS} characters, got'),
            ('psd', ','.join(f'{20 + k}:0.01' for k in range(MAX_BREAKPOINTS + 1)),
             f'psd must have at most {MAX_BREAKPOINTS} breakpoints, got {MAX_BREAKPOINTS + 1}'),
            ('modes', '1,' * (4 << 20), 'modes must be at most 10000 characters, got 8388608'),
            ('modes', '1-9999999999999999999', 'modes must be 1-based mode numbers from 1 to '
                                               '1000000'),
            ('method', 'm' * 1_000_000, 'method must be at most 64 characters'),
            ('model', '/' + 'a' * 5000, 'model must be at most 4096 characters'),
            ('log_max_size', 1, 'log_max_size must be 0 or an integer from 1048576'),
            ('log_max_duration', 0.001, 'log_max_duration must be 0 or a number from 1 to 1e9'),
            ('', 'x' * 1000, "parameter name must be one of the node's parameters"),
            ('data_dir', '/', 'Trying to set a read-only parameter'),
            ('log_dir', '/', 'Trying to set a read-only parameter')]:
        graph.refused(name, value, start)
    assert graph.get('data_dir', 'log_dir') == [str(graph.data), str(graph.logs)]
    still_serving(graph)


def test_mode_numbers_past_int64_in_a_request_and_a_goal(graph):
    client = graph.client
    response = client.call(**GOOD, modes='1-9999999999999999999')
    assert not response.success
    assert response.message == ("modes must be 1-based mode numbers from 1 to 1000000, got "
                                "'1-9999999999999999999'")
    handle = client.send_goal(node_id=8, direction='x', fc_hz=[144.4], mu=[0.01],
                              modes='1-9999999999999999999')
    answer = client.wait(handle.get_result_async())
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.message.startswith('modes must be 1-based mode numbers from 1 to')
    padded = client.call(**GOOD, modes=' ' * 20_000 + '1-24')
    assert padded.message == 'modes must be at most 10000 characters, got 20004 characters'
    still_serving(graph)


def _recording_status(graph) -> DiagnosticStatus:
    return graph.client.latest(DiagnosticArray, '/diagnostics').status[0]


def test_logs_never_overwrite_or_follow_what_the_node_did_not_write(graph):
    logs, out = graph.logs, graph.outside
    theirs = logs / 'their_bag'
    theirs.mkdir()
    (theirs / 'metadata.yaml').write_text('someone else: true\n')
    trap = logs / 'trap_bag'
    trap.mkdir()
    (out / 'target.txt').write_text('keep me\n')
    os.symlink(out / 'target.txt', trap / 'metadata.yaml.tmp')     # the old fixed name
    (logs / 'existing.mcap').write_bytes(b"not the node's")
    os.symlink(out / 'elsewhere.mcap', logs / 'dangling.mcap')
    try:
        # Someone's metadata.yaml: recording refuses, the node reports it and serves.
        assert graph.set('log_path', str(theirs)).successful
        status = _recording_status(graph)
        assert status.level == DiagnosticStatus.ERROR
        assert 'must not hold a metadata.yaml of another recording' in status.message
        assert (theirs / 'metadata.yaml').read_text() == 'someone else: true\n'
        assert sorted(p.name for p in theirs.iterdir()) == ['metadata.yaml']
        # An existing file is never opened for writing (O_EXCL): an error, file intact.
        assert graph.set('log_path', '').successful
        assert graph.set('log_path', str(logs / 'existing.mcap')).successful
        status = _recording_status(graph)
        assert status.level == DiagnosticStatus.ERROR and 'File exists' in status.message
        assert (logs / 'existing.mcap').read_bytes() == b"not the node's"
        # A link whose target would be created outside: refused before anything is opened.
        graph.refused('log_path', str(logs / 'dangling.mcap'), 'log_path must be empty or a '
                                                               'path inside log_dir')
        assert not (out / 'elsewhere.mcap').exists()
        # A folder whose metadata.yaml.tmp is a link: the link is left alone.
        assert graph.set('log_path', '').successful
        assert graph.set('log_path', str(trap)).successful
        assert _recording_status(graph).level == DiagnosticStatus.OK
        assert graph.client.call(**GOOD).success
        # New folders, inside log_dir only.
        assert graph.set('log_path', str(logs / 'a' / 'b' / 'run.mcap')).successful
        assert graph.client.call(**GOOD).success
        assert graph.set('log_path', '').successful
    finally:
        graph.set('log_path', '')
    assert (out / 'target.txt').read_text() == 'keep me\n'
    assert os.path.islink(trap / 'metadata.yaml.tmp')
    assert LogReader(trap).complete and (trap / 'metadata.yaml').is_file()
    assert (logs / 'a' / 'b' / 'run.mcap').is_file()
    assert {p.name for p in out.iterdir()} <= {'secret.csv', 'secret.npz', 'startup.npz',
                                               'target.txt'}
    still_serving(graph)


def test_a_changed_model_file_is_read_again_and_model_info_says_which(graph):
    # The node served the old model (55.43 g) while the command line read the new one.
    path = graph.data / 'changing.npz'
    truss = load_model(DEFAULT_MODEL)
    write_modal_file(truss, path)
    log = graph.logs / 'versions.mcap'
    try:
        assert graph.set('log_path', str(log)).successful
        assert graph.set('model', str(path)).successful
        first = graph.client.latest(ModelInfo, f'{TARGET}/model_info')
        before = graph.client.call(**GOOD)
        stiffer = dataclasses.replace(truss, frequencies_hz=truss.frequencies_hz * 1.1)
        write_modal_file(stiffer, path)
        assert graph.set('model', str(path)).successful          # set again: read again
        second = graph.client.latest(ModelInfo, f'{TARGET}/model_info')
        after = graph.client.call(**GOOD)
    finally:
        assert graph.set('model', graph.startup_model).successful   # its start-up value
        assert graph.set('log_path', '').successful
    assert first.model_hash == model_hash(truss) != second.model_hash == model_hash(stiffer)
    command = subprocess.run([sys.executable, '-m', 'randvib_ros.commands', 'evaluate', '--model',
                              str(path), '--node', '8', '--direction', 'x', '--fc', '144.4',
                              '--mu', '0.01', '--json'], capture_output=True, text=True,
                             timeout=120)
    assert command.returncode == 0, command.stderr
    assert after.sigma_g == pytest.approx(json.loads(command.stdout)['sigma_g'], rel=1e-12)
    assert after.sigma_g != pytest.approx(before.sigma_g, rel=1e-6)
    hashes = [record['model_hash'] for record in LogReader(log).run_metadata()]
    assert hashes.index(model_hash(stiffer)) > hashes.index(model_hash(truss))
    still_serving(graph)


