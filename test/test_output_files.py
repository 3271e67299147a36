"""Output paths of the command line: one rule, checked before any work; files honour the umask."""

import os
import subprocess
import sys

import pytest

from randvib_ros.commands.main import main
from randvib_ros.core.errors import InputError
from randvib_ros.io import modal_file
from randvib_ros.io.models import DEFAULT_MODEL, load_model
from randvib_ros.io.output_files import PLOT_SUFFIXES, check_output_path

PLOT_RULE = 'must be a path in an existing folder ending in .png, .pdf or .svg'
EVALUATE = ['evaluate', '--node', '8', '--fc', '144.4', '--mu', '0.001']
SWEEP = ['sweep', '--node', '8', '--fc', '100:200:3', '--mu', '0.01']
ROS_SWEEP = ['ros', 'sweep', '--node', '8', '--fc', '100:200:3', '--mu', '0.01']


def test_a_path_in_an_existing_folder_with_a_supported_suffix_passes(tmp_path):
    for suffix in PLOT_SUFFIXES:
        assert check_output_path(str(tmp_path / f'a{suffix}'), 'plot', PLOT_SUFFIXES) == str(
            tmp_path / f'a{suffix}')
    (tmp_path / 'old.csv').write_text('replaced\n')
    assert check_output_path(str(tmp_path / 'old.csv'), 'csv', ('.csv',))
    assert check_output_path('here.csv', 'csv', ('.csv',)) == 'here.csv'   # current folder
    (tmp_path / 'folder.png').mkdir()
    assert check_output_path(str(tmp_path / 'folder.png' / 'x.png'), 'plot', PLOT_SUFFIXES)
    # a writer that makes a folder: any other name, new or existing
    assert check_output_path(str(tmp_path / 'run'), 'output', ('.mcap',), folder_ok=True)
    assert check_output_path(str(tmp_path) + os.sep, 'output', ('.mcap',), folder_ok=True)
    assert check_output_path(str(tmp_path / 'r.mcap'), 'output', ('.mcap',), folder_ok=True)


@pytest.mark.parametrize('name, folder_ok, detail', [
    ('missing/dir/x.png', False, " (no folder '{tmp}/missing/dir')"),
    ('x.txt', False, ''),
    ('x.PNG', False, ''),                                   # suffixes match exactly
    ('x', False, ''),
    ('folder.png', False, ' (a folder)'),
    ('', False, ' (an empty path)'),
    ('missing/run', True, " (no folder '{tmp}/missing')"),
    ('file', True, ' (an existing file)'),
])
def test_each_broken_rule_gives_one_line_naming_it(tmp_path, name, folder_ok, detail):
    (tmp_path / 'folder.png').mkdir()
    (tmp_path / 'file').write_text('')
    path = str(tmp_path / name) if name else ''
    rule = ('in an existing folder ending in .png, .pdf or .svg' + (
        ' or naming a folder' if folder_ok else ''))
    with pytest.raises(InputError) as raised:
        check_output_path(path, 'plot', PLOT_SUFFIXES, folder_ok=folder_ok)
    assert str(raised.value) == (f'plot must be a path {rule}, got {path!r}'
                                 + detail.format(tmp=tmp_path))
    assert not (tmp_path / 'missing').exists()              # never created


@pytest.mark.parametrize('args, message', [
    ([*EVALUATE, '--plot', 'missing/dir/x.png'],
     f"plot {PLOT_RULE}, got 'missing/dir/x.png' (no folder 'missing/dir')"),
    ([*EVALUATE, '--plot', 'x.txt'], f"plot {PLOT_RULE}, got 'x.txt'"),
    ([*SWEEP, '--plot', 'x.txt'], f"plot {PLOT_RULE}, got 'x.txt'"),
    (['envelope', '--node', '8', '--csv', 'missing/dir/x.csv'],
     "csv must be a path in an existing folder ending in .csv, got 'missing/dir/x.csv' "
     "(no folder 'missing/dir')"),
])
def test_bad_output_paths_exit_2_with_one_line_in_a_real_process(tmp_path, args, message):
    result = subprocess.run([sys.executable, '-m', 'randvib_ros.commands', *args], cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert (result.returncode, result.stdout) == (2, ''), result.stderr
    assert result.stderr == f'randvib: error: {message}\n'
    assert list(tmp_path.iterdir()) == []                               # nothing written


@pytest.mark.parametrize('args, message', [
    ([*SWEEP, '--plot', 'missing/dir/x.png'],
     f"plot {PLOT_RULE}, got 'missing/dir/x.png' (no folder 'missing/dir')"),
    (['envelope', '--node', '8', '--csv', 'x.txt'],
     "csv must be a path in an existing folder ending in .csv, got 'x.txt'"),
    (['envelope', '--node', '8', '--plot', 'out.png'], f"plot {PLOT_RULE}, got 'out.png' "
     '(a folder)'),
    (['rank', '--mu', '0.001', '--plot', 'x.jpg'], f"plot {PLOT_RULE}, got 'x.jpg'"),
    (['tune', '--node', '8', '--mu', '0.01', '--plot', 'missing/t.png'],
     f"plot {PLOT_RULE}, got 'missing/t.png' (no folder 'missing')"),
    ([*ROS_SWEEP, '--plot', 'x.txt'], f"plot {PLOT_RULE}, got 'x.txt'"),
    (['model', 'export', DEFAULT_MODEL, '-o', 'missing/truss.npz'],
     "output must be a path in an existing folder ending in .npz, got 'missing/truss.npz' "
     "(no folder 'missing')"),
    (['model', 'export', DEFAULT_MODEL, '-o', 'truss'],
     "output must be a path in an existing folder ending in .npz, got 'truss'"),
    (['bag', 'export', 'run.mcap', '-o', 'sweeps.txt'],
     "output must be a path in an existing folder ending in .csv or .json, got 'sweeps.txt'"),
    (['bag', 'record', '-o', 'missing/run'],
     "output must be a path in an existing folder ending in .mcap or naming a folder, got "
     "'missing/run' (no folder 'missing')"),
])
def test_every_output_option_is_checked_as_parsed(tmp_path, monkeypatch, capsys, args,
                                                  message):
    (tmp_path / 'out.png').mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as stopped:
        main(args)
    assert stopped.value.code == 2
    assert capsys.readouterr() == ('', f'randvib: error: {message}\n')
    assert [p.name for p in tmp_path.iterdir()] == ['out.png']           # nothing written


@pytest.mark.parametrize('suffix, magic', [('.png', b'\x89PNG'), ('.pdf', b'%PDF'),
                                           ('.svg', b'<?xml')])
def test_every_plot_suffix_the_rule_allows_is_written_in_its_format(tmp_path, capsys, suffix,
                                                                     magic):
    path = tmp_path / f'psd{suffix}'
    assert main([*EVALUATE, '--plot', str(path)]) == 0
    assert path.read_bytes()[:len(magic)] == magic
    capsys.readouterr()


@pytest.mark.parametrize('umask, mode', [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_exported_modal_files_honour_the_umask(tmp_path, capsys, umask, mode):
    out = tmp_path / 'truss.npz'
    previous = os.umask(umask)
    try:
        assert main(['model', 'export', DEFAULT_MODEL, '-o', str(out)]) == 0
    finally:
        os.umask(previous)
    assert capsys.readouterr().out.startswith(f'wrote {out}: 24 modes')
    assert os.stat(out).st_mode & 0o777 == mode
    assert os.listdir(tmp_path) == ['truss.npz']              # no temporary file left
    assert load_model(str(out)).mode_count == 24


def test_write_modal_file_takes_the_path_as_given(tmp_path):
    model = load_model(DEFAULT_MODEL)
    with pytest.raises(InputError, match=r"modal file must be a path in an existing folder "
                                         r"ending in \.npz, got '.*/truss'$"):
        modal_file.write_modal_file(model, tmp_path / 'truss')
    with pytest.raises(InputError, match=r"\(no folder '.*/new'\)$"):
        modal_file.write_modal_file(model, tmp_path / 'new' / 'truss.npz')
    assert os.listdir(tmp_path) == []
