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
import tempfile
import zipfile

import numpy as np

from randvib_ros import __version__
from randvib_ros.core.errors import ModelError
from randvib_ros.core.modal import ModalModel
from randvib_ros.io.fe_files import is_zip_archive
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
        Target; '.npz' is appended when missing.
    completeness, source_units, provenance : dict, optional
        Header entries (default: the model's own provenance, when it has them).
    damping_note : str, optional
        Where the model's `damping_ratio` came from.

    """
    path = os.fspath(path)
    if not path.endswith(SUFFIX):
        path += SUFFIX
    arrays = modal_arrays(model)
    _check_arrays(arrays, path)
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
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=folder, suffix='.tmp')
    try:
        with os.fdopen(handle, 'wb') as stream:
            np.savez(stream, header=np.array(json.dumps(header)), **arrays)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return header['content_sha256']


def read_modal_header(path) -> dict:
    """The JSON header of a native modal file, validated for format, version and units."""
    return _open(path)[0]


def read_modal_file(path, source: str | None = None, verify_hash: bool = True) -> ModalModel:
    """
    Load and validate a native modal file; raise `ModelError` naming what is wrong.

    The returned model's `provenance` holds the header (less the arrays) and its `source`
    is `source` (default: the path). `verify_hash` False skips recomputing the SHA-256 (for
    the package's own cache files: the archive's CRC-32 still catches damaged bytes).
    """
    header, arrays = _open(path)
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
    return ModalModel(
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


def is_modal_file(path) -> bool:
    """True when `path` is an .npz archive whose header names the native format."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            if 'header' not in archive.files:
                return False
            return json.loads(str(archive['header'])).get('format') == FORMAT
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError):
        return False


def _open(path) -> tuple[dict, dict]:
    name = os.path.basename(os.fspath(path))
    if not os.path.isfile(path):
        raise ModelError(f'modal file must exist, got no file {os.fspath(path)!r}')
    try:
        with np.load(path, allow_pickle=False) as archive:
            files = set(archive.files)
            if 'header' not in files:
                raise ModelError(f'modal file must hold a header, got arrays {sorted(files)} '
                                 f'in {name}')
            header = json.loads(str(archive['header']))
            arrays = {k: archive[k] for k in _ARRAYS if k in files}
    except ModelError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        if not is_zip_archive(path):
            raise ModelError(f'modal file must be a complete .npz archive (a zip file), got '
                             f'{name}, which is not a zip archive') from None
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ModelError(f'modal file must be a complete .npz archive, got a truncated or '
                         f'damaged file {name} ({reason})') from None
    if not isinstance(header, dict) or header.get('format') != FORMAT:
        found = header.get('format') if isinstance(header, dict) else header
        raise ModelError(f'modal file format must be {FORMAT!r}, got {found!r} in {name}')
    version = header.get('version')
    if not isinstance(version, int) or not 1 <= version <= VERSION:
        raise ModelError(f'modal file version must be an integer from 1 to {VERSION}, got '
                         f'{version!r} in {name}')
    units = header.get('units')
    if not isinstance(units, dict):
        raise ModelError(f'modal file must state its units, got none in {name}')
    for key, unit in UNITS.items():
        if units.get(key) != unit:
            raise ModelError(f'modal file units of {key} must be {unit!r}, got '
                             f'{units.get(key)!r} in {name}')
    missing = [k for k in _ARRAYS[:-1] if k not in arrays]
    if missing:
        raise ModelError(f'modal file must hold the arrays {", ".join(missing)}, got none in '
                         f'{name}')
    return header, arrays


def _check_arrays(arrays: dict, name: str) -> None:
    """Shapes, dtypes, finiteness and physical sense of the arrays."""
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
    if np.any(freq <= 0) or np.any(np.diff(freq) < 0):
        raise ModelError(f'frequencies_hz must be positive and ascending, got '
                         f'{freq[:4].tolist()}... in {name}')
    axes = arrays['dof_axes']
    if np.any((axes < 0) | (axes > 2)):
        raise ModelError(f'dof_axes must be 0, 1 or 2 (x, y, z), got {int(axes.max())} in {name}')
    keys = arrays['dof_node_ids'].astype(np.int64) * 3 + axes
    if not np.all(np.diff(keys) > 0):               # sorted rows (the usual case) are unique
        repeated = n_dof - len(np.unique(keys))
        if repeated:
            raise ModelError(f'each (node, axis) must appear once in the rows of shapes, got '
                             f'{repeated} repeated in {name}')
    rigid = arrays['rigid_body_mass']
    if np.any(rigid < 0) or not np.any(rigid > 0):
        raise ModelError(f'rigid_body_mass must be non-negative with a positive axis, got '
                         f'{rigid.tolist()} [kg] in {name}')
    effective = (arrays['participation'] ** 2).sum(axis=0)
    over = effective > rigid * (1 + 1e-6) + 1e-12 * rigid.max()
    if over.any():
        axis = int(np.flatnonzero(over)[0])
        raise ModelError(f'effective masses along {"xyz"[axis]} must not exceed the rigid-body '
                         f'mass {rigid[axis]:.6g} kg, got {effective[axis]:.6g} kg in {name} '
                         '(shapes and masses in different units?)')
    if 'damping_ratio' in arrays:
        damping = arrays['damping_ratio']
        if np.any((damping < 0) | (damping >= 1)):
            raise ModelError(f'damping_ratio must be in [0, 1), got {damping.min():.3g} .. '
                             f'{damping.max():.3g} in {name}')
