"""Every broken model file gives one clear line (ModelError; the command exits 2), no traceback."""

import dataclasses
import json
import os

from conftest import OP2_FIXTURE
import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from randvib_ros.commands.main import main
from randvib_ros.core.errors import InputError, ModelError
from randvib_ros.io import fe_files, input_files, modal_file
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
    ('truncated npz', r'matrix file must be a complete \.npz archive, got a truncated or '
                      r'damaged file M\.npz'),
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


def _nested(depth):
    value = []
    for _ in range(depth - 1):
        value = [value]
    return value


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
    # Models that would give wrong answers (sigma 117 g where the truss gives 55 g):
    ('shapes x10', {'shapes': lambda a: a * 10, 'rehash': True},
     r"shapes and participation must be mass-normalised together: the modes' share of a "
     r'rigid base translation along x, sum_j phi_kj l_jd, must be within \+-4 \(1 with every '
     r'mode of a lumped-mass model\), got 10 at node \d+ x in truss\.npz'),
    ('shapes and participation x10', {'shapes': lambda a: a * 10,
                                      'participation': lambda a: a * 10, 'rehash': True},
     r'effective masses along x must not exceed the rigid-body mass 71\.5103 kg, got 6690\.1'),
    ('modes duplicated', {'frequencies_hz': lambda a: np.repeat(a, 2),
                          'shapes': lambda a: np.repeat(a, 2, axis=1),
                          'participation': lambda a: np.repeat(a, 2, axis=0),
                          'mode_count': _set('mode_count', 48), 'rehash': True},
     r'effective masses along x must not exceed the rigid-body mass 71\.5103 kg, got 133\.8'),
    ('shapes duplicated', {'shapes': lambda a: np.hstack([a[:, :12], a[:, :12]]),
                           'rehash': True},
     r'shapes must differ between modes \(M-orthogonal modes\), got mode 13 \(778\.7\d* Hz\) '
     r'with the shape of mode 1 \(22\.48\d* Hz\) in truss\.npz'),
    ('one mode listed twice', {'frequencies_hz': lambda a: np.r_[a[0], a[:-1]],
                               'shapes': lambda a: np.c_[a[:, 0], a[:, :-1]],
                               'participation': lambda a: np.r_[a[:1] * 0.01, a[:-1] * 0.01],
                               'rehash': True},
     r'modes must each appear once \(mass-orthonormal modes are independent\), got mode 2 '
     r'equal to mode 1 \(22\.48\d* Hz\) in truss\.npz'),
    ('uniform random shapes', {'shapes': lambda a: np.random.default_rng(1).random(a.shape),
                               'rehash': True},
     r'shapes and participation must be mass-normalised together'),
    ('normal random shapes', {'shapes': lambda a: np.random.default_rng(2).standard_normal(
        a.shape), 'rehash': True}, r'shapes and participation must be mass-normalised together'),
    ('frequencies x1e300', {'frequencies_hz': lambda a: a * 1e300, 'rehash': True},
     r'frequencies_hz must lie from 0\.001 to 1e\+07 Hz, got 1\.18\d*e\+303 Hz in truss\.npz'),
    ('frequencies x1e-300', {'frequencies_hz': lambda a: a * 1e-300, 'rehash': True},
     r'frequencies_hz must lie from 0\.001 to 1e\+07 Hz, got 2\.24\d*e-299 Hz in truss\.npz'),
    ('frequencies descending', {'frequencies_hz': lambda a: a[::-1].copy(), 'rehash': True},
     r'frequencies_hz must be finite, positive and ascending'),
    ('shapes x1e200', {'shapes': lambda a: a * 1e200, 'rehash': True},
     r'shapes must be at most 1e\+06 / sqrt\(total mass 71\.5103 kg\) in magnitude'),
    ('rigid-body mass x1e12', {'rigid_body_mass': lambda a: a * 1e12, 'rehash': True},
     r'rigid_body_mass must be from 1e-09 to 1e\+09 kg, got 7\.15\d*e\+13 kg in truss\.npz'),
    ('header mode_count lies', {'mode_count': _set('mode_count', 1000)},
     r"mode_count must equal the arrays' 24, got 1000 in truss\.npz"),
    ('header dof_count lies', {'dof_count': _set('dof_count', -1)},
     r"dof_count must equal the arrays' 24, got -1 in truss\.npz"),
    ('header total mass negative', {'total_mass_kg': _set('total_mass_kg', -5)},
     r'total_mass_kg must be positive and equal max\(rigid_body_mass\) 71\.51\d* kg, got -5'),
    ('header total mass wrong', {'total_mass_kg': _set('total_mass_kg', 7.0)},
     r'total_mass_kg must be positive and equal max\(rigid_body_mass\)'),
    ('header name too long', {'name': _set('name', 'n' * 100_000)},
     r'name must be at most 256 characters, got 100000 in truss\.npz'),
    ('header name not text', {'name': _set('name', {'a': 1})},
     r'name must be text, got dict in truss\.npz'),
    ('header nested 40 deep', {'provenance': _set('provenance', _nested(40))},
     r'modal file header must nest at most 32 levels, got 41 in truss\.npz'),
]


def _op2_case(kind, tmp_path):
    target = tmp_path / 'run.op2'
    with open(OP2_FIXTURE, 'rb') as stream:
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
    source = source.format(tmp=tmp_path, op2=OP2_FIXTURE)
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
    with pytest.raises(ModelError, match=r'^matrix file must be a complete \.npz archive \(a zip '
                                         r'file\), got K\.npz, which is not a zip archive$'):
        fe_files.read_matrix(matrix)


def test_a_plain_npz_is_not_a_modal_file(tmp_path):
    np.savez(tmp_path / 'arrays.npz', x=np.arange(3))
    assert not modal_file.is_modal_file(tmp_path / 'arrays.npz')
    with pytest.raises(ModelError, match=r"modal file must hold a header, got arrays \['x'\]"):
        load_model(str(tmp_path / 'arrays.npz'))


def _raw_header(tmp_path, edit) -> str:
    """A modal file of the truss whose header text is `edit(json text)`."""
    path = tmp_path / 'raw.npz'
    modal_file.write_modal_file(load_model(DEFAULT_MODEL), path)
    with np.load(path, allow_pickle=False) as archive:
        text = str(archive['header'])
        arrays = {k: archive[k] for k in archive.files if k != 'header'}
    np.savez(path, header=np.array(edit(text)), **arrays)
    return str(path)


@pytest.mark.parametrize('edit, match', [
    (lambda t: t[:-1] + ', "bomb": ' + '[' * 100_000 + ']' * 100_000 + '}',
     r'^modal file header must nest at most 32 levels, got more than the decoder can follow '
     r'in raw\.npz$'),
    (lambda t: t[:-1] + ', "padding": "' + 'x' * (1 << 20) + '"}',
     r'^modal file header must be at most 1048576 B of JSON, got 10\d{5} B in raw\.npz$'),
    (lambda t: '[1, 2]', r'^modal file header must be a JSON object, got list in raw\.npz$'),
    (lambda t: t[:40], r'^modal file header must be JSON, got JSONDecodeError'),
], ids=['nested 1e5 deep', 'over 1 MiB', 'not an object', 'cut'])
def test_hostile_header_is_one_line(tmp_path, capsys, edit, match):
    # A header nested 1e5 deep raised RecursionError: a traceback on the command line, the
    # node dead at run time (test_reliability_files.py tries it on a node).
    source = _raw_header(tmp_path, edit)
    with pytest.raises(ModelError, match=match):
        load_model(source)
    load_model.cache_clear()
    _one_line_error(capsys, ['modes', '--model', source], match.strip('^$'))


def test_fe_manifest_nested_deep_is_one_line(tmp_path, capsys):
    folder = _fe_folder(tmp_path)
    text = (folder / 'model.json').read_text()
    (folder / 'model.json').write_text(text.rstrip()[:-1] + ', "x": ' + '{"a": ' * 50_000
                                       + '1' + '}' * 50_000 + '}')
    match = r'FE model manifest must nest at most 32 levels, got more than the decoder can follow'
    with pytest.raises(ModelError, match=match):
        load_model(str(folder))
    _one_line_error(capsys, ['modes', '--model', str(folder)], match)


def test_compressed_member_cannot_unpack_past_the_limit(tmp_path):
    # A deflated member of zeros is a zip bomb; the archive's directory states its size,
    # which is checked against the kind's limit before anything is read.
    path = tmp_path / 'bomb.npz'
    np.savez_compressed(path, header=np.array('{}'), shapes=np.zeros((4096, 1024)))
    assert path.stat().st_size < 100_000
    kind = dataclasses.replace(input_files.MODAL_FILE, max_bytes=16 << 20)
    with pytest.raises(ModelError, match=r'^modal file must unpack to at most 16777216 B, got '
                                         r'33554\d{3} B in bomb\.npz$'):
        modal_file.read_modal_file(path, kind=kind)
