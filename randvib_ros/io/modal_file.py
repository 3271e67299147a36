"""
The native modal-model file: a versioned NumPy .npz archive with a JSON header.

Schema, version 1 (`FORMAT`, `VERSION`). Every array is stored uncompressed (no pickles;
it is read with ``allow_pickle=False``), in SI units, whatever the units of the model it
came from:

=================  ==============  =====  ==============================================
array              shape           dtype  meaning
=================  ==============  =====  ==============================================
frequencies_hz     (N,)            f8     fixed-base natural frequencies [Hz], ascending
shapes             (n, N)          f8     mass-normalised mode shapes [kg^-1/2] at the n
                                          DOFs that may carry equipment (translations)
dof_node_ids       (n,)            i8     node id of each row of `shapes`
dof_axes           (n,)            i1     axis of each row: 0 = x, 1 = y, 2 = z
participation      (N, 3)          f8     participation factors l [kg^1/2], base
                                          translation along x, y, z
rigid_body_mass    (3,)            f8     mass moved by a unit base translation along x,
                                          y, z [kg]; 0 for an axis the model lacks
damping_ratio      (N,)            f8     modal damping ratios [-]; only when known
=================  ==============  =====  ==============================================

Direction cosines: x, y, z are the model's basic (global) axes. The participation factor
of mode j for a base translation along the unit vector e = (e_x, e_y, e_z) is
l_j . e = l_jx e_x + l_jy e_y + l_jz e_z, with l_jd = phi_j^T M r_d and r_d the rigid-body
vector of a unit translation along axis d (ones at the translations along d, zeros
elsewhere, rotations included); the effective mass of mode j along d is l_jd^2 [kg].

The array `header` (a 0-d unicode string) holds one JSON object:

- ``format``: 'randvib-modal'; ``version``: 1 (a reader refuses a newer version);
- ``name``: the structure's label; ``mode_count`` N and ``dof_count`` n;
- ``units``: the units of the arrays (always those above: 'Hz', 'kg^-1/2', 'kg^1/2',
  'kg'); a file without them is refused;
- ``participation_convention``: the sentence above;
- ``total_mass_kg``: the reference of mass ratios, max(rigid_body_mass) [kg];
- ``source_units``: the unit system of the original model (system name, mass unit [kg],
  force unit [N], length unit [m], WTMASS), converted away on writing;
- ``damping``: null, or a note on where `damping_ratio` came from;
- ``completeness``: effective mass captured per axis (see `core.extraction.Completeness`);
- ``provenance``: source, method ('dense eigh', 'shift-invert eigsh', 'NASTRAN OP2'),
  cutoff frequency and mode count asked for, hashes of the input files, software version,
  creation time (UTC);
- ``content_sha256``: SHA-256 over the arrays, in the table's order: for each array its
  name, dtype string and shape as text, then its C-order bytes. A reader recomputes it
  and refuses a file whose arrays do not match.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import secrets
import zipfile

import numpy as np

from randvib_ros import __version__
from randvib_ros.core.errors import ModelError, show
from randvib_ros.core.modal import ModalModel, check_modal_model
from randvib_ros.io import input_files
from randvib_ros.io.output_files import check_output_path
from randvib_ros.io.unit_systems import parse_unit_system

FORMAT = 'randvib-modal'
VERSION = 1
SUFFIX = '.npz'

UNITS = {'frequencies_hz': 'Hz', 'shapes': 'kg^-1/2', 'participation': 'kg^1/2',
         'rigid_body_mass': 'kg', 'damping_ratio': '-', 'length': 'm', 'mass': 'kg',
         'time': 's'}
"""Units of the stored arrays (SI)."""

PARTICIPATION_CONVENTION = (
    'l[j, d] = phi_j^T M r_d, r_d the rigid-body vector of a unit base translation along '
    'basic axis d (x, y, z); for a base input along unit vector e, l_j . e; effective mass '
    'l[j, d]^2 [kg]')

HEADER_NPY_BYTES = 4 * input_files.MAX_JSON_BYTES + 4096
"""Largest stored `header` array [B]: the JSON limit in UCS-4 characters and the .npy header."""

_ARRAYS = ('frequencies_hz', 'shapes', 'dof_node_ids', 'dof_axes', 'participation',
           'rigid_body_mass', 'damping_ratio')
_DTYPES = {'dof_node_ids': np.int64, 'dof_axes': np.int8}


def content_hash(arrays: dict) -> str:
    """SHA-256 hex digest of the arrays, as defined in the module docstring."""
    digest = hashlib.sha256()
    for name in _ARRAYS:
        if name not in arrays:
            continue
        value = np.ascontiguousarray(arrays[name])
        digest.update(f'{name}:{value.dtype.str}:{value.shape}\n'.encode())
        digest.update(memoryview(value.reshape(-1)).cast('B'))
    return digest.hexdigest()


def modal_arrays(model: ModalModel) -> dict[str, np.ndarray]:
    """The arrays a modal file stores, with their file dtypes, in file order."""
    arrays = {
        'frequencies_hz': np.asarray(model.frequencies_hz, dtype=np.float64),
        'shapes': np.asarray(model.shapes, dtype=np.float64),
        'dof_node_ids': np.asarray(model.dof_node_ids, dtype=np.int64),
        'dof_axes': np.asarray(model.dof_axes, dtype=np.int8),
        'participation': np.asarray(model.participation, dtype=np.float64),
        'rigid_body_mass': np.asarray(model.rigid_body_mass, dtype=np.float64),
    }
    if model.damping_ratio is not None:
        arrays['damping_ratio'] = np.asarray(model.damping_ratio, dtype=np.float64)
    return arrays


def model_hash(model: ModalModel) -> str:
    """SHA-256 (hex) of a model's modal data: the `content_sha256` its modal file records."""
    return content_hash(modal_arrays(model))


def write_modal_file(model: ModalModel, path, *, completeness: dict | None = None,
                     source_units: dict | None = None, provenance: dict | None = None,
                     damping_note: str | None = None) -> str:
    """
    Write `model` as a native modal file at `path` (atomically); return its content hash.

    Parameters
    ----------
    model : ModalModel
        SI units.
    path : str or os.PathLike
        Target, ending in '.npz', in an existing folder (`check_output_path`). The file gets
        the permissions the umask leaves of 0o666, as any file the user creates.
    completeness, source_units, provenance : dict, optional
        Header entries (default: the model's own provenance, when it has them).
    damping_note : str, optional
        Where the model's `damping_ratio` came from.

    """
    path = check_output_path(os.fspath(path), 'modal file', (SUFFIX,))
    arrays = modal_arrays(model)
    _check_arrays(arrays, path)
    _checked(model, path)
    base = dict(getattr(model, 'provenance', None) or {})
    header = {
        'format': FORMAT,
        'version': VERSION,
        'name': model.name,
        'mode_count': int(model.mode_count),
        'dof_count': int(len(model.dof_node_ids)),
        'units': UNITS,
        'participation_convention': PARTICIPATION_CONVENTION,
        'total_mass_kg': float(np.max(arrays['rigid_body_mass'])),
        'source_units': (source_units or base.get('source_units')
                         or parse_unit_system('SI').to_dict()),
        'damping': ((damping_note or base.get('damping')) if model.damping_ratio is not None
                    else None),
        'completeness': completeness or base.get('completeness'),
        'provenance': {
            **{k: v for k, v in base.items()
               if k not in ('source_units', 'completeness', 'damping')},
            **(provenance or {}),
            'software': f'randvib_ros {__version__}',
            'written_utc': datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds'),
        },
        'content_sha256': content_hash(arrays),
    }
    header['provenance'].setdefault('source', model.source)
    handle, temporary = _create_beside(path)
    try:
        with os.fdopen(handle, 'wb') as stream:
            np.savez(stream, header=np.array(json.dumps(header)), **arrays)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return header['content_sha256']


def _create_beside(path: str) -> tuple[int, str]:
    """
    A new file beside `path` (its descriptor and name), to replace `path` atomically.

    Created exclusively (never through an existing name or link) with mode 0o666 less the
    umask, where `tempfile.mkstemp` would make it 0o600 whatever the umask.
    """
    temporary = f'{path}.{os.getpid()}-{secrets.token_hex(4)}.tmp'
    return os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), temporary


def read_modal_header(path) -> dict:
    """The JSON header of a native modal file, validated for format, version and units."""
    return _open(path)[0]


def read_modal_file(path, source: str | None = None, verify_hash: bool = True,
                    kind: input_files.FileKind = input_files.MODAL_FILE) -> ModalModel:
    """
    Load and validate a native modal file; raise `ModelError` naming what is wrong.

    The returned model's `provenance` holds the header (less the arrays) and its `source`
    is `source` (default: the path). `verify_hash` False skips recomputing the SHA-256 (for
    the package's own cache files, read as `kind` `input_files.MODAL_CACHE`: the archive's
    CRC-32 still catches damaged bytes).
    """
    header, arrays = _open(path, kind)
    name = os.path.basename(os.fspath(path))
    _check_arrays(arrays, name)
    digest = content_hash(arrays) if verify_hash else header.get('content_sha256')
    if digest != header.get('content_sha256'):
        raise ModelError(f'content_sha256 must match the arrays of {name}, got '
                         f'{str(header.get("content_sha256"))[:12]}... for arrays hashing to '
                         f'{digest[:12]}... (the file was changed or damaged)')
    provenance = {k: header[k] for k in ('source_units', 'completeness', 'damping')
                  if header.get(k) is not None}
    provenance.update(header.get('provenance') or {})
    provenance['content_sha256'] = digest
    provenance['file'] = os.fspath(path)
    model = ModalModel(
        frequencies_hz=arrays['frequencies_hz'],
        shapes=arrays['shapes'],
        dof_node_ids=arrays['dof_node_ids'],
        dof_axes=arrays['dof_axes'].astype(np.int64),
        participation=arrays['participation'],
        rigid_body_mass=arrays['rigid_body_mass'],
        name=str(header.get('name') or name),
        source=source if source is not None else os.fspath(path),
        damping_ratio=arrays.get('damping_ratio'),
        provenance=provenance,
    )
    _checked(model, name)
    _check_header(header, model, name)
    return model


def is_modal_file(path) -> bool:
    """True when `path` is an .npz archive whose header names the native format."""
    try:
        return _read_header(path, arrays=False)[0].get('format') == FORMAT
    except ModelError:
        return False


def _read_header(path, kind: input_files.FileKind = input_files.MODAL_FILE,
                 arrays: bool = True) -> tuple[dict, dict]:
    """The parsed JSON header and (unless `arrays` is False) the arrays, not yet validated."""
    name = os.path.basename(os.fspath(path))
    with input_files.open_npz(path, kind) as archive:
        members = set(archive.files)
        if 'header' not in members:
            raise ModelError(f'modal file must hold a header, got arrays {sorted(members)} '
                             f'in {name}')
        size = archive.zip.getinfo('header.npy').file_size
        if size > HEADER_NPY_BYTES:
            raise ModelError(f'modal file header must be at most '
                             f'{input_files.MAX_JSON_BYTES} B of JSON, got a {size} B header '
                             f'array in {name}')
        try:
            text = str(archive['header'])
            stored = {k: archive[k] for k in _ARRAYS if k in members and arrays}
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ModelError(f'modal file must be a complete .npz archive, got a truncated or '
                             f'damaged file {name} ({reason})') from None
    header = input_files.parse_json(text, 'modal file header', name)
    if not isinstance(header, dict):
        raise ModelError(f'modal file header must be a JSON object, got '
                         f'{type(header).__name__} in {name}')
    return header, stored


def _open(path, kind: input_files.FileKind = input_files.MODAL_FILE) -> tuple[dict, dict]:
    name = os.path.basename(os.fspath(path))
    header, arrays = _read_header(path, kind)
    if header.get('format') != FORMAT:
        raise ModelError(f'modal file format must be {FORMAT!r}, got '
                         f'{show(header.get("format"))} in {name}')
    version = header.get('version')
    if not isinstance(version, int) or not 1 <= version <= VERSION:
        raise ModelError(f'modal file version must be an integer from 1 to {VERSION}, got '
                         f'{show(version)} in {name}')
    units = header.get('units')
    if not isinstance(units, dict):
        raise ModelError(f'modal file must state its units, got none in {name}')
    for key, unit in UNITS.items():
        if units.get(key) != unit:
            raise ModelError(f'modal file units of {key} must be {unit!r}, got '
                             f'{show(units.get(key))} in {name}')
    missing = [k for k in _ARRAYS[:-1] if k not in arrays]
    if missing:
        raise ModelError(f'modal file must hold the arrays {", ".join(missing)}, got none in '
                         f'{name}')
    return header, arrays


def _check_arrays(arrays: dict, name: str) -> None:
    """Shapes, dtypes and finiteness of the arrays, one row per (node, axis)."""
    freq = arrays['frequencies_hz']
    shapes = arrays['shapes']
    if freq.ndim != 1 or len(freq) == 0:
        raise ModelError(f'frequencies_hz must be a non-empty vector, got shape {freq.shape} '
                         f'in {name}')
    n_modes = len(freq)
    if shapes.ndim != 2 or shapes.shape[1] != n_modes or shapes.shape[0] == 0:
        raise ModelError(f'shapes must be (n_dof, {n_modes}), got {shapes.shape} in {name}')
    n_dof = shapes.shape[0]
    expected = {'dof_node_ids': (n_dof,), 'dof_axes': (n_dof,), 'participation': (n_modes, 3),
                'rigid_body_mass': (3,), 'damping_ratio': (n_modes,)}
    for key, shape in expected.items():
        if key in arrays and arrays[key].shape != shape:
            raise ModelError(f'{key} must have shape {shape}, got {arrays[key].shape} in {name}')
    for key, kind in (('dof_node_ids', 'iu'), ('dof_axes', 'iu')):
        if arrays[key].dtype.kind not in kind:
            raise ModelError(f'{key} must be integers, got dtype {arrays[key].dtype} in {name}')
    for key in ('frequencies_hz', 'shapes', 'participation', 'rigid_body_mass', 'damping_ratio'):
        if key not in arrays:
            continue
        if arrays[key].dtype.kind != 'f':
            raise ModelError(f'{key} must be floating point, got dtype {arrays[key].dtype} '
                             f'in {name}')
        bad = ~np.isfinite(arrays[key])
        if bad.any():
            raise ModelError(f'{key} entries must be finite, got {int(bad.sum())} NaN or inf '
                             f'in {name}')
    axes = arrays['dof_axes']
    if np.any((axes < 0) | (axes > 2)):
        raise ModelError(f'dof_axes must be 0, 1 or 2 (x, y, z), got {int(axes.max())} in {name}')
    keys = arrays['dof_node_ids'].astype(np.int64) * 3 + axes
    if not np.all(np.diff(keys) > 0):               # sorted rows (the usual case) are unique
        repeated = n_dof - len(np.unique(keys))
        if repeated:
            raise ModelError(f'each (node, axis) must appear once in the rows of shapes, got '
                             f'{repeated} repeated in {name}')
    if 'damping_ratio' in arrays:
        damping = arrays['damping_ratio']
        if np.any((damping < 0) | (damping >= 1)):
            raise ModelError(f'damping_ratio must be in [0, 1), got {damping.min():.3g} .. '
                             f'{damping.max():.3g} in {name}')


def _check_header(header: dict, model: ModalModel, name: str) -> None:
    """The header's counts, total mass and name must describe the arrays they came with."""
    counts = {'mode_count': model.mode_count, 'dof_count': len(model.dof_node_ids)}
    for key, count in counts.items():
        value = header.get(key)
        if type(value) is not int or value != count:
            raise ModelError(f"{key} must equal the arrays' {count}, got {show(value)} in "
                             f'{name}')
    total = header.get('total_mass_kg')
    if (type(total) not in (int, float) or not total > 0
            or not np.isclose(total, model.total_mass, rtol=1e-9, atol=0)):
        raise ModelError(f'total_mass_kg must be positive and equal max(rigid_body_mass) '
                         f'{model.total_mass:.9g} kg, got {show(total)} in {name}')
    if not isinstance(header.get('name', ''), str):
        raise ModelError(f'name must be text, got {type(header["name"]).__name__} in {name}')


def _checked(model: ModalModel, name: str) -> ModalModel:
    """`model` after `check_modal_model`, its refusal naming the file."""
    try:
        check_modal_model(model)
    except ModelError as exc:
        raise ModelError(f'{exc} in {name}') from None
    return model
