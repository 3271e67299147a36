"""Every broken model file gives one clear line (ModelError; the command exits 2), no traceback."""

import json
import os

from conftest import SHARED_OP2
import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from randvib_ros.cli import main
from randvib_ros.core.errors import InputError, ModelError
from randvib_ros.io import fe_files, modal_file
from randvib_ros.io.models import DEFAULT_MODEL, load_fe_model, load_model

pytestmark = pytest.mark.usefixtures('private_model_cache')


def _fe_folder(tmp_path, fmt='mtx'):
    folder = tmp_path / f'fe_{fmt}'
    fe_files.write_fe_model(load_fe_model(DEFAULT_MODEL), folder, fmt)
    return folder


def _edit_manifest(folder, **changes):
    manifest = json.loads((folder / 'model.json').read_text())
    for key, value in changes.items():
        if value is None:
            manifest.pop(key, None)
        else:
            manifest[key] = value
    (folder / 'model.json').write_text(json.dumps(manifest))


def _truncate(path, fraction=0.5):
    size = os.path.getsize(path)
    with open(path, 'r+b') as stream:
        stream.truncate(int(size * fraction))


def _write_matrix(folder, name, matrix):
    if name.endswith('.mtx'):
        scipy.io.mmwrite(folder / name, sp.coo_matrix(matrix), precision=17)
    else:
        sp.save_npz(folder / name, sp.csr_matrix(matrix))


def _fe_case(kind, tmp_path):
    folder = _fe_folder(tmp_path, 'npz' if kind.endswith('npz') else 'mtx')
    fe = load_fe_model(DEFAULT_MODEL)
    k, m = fe.stiffness.toarray(), fe.mass.toarray()
    if kind == 'missing units':
        _edit_manifest(folder, units=None)
    elif kind == 'unknown units':
        _edit_manifest(folder, units='furlong-fortnight')
    elif kind == 'manifest not json':
        (folder / 'model.json').write_text('{"format": "randvib-fe", ')
    elif kind == 'missing matrix':
        os.remove(folder / 'M.mtx')
    elif kind == 'truncated mtx':
        _truncate(folder / 'K.mtx')
    elif kind == 'truncated npz':
        _truncate(folder / 'M.npz')
    elif kind == 'wrong shapes':
        lines = (folder / 'dofs.csv').read_text().splitlines()
        (folder / 'dofs.csv').write_text('\n'.join(lines[:-1]) + '\n')
    elif kind == 'non-symmetric':
        k[3, 4] += 0.01 * np.abs(k).max()
        _write_matrix(folder, 'K.mtx', k)
    elif kind == 'indefinite stiffness':
        k[5, 5] = -abs(k[5, 5])
        _write_matrix(folder, 'K.mtx', k)
    elif kind == 'indefinite mass':
        m[6, 6] = -1.0
        _write_matrix(folder, 'M.mtx', m)
    elif kind == 'nan npz':
        m[7, 7] = np.nan
        _write_matrix(folder, 'M.npz', m)
    elif kind == 'nan mtx':
        k[2, 2] = np.nan
        _write_matrix(folder, 'K.mtx', k)
    elif kind == 'bad dof map':
        text = (folder / 'dofs.csv').read_text().replace('\n8,1,0\n', '\n8,7,0\n')
        (folder / 'dofs.csv').write_text(text)
    return str(folder)


FE_CASES = [
    ('missing units', r'FE model manifest must state its units .* got none in .*model\.json'),
    ('unknown units', r"units in .* must be FORCE-LENGTH .*got 'furlong-fortnight'"),
    ('manifest not json', r'FE model manifest must be JSON, got JSONDecodeError'),
    ('missing matrix', r'file must exist, got no file .*M\.mtx'),
    ('truncated mtx', r'matrix file must be a complete \.mtx matrix, got a damaged or '
                      r'truncated file K\.mtx'),
    ('truncated npz', r'matrix file must be a complete \.npz matrix, got a damaged or '
                      r'truncated file M\.npz'),
    ('wrong shapes', r'stiffness matrix must be 27 x 27 \(one row per line of dofs\.csv\), '
                     r'got 28 x 28 in K\.mtx'),
    ('non-symmetric', r'stiffness matrix must be symmetric, got max asymmetry 0\.01 in K\.mtx'),
    ('indefinite stiffness', r'stiffness of the free DOFs must be positive definite .* in '
                             r'.*model\.json'),
    ('indefinite mass', r'mass matrix must be positive semi-definite, got diagonal entry -1 at '
                        r'node 4 x in .*model\.json'),
    ('nan npz', r'mass matrix entries must be finite, got 1 NaN or inf in M\.npz'),
    ('nan mtx', r'stiffness matrix entries must be finite, got 1 NaN or inf in K\.mtx'),
    ('bad dof map', r'DOF map component must be 1\.\.6, got 7 on line 16 of dofs\.csv'),
]


def _native(tmp_path, **changes):
    """A modal file of the paper truss with header or arrays changed (hash kept unless said)."""
    path = tmp_path / 'truss.npz'
    modal_file.write_modal_file(load_model(DEFAULT_MODEL), path)
    with np.load(path, allow_pickle=False) as archive:
        header = json.loads(str(archive['header']))
        arrays = {k: archive[k] for k in archive.files if k != 'header'}
    rehash = changes.pop('rehash', False)
    for key, value in changes.items():
        if key in arrays:
            arrays[key] = value(arrays[key])
        else:
            header = value(header)
    if rehash:
        header['content_sha256'] = modal_file.content_hash(arrays)
    np.savez(path, header=np.array(json.dumps(header)), **arrays)
    return str(path)


def _with_nan(a):
    a = a.copy()
    a[2, 1] = np.nan
    return a


def _drop(key):
    def edit(header):
        header.pop(key)
        return header
    return edit


def _set(key, value):
    def edit(header):
        header[key] = value
        return header
    return edit


NATIVE_CASES = [
    ('truncated', None, r'modal file must be a complete \.npz archive, got a truncated or '
                        r'damaged file truss\.npz'),
    ('missing units', {'units': _drop('units')}, r'modal file must state its units, got none '
                                                 r'in truss\.npz'),
    ('wrong units', {'units': _set('units', {**modal_file.UNITS, 'shapes': 'mm/kg^1/2'})},
     r"units of shapes must be 'kg\^-1/2', got 'mm/kg\^1/2'"),
    ('nan entries', {'shapes': _with_nan, 'rehash': True},
     r'shapes entries must be finite, got 1 NaN or inf in truss\.npz'),
    ('wrong shapes', {'participation': lambda a: a[:, :2].copy(), 'rehash': True},
     r'participation must have shape \(24, 3\), got \(24, 2\) in truss\.npz'),
    ('edited arrays', {'frequencies_hz': lambda a: a * 1.01},
     r'content_sha256 must match the arrays of truss\.npz'),
    ('future version', {'version': _set('version', 2)},
     r'modal file version must be an integer from 1 to 1, got 2 in truss\.npz'),
    ('other format', {'format': _set('format', 'something')},
     r"modal file format must be 'randvib-modal', got 'something'"),
    ('too much mass', {'participation': lambda a: a * 3, 'rehash': True},
     r'effective masses along x must not exceed the rigid-body mass'),
]


def _op2_case(kind, tmp_path):
    target = tmp_path / 'run.op2'
    with open(SHARED_OP2, 'rb') as stream:
        data = stream.read()
    if kind == 'truncated':
        target.write_bytes(data[:len(data) // 3])
    elif kind == 'not an op2':
        target.write_text('$ a bulk data deck, not results\nBEGIN BULK\n')
    elif kind == 'damaged record':
        end = 3464 + 4 + 80                       # trailing length of an 80-byte IBULK card
        target.write_bytes(data[:end] + (81).to_bytes(4, 'little') + data[end + 4:])
    return str(target)


OP2_CASES = [
    ('truncated', r'OP2 file must be complete, got .*run\.op2 \(truncated\?\)'),
    ('not an op2', r'OP2 file must start with a 4-byte record \(32-bit words\)'),
    ('damaged record', r'OP2 record at byte 3464 must end with its length, got a mismatch in '
                       r'run\.op2 \(damaged file\)'),
]


def _one_line_error(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('randvib: error: '), err
    assert 'Traceback' not in err
    import re

    assert re.search(match, err), err


@pytest.mark.parametrize('kind, match', FE_CASES, ids=[c[0] for c in FE_CASES])
def test_broken_fe_folder(tmp_path, capsys, kind, match):
    source = _fe_case(kind, tmp_path)
    with pytest.raises(ModelError, match=match):
        load_model(source)
    load_model.cache_clear()
    _one_line_error(capsys, ['model', 'info', source], match)


@pytest.mark.parametrize('kind, edits, match', NATIVE_CASES, ids=[c[0] for c in NATIVE_CASES])
def test_broken_modal_file(tmp_path, capsys, kind, edits, match):
    if edits is None:
        path = tmp_path / 'truss.npz'
        modal_file.write_modal_file(load_model(DEFAULT_MODEL), path)
        _truncate(path, 0.6)
        source = str(path)
    else:
        source = _native(tmp_path, **edits)
    with pytest.raises(ModelError, match=match):
        load_model(source)
    load_model.cache_clear()
    _one_line_error(capsys, ['modes', '--model', source], match)


@pytest.mark.parametrize('kind, match', OP2_CASES, ids=[c[0] for c in OP2_CASES])
def test_broken_op2(tmp_path, capsys, kind, match):
    source = _op2_case(kind, tmp_path)
    with pytest.raises(ModelError, match=match):
        load_model(source)
    load_model.cache_clear()
    _one_line_error(capsys, ['model', 'info', source], match)


@pytest.mark.parametrize('source, error, match', [
    ('no/such/model.op2', ModelError, r"model file must exist, got no file or folder "
                                      r"'no/such/model\.op2'"),
    ('{tmp}/plain.txt', ModelError, r'model must be builtin:paper_truss, a modal file'),
    ('{op2}?cutoff_hz=-3', InputError, r'model option cutoff_hz must be a positive frequency'),
    ('{op2}?colour=red', InputError, r'model option must be one of cutoff_hz'),
    ('{op2}?cutoff_hz=100', InputError, r'model options for pn_mwe_s-solution_1\.op2 must be '
                                        r'among units'),
    ('{op2}?units=furlongs', ModelError, r'units must be FORCE-LENGTH'),
    ('{op2}?subcase=9', ModelError, r'subcase must be one of \[3\], got 9'),
    ('{op2}?mass_unit=stone', ModelError, r'mass_unit must be one of kg'),
])
def test_bad_sources_and_options(tmp_path, capsys, source, error, match):
    (tmp_path / 'plain.txt').write_text('hello')
    source = source.format(tmp=tmp_path, op2=SHARED_OP2)
    with pytest.raises(error, match=match):
        load_model(source)
    _one_line_error(capsys, ['modes', '--model', source], match)


@pytest.mark.parametrize('content', [b'not a zip archive at all', b'', b'\x80\x04K\x01.'])
def test_a_file_that_is_no_archive_is_said_so_without_pickles(tmp_path, capsys, content):
    path = tmp_path / 'garbage.npz'
    path.write_bytes(content)
    match = (r'^modal file must be a complete \.npz archive \(a zip file\), got garbage\.npz, '
             r'which is not a zip archive$')
    with pytest.raises(ModelError, match=match) as caught:
        load_model(str(path))
    assert 'pickle' not in str(caught.value)
    load_model.cache_clear()
    _one_line_error(capsys, ['modes', '--model', str(path)], match[1:-1])
    matrix = tmp_path / 'K.npz'
    matrix.write_bytes(content)
    with pytest.raises(ModelError, match=r'^matrix file must be a complete \.npz matrix \(a zip '
                                         r'archive\), got K\.npz, which is not a zip archive$'):
        fe_files.read_matrix(matrix)


def test_a_plain_npz_is_not_a_modal_file(tmp_path):
    np.savez(tmp_path / 'arrays.npz', x=np.arange(3))
    assert not modal_file.is_modal_file(tmp_path / 'arrays.npz')
    with pytest.raises(ModelError, match=r"modal file must hold a header, got arrays \['x'\]"):
        load_model(str(tmp_path / 'arrays.npz'))
