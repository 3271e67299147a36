"""
FE matrices from files: stiffness and mass (Matrix Market or NumPy .npz), a DOF map, units.

An FE-matrix model is a folder holding a manifest ``model.json``::

    {"format": "randvib-fe", "version": 1, "name": "bracket",
     "units": "N-MM",                        # or {"force": "N", "length": "mm"}; required
     "stiffness": "K.mtx", "mass": "M.mtx",  # Matrix Market (.mtx) or scipy.sparse .npz
     "dofs": "dofs.csv"}

``dofs.csv`` has the header ``node_id,component,grounded`` and one line per matrix row:
the node id, the NASTRAN component (1, 2, 3: translations along basic x, y, z; 4, 5, 6:
rotations about them) and 1 for a DOF fixed to the primary structure, 0 for a free one.
Planar models list components 1 and 2 only; 6-DOF nodes all six. The matrices are square,
symmetric and finite, of the DOF map's size, in the consistent units of `units` (mass unit
force * s^2 / length); they are converted to SI ([N/m], [kg]) on reading. A model source
is the folder or its manifest.
"""

from __future__ import annotations

import io as _io
import json
import os
import zipfile

import numpy as np
import scipy.io
import scipy.sparse as sp

from randvib_ros.core.errors import ModelError
from randvib_ros.core.extraction import SYMMETRY_TOLERANCE, check_fe_model, matrix_asymmetry
from randvib_ros.core.truss import FeModel
from randvib_ros.io.unit_systems import UnitSystem, parse_unit_system

FORMAT = 'randvib-fe'
VERSION = 1
MANIFEST = 'model.json'
DOF_HEADER = 'node_id,component,grounded'
MATRIX_SUFFIXES = ('.mtx', '.npz')


def is_fe_source(path) -> bool:
    """True for a folder holding a manifest, or a manifest file."""
    path = os.fspath(path)
    return (os.path.isdir(path) and os.path.isfile(os.path.join(path, MANIFEST))) or (
        os.path.basename(path) == MANIFEST)


def manifest_path(path) -> str:
    """The manifest of an FE-matrix source (folder or manifest)."""
    path = os.fspath(path)
    return os.path.join(path, MANIFEST) if os.path.isdir(path) else path


def read_manifest(path) -> tuple[dict, UnitSystem, dict[str, str]]:
    """The manifest, its unit system and the paths of its files ('stiffness', 'mass', 'dofs')."""
    manifest = manifest_path(path)
    if not os.path.isfile(manifest):
        raise ModelError(f'FE model manifest must exist, got no file {manifest!r}')
    try:
        with open(manifest, encoding='utf-8') as stream:
            header = json.load(stream)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f'FE model manifest must be JSON, got {type(exc).__name__} '
                         f'({str(exc).splitlines()[0]}) in {manifest}') from None
    if not isinstance(header, dict) or header.get('format') != FORMAT:
        found = header.get('format') if isinstance(header, dict) else header
        raise ModelError(f'FE model manifest format must be {FORMAT!r}, got {found!r} in '
                         f'{manifest}')
    if header.get('version') != VERSION:
        raise ModelError(f'FE model manifest version must be {VERSION}, got '
                         f'{header.get("version")!r} in {manifest}')
    if 'units' not in header:
        raise ModelError(f'FE model manifest must state its units (e.g. "units": "SI" or '
                         f'"N-MM"), got none in {manifest}')
    units = parse_unit_system(header['units'], what=f'units in {manifest}')
    if units.force_n is None:
        raise ModelError(f'units in {manifest} must give force and length (the stiffness '
                         f'needs them), got {header["units"]!r}')
    folder = os.path.dirname(os.path.abspath(manifest))
    files = {}
    for key in ('stiffness', 'mass', 'dofs'):
        value = header.get(key)
        if not isinstance(value, str) or not value:
            raise ModelError(f'FE model manifest must name its {key} file, got {value!r} in '
                             f'{manifest}')
        files[key] = os.path.join(folder, value)
    return header, units, files


def read_fe_model(path) -> FeModel:
    """
    Read an FE-matrix model (folder or manifest) into SI units; raise `ModelError` if broken.

    Returns
    -------
    FeModel
        Stiffness [N/m], mass [kg]; `dof_axes` 0-2 translations, 3-5 rotations.

    """
    header, units, files = read_manifest(path)
    node_ids, axes, grounded = read_dof_map(files['dofs'])
    n_dof = len(node_ids)
    matrices = {}
    for key in ('stiffness', 'mass'):
        matrix = read_matrix(files[key])
        where = os.path.basename(files[key])
        if matrix.shape != (n_dof, n_dof):
            raise ModelError(f'{key} matrix must be {n_dof} x {n_dof} (one row per line of '
                             f'{os.path.basename(files["dofs"])}), got {matrix.shape[0]} x '
                             f'{matrix.shape[1]} in {where}')
        if not np.all(np.isfinite(matrix.data)):
            raise ModelError(f'{key} matrix entries must be finite, got '
                             f'{int(np.count_nonzero(~np.isfinite(matrix.data)))} NaN or inf '
                             f'in {where}')
        asymmetry = matrix_asymmetry(matrix)
        if asymmetry > SYMMETRY_TOLERANCE:
            raise ModelError(f'{key} matrix must be symmetric, got max asymmetry '
                             f'{asymmetry:.2g} in {where}')
        matrices[key] = matrix
    fe = FeModel(
        stiffness=(matrices['stiffness'] * units.stiffness_to_si).tocsr(),
        mass=(matrices['mass'] * units.mass_kg).tocsr(),
        dof_node_ids=node_ids,
        dof_axes=axes,
        grounded=grounded,
        name=str(header.get('name') or os.path.basename(os.path.dirname(
            os.path.abspath(manifest_path(path))))),
    )
    try:
        check_fe_model(fe)
    except ModelError as exc:
        raise ModelError(f'{exc} in {manifest_path(path)}') from None
    return fe


def is_zip_archive(path) -> bool:
    """
    Whether a file starts as a zip archive does (an .npz is one, even when truncated).

    numpy reads any other file as a pickle, and refuses it with a message about pickles that
    says nothing useful about a damaged model file.
    """
    try:
        with open(path, 'rb') as handle:
            return handle.read(4) == b'PK\x03\x04'
    except OSError:
        return False


def read_matrix(path) -> sp.csr_matrix:
    """A sparse matrix from Matrix Market (.mtx) or scipy.sparse / dense NumPy (.npz)."""
    name = os.path.basename(os.fspath(path))
    if not os.path.isfile(path):
        raise ModelError(f'matrix file must exist, got no file {os.fspath(path)!r}')
    suffix = os.path.splitext(name)[1].lower()
    if suffix not in MATRIX_SUFFIXES:
        raise ModelError(f'matrix file must be .mtx or .npz, got {name!r}')
    try:
        if suffix == '.mtx':
            matrix = scipy.io.mmread(path)
        else:
            with np.load(path, allow_pickle=False) as archive:
                files = set(archive.files)
            if 'format' in files:
                matrix = sp.load_npz(path)
            elif len(files) == 1:
                with np.load(path, allow_pickle=False) as archive:
                    matrix = np.asarray(archive[files.pop()])
            else:
                raise ModelError(f'matrix file must hold a scipy.sparse matrix (save_npz) or '
                                 f'one dense array, got arrays {sorted(files)} in {name}')
    except ModelError:
        raise
    except (ValueError, OSError, EOFError, KeyError, IndexError, zipfile.BadZipFile) as exc:
        if suffix == '.npz' and not is_zip_archive(path):
            raise ModelError(f'matrix file must be a complete .npz matrix (a zip archive), got '
                             f'{name}, which is not a zip archive') from None
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ModelError(f'matrix file must be a complete {suffix} matrix, got a damaged or '
                         f'truncated file {name} ({reason})') from None
    if not sp.issparse(matrix):
        matrix = np.asarray(matrix)
        if matrix.ndim != 2:
            raise ModelError(f'matrix must be 2-D, got shape {matrix.shape} in {name}')
    matrix = sp.csr_matrix(matrix)
    if matrix.dtype.kind not in 'fiu':
        raise ModelError(f'matrix entries must be real, got dtype {matrix.dtype} in {name}')
    return matrix.astype(np.float64)


def read_dof_map(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(node ids, axes 0..5, grounded mask) from a ``node_id,component,grounded`` CSV."""
    name = os.path.basename(os.fspath(path))
    if not os.path.isfile(path):
        raise ModelError(f'DOF map must exist, got no file {os.fspath(path)!r}')
    try:
        with open(path, encoding='utf-8') as stream:
            head = stream.readline().strip().replace(' ', '')
            body = stream.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f'DOF map must be readable text, got {type(exc).__name__} in '
                         f'{name}') from None
    if head != DOF_HEADER:
        raise ModelError(f'DOF map must start with the header {DOF_HEADER!r}, got {head!r} in '
                         f'{name}')
    try:
        table = np.loadtxt(_io.StringIO(body), delimiter=',', dtype=np.int64, ndmin=2)
    except ValueError as exc:
        raise ModelError(f'DOF map lines must be three integers, got '
                         f'{str(exc).splitlines()[0]} in {name}') from None
    if table.shape[0] == 0 or table.shape[1] != 3:
        raise ModelError(f'DOF map must have lines of three integers, got shape {table.shape} '
                         f'in {name}')
    component, grounded = table[:, 1], table[:, 2]
    if np.any((component < 1) | (component > 6)):
        bad = int(np.flatnonzero((component < 1) | (component > 6))[0])
        raise ModelError(f'DOF map component must be 1..6, got {int(component[bad])} on line '
                         f'{bad + 2} of {name}')
    if np.any((grounded != 0) & (grounded != 1)):
        bad = int(np.flatnonzero((grounded != 0) & (grounded != 1))[0])
        raise ModelError(f'DOF map grounded must be 0 or 1, got {int(grounded[bad])} on line '
                         f'{bad + 2} of {name}')
    return table[:, 0].copy(), component - 1, grounded.astype(bool)


def write_fe_model(fe: FeModel, folder, matrix_format: str = 'mtx', name: str | None = None
                   ) -> str:
    """
    Write an FE model (SI) as an FE-matrix folder; return the manifest's path.

    Parameters
    ----------
    fe : FeModel
        Stiffness [N/m], mass [kg].
    folder : str or os.PathLike
        Created if missing.
    matrix_format : str
        'mtx' (Matrix Market, symmetric storage when symmetric, 17 digits, so that values
        round-trip exactly) or 'npz' (scipy.sparse.save_npz).
    name : str, optional
        Label (default the model's).

    """
    if matrix_format not in ('mtx', 'npz'):
        raise ModelError(f"matrix_format must be 'mtx' or 'npz', got {matrix_format!r}")
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    files = {'stiffness': f'K.{matrix_format}', 'mass': f'M.{matrix_format}'}
    for key, matrix in (('stiffness', fe.stiffness), ('mass', fe.mass)):
        target = os.path.join(folder, files[key])
        matrix = sp.csr_matrix(matrix)
        if matrix_format == 'mtx':
            scipy.io.mmwrite(target, sp.coo_matrix(matrix), precision=17)
        else:
            sp.save_npz(target, matrix.tocsr(), compressed=False)
    axes = np.asarray(fe.dof_axes, dtype=np.int64)
    table = np.column_stack([np.asarray(fe.dof_node_ids, dtype=np.int64), axes + 1,
                             np.asarray(fe.grounded, dtype=np.int64)])
    np.savetxt(os.path.join(folder, 'dofs.csv'), table, fmt='%d', delimiter=',',
               header=DOF_HEADER, comments='')
    manifest = {'format': FORMAT, 'version': VERSION, 'name': name or fe.name, 'units': 'SI',
                **files, 'dofs': 'dofs.csv'}
    path = os.path.join(folder, MANIFEST)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(manifest, stream, indent=2)
        stream.write('\n')
    return path
