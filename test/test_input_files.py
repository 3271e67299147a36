"""Every file the package reads is a regular file of bounded size, opened without blocking.

Attacks on the readers: a FIFO named like a model or PSD file (a plain
open() blocks for ever: the node's parameter services hung), /dev/zero as a PSD or behind an
.op2 symlink (read until 11 GB RSS, the command line until the OOM killer), folders, files
over their kind's limit. Each is refused with one line naming the file kind and the rule; the
command line exits 2. The /dev/zero cases run the command line in a child process under a
4 GiB address-space limit, so a regression fails the test instead of the machine.
"""

import dataclasses
import os
from pathlib import Path
import resource
import subprocess
import sys
import threading

import numpy as np
import pytest

from randvib_ros.core.errors import InputError, ModelError
from randvib_ros.core.psd import MAX_BREAKPOINT_CHARS, MAX_BREAKPOINTS
from randvib_ros.io import fe_files, input_files, modal_file
from randvib_ros.io.models import DEFAULT_MODEL, load_fe_model, load_model
from randvib_ros.io.psd_files import is_breakpoint_text, read_psd_csv, resolve_psd

pytestmark = pytest.mark.usefixtures('private_model_cache')

RANDVIB = [sys.executable, '-m', 'randvib_ros.commands']


def finishes(call, timeout_s=20.0):
    """Run `call` in a thread; its exception (or None) if it ends within `timeout_s`."""
    outcome = []

    def run():
        try:
            call()
        except Exception as exc:                       # what the test inspects
            outcome.append(exc)
        else:
            outcome.append(None)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(timeout_s)
    assert not thread.is_alive(), f'{call} blocked for {timeout_s} s'
    return outcome[0]


@pytest.fixture
def fe_folder(tmp_path):
    folder = tmp_path / 'fe'
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), folder, 'mtx')
    return folder


def _fifo_in_place_of(path: Path) -> None:
    path.unlink()
    os.mkfifo(path)


@pytest.mark.parametrize('member, label', [('model.json', 'FE model manifest'),
                                           ('K.mtx', 'matrix file'), ('dofs.csv', 'DOF map')])
def test_fifo_in_an_fe_folder_is_refused_at_once(fe_folder, member, label):
    _fifo_in_place_of(fe_folder / member)
    error = finishes(lambda: load_model(str(fe_folder)))
    assert isinstance(error, ModelError)
    assert str(error) == f"{label} must be a regular file, got a FIFO '{fe_folder / member}'"


@pytest.mark.parametrize('name, load, error_type, label', [
    ('model.npz', load_model, ModelError, 'modal file'),
    ('run.op2', load_model, ModelError, 'OP2 file'),
    ('psd.csv', resolve_psd, InputError, 'psd file'),
])
def test_fifo_named_like_an_input_is_refused_at_once(tmp_path, name, load, error_type, label):
    os.mkfifo(tmp_path / name)
    error = finishes(lambda: load(str(tmp_path / name)))
    assert isinstance(error, error_type)
    assert str(error) == f"{label} must be a regular file, got a FIFO '{tmp_path / name}'"


@pytest.mark.parametrize('source, error_type, match', [
    ('{tmp}/folder.npz', ModelError, r"^modal file must be a regular file, got a folder '"),
    ('{tmp}/folder.csv', InputError, r"^psd file must be a regular file, got a folder '"),
    ('/dev/null', InputError, r"^psd file must be a regular file, got a character device "
                              r"'/dev/null'$"),
])
def test_folders_and_devices_are_refused(tmp_path, source, error_type, match):
    (tmp_path / 'folder.npz').mkdir()
    (tmp_path / 'folder.csv').mkdir()
    source = source.format(tmp=tmp_path)
    load = resolve_psd if error_type is InputError else load_model
    with pytest.raises(error_type, match=match):
        load(source)


def _limited_run(*args) -> subprocess.CompletedProcess:
    """The command line in a child process of at most 4 GiB of address space."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    return subprocess.run([*RANDVIB, *args], capture_output=True, text=True, timeout=120,
                          preexec_fn=limit)


@pytest.mark.parametrize('option, value, message', [
    ('--psd', '/dev/zero', "psd file must be a regular file, got a character device "
                           "'/dev/zero'"),
    ('--model', '{tmp}/zero.op2', "OP2 file must be a regular file, got a character device "
                                  "'{tmp}/zero.op2'"),
    ('--model', '{tmp}/zero.npz', "modal file must be a regular file, got a character device "
                                  "'{tmp}/zero.npz'"),
])
def test_dev_zero_is_refused_without_reading(tmp_path, option, value, message):
    os.symlink('/dev/zero', tmp_path / 'zero.op2')
    os.symlink('/dev/zero', tmp_path / 'zero.npz')
    done = _limited_run('modes' if option == '--model' else 'evaluate', option,
                        value.format(tmp=tmp_path),
                        *(() if option == '--model' else ('--node', '8', '--fc', '100',
                                                          '--mu', '0.01')))
    assert done.returncode == 2, done.stderr
    assert done.stderr == f'randvib: error: {message.format(tmp=tmp_path)}\n'


def test_files_over_their_kind_limit_are_refused_before_reading(tmp_path):
    big = tmp_path / 'big.csv'
    with open(big, 'wb') as stream:                    # sparse: no disk used
        stream.truncate(input_files.PSD_FILE.max_bytes + 1)
    with pytest.raises(InputError, match=rf'^psd file must be at most 1048576 B, got 1048577 B '
                                         rf"in '{big}'$"):
        read_psd_csv(str(big))
    sparse = tmp_path / 'huge.op2'
    with open(sparse, 'wb') as stream:
        stream.truncate(input_files.OP2_FILE.max_bytes + 1)
    with pytest.raises(ModelError, match=r'^OP2 file must be at most 4294967296 B, got '
                                         r'4294967297 B in '):
        load_model(str(sparse))


def test_a_file_that_grows_is_read_only_to_its_limit(tmp_path):
    kind = dataclasses.replace(input_files.PSD_FILE, max_bytes=100)
    path = tmp_path / 'growing.csv'
    path.write_bytes(b'1' * 50)
    with input_files.open_input(path, kind) as stream:
        with open(path, 'ab') as writer:                # grows after the size check
            writer.write(b'2' * 1000)
        assert stream.read() == b'1' * 50 + b'2' * 50
        stream.seek(0, os.SEEK_END)
        assert stream.tell() == 100


def test_psd_tables_are_bounded(tmp_path):
    rows = MAX_BREAKPOINTS + 1
    table = tmp_path / 'long.csv'
    table.write_text(''.join(f'{10 + k},0.01\n' for k in range(rows)))
    with pytest.raises(InputError, match=rf'^psd must have at most {MAX_BREAKPOINTS} '
                                         rf'breakpoints, got {rows}$'):
        read_psd_csv(str(table))
    inline = ','.join(f'{10 + k}:0.01' for k in range(rows))
    with pytest.raises(InputError, match=rf'^psd must have at most {MAX_BREAKPOINTS} '
                                         rf'breakpoints, got {rows}$'):
        resolve_psd(inline)
    padded = '20:0.01,' + ' ' * MAX_BREAKPOINT_CHARS + '2000:0.01'
    with pytest.raises(InputError, match=rf'^psd breakpoints must be at most '
                                         rf'{MAX_BREAKPOINT_CHARS} characters, got '):
        resolve_psd(padded)
    # The limit itself is accepted.
    full = ','.join(f'{10 + k}:{0.01 * (1 + k % 2)}' for k in range(MAX_BREAKPOINTS))
    assert len(resolve_psd(full).freq_hz) == MAX_BREAKPOINTS
    wide = tmp_path / 'wide.csv'
    wide.write_text('20,0.1\n' + '9' * 200_000 + ',0.1\n2000,0.1\n')
    with pytest.raises(InputError, match=r'^psd frequency must be finite and positive \[Hz\], '
                                         r'got inf$'):
        read_psd_csv(str(wide))


def test_breakpoints_and_paths_are_told_apart_by_the_text_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / '20:0.01,2000:0.01').write_text('not read')    # a file with that name
    assert is_breakpoint_text('20:0.01,2000:0.01')
    assert resolve_psd('20:0.01,2000:0.01').band_hz == (20.0, 2000.0)
    for path in ('/etc/passwd', 'spec.csv', 'a/b:c', 'C:1.CSV'):
        assert not is_breakpoint_text(path), path


def test_json_depth_is_counted_without_recursion():
    deep = []
    for _ in range(100_000):
        deep = [deep]
    assert input_files.json_depth(deep) == 100_001
    assert input_files.json_depth({'a': [1, {'b': 2}]}) == 3
    assert input_files.json_depth(7) == 0


def test_modal_file_readers_share_the_opener(tmp_path):
    # The format probe opens as the loader does: a FIFO is "not a modal file", at once.
    os.mkfifo(tmp_path / 'probe.npz')
    assert finishes(lambda: modal_file.is_modal_file(tmp_path / 'probe.npz')) is None
    assert not modal_file.is_modal_file(tmp_path / 'probe.npz')
    np.savez(tmp_path / 'plain.npz', x=np.arange(3))
    assert not modal_file.is_modal_file(tmp_path / 'plain.npz')
